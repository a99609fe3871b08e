import pytest

from egotrav.config import FootstepsConfig, dump_config, load_profile
from egotrav.errors import InputError


def test_shipped_profiles_carry_the_papers_horizons():
    assert load_profile("urban").footsteps.horizon == 3.0
    assert load_profile("field").footsteps.horizon == 4.5
    assert load_profile("urban").footsteps.prompts == 3


def test_a_dumped_config_loads_back(tmp_path):
    path = tmp_path / "profile.yaml"
    dump_config(load_profile("field"), path)
    assert load_profile(path) == load_profile("field")


def test_bad_configs_get_one_sentence(tmp_path):
    with pytest.raises(InputError, match="no profile named 'mars'"):
        load_profile("mars")
    (tmp_path / "bad.yaml").write_text("footsteps:\n  horizon: -1\n")
    with pytest.raises(InputError, match="not a valid egotrav config"):
        load_profile(tmp_path / "bad.yaml")
    (tmp_path / "typo.yaml").write_text("footsteps:\n  horizn: 3\n")
    with pytest.raises(InputError, match="not a valid egotrav config"):
        load_profile(tmp_path / "typo.yaml")


def test_every_field_is_documented():
    assert all(field.description for field in FootstepsConfig.model_fields.values())


def test_a_folder_from_an_older_version_names_the_setting_it_lacks(tmp_path):
    from egotrav.config import FootstepsConfig, dump_config, require_same_settings

    dump_config(FootstepsConfig(height=1.5), tmp_path / "config.yaml")
    saved = (tmp_path / "config.yaml").read_text()
    (tmp_path / "config.yaml").write_text("\n".join(l for l in saved.splitlines() if not l.startswith("min_depth")))
    with pytest.raises(InputError, match="an egotrav without the setting min_depth"):
        require_same_settings(FootstepsConfig(height=1.5), tmp_path / "config.yaml", "dataset")
