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
