"""docs/stages/ is what egotrav.reference generates from the config models: the docs cannot drift."""

from pathlib import Path

from egotrav import config
from egotrav.reference import PAGES, write_pages

DOCS = Path(__file__).resolve().parents[1] / "docs" / "stages"


def test_committed_pages_match_the_config_models(tmp_path):
    for path in write_pages(tmp_path):
        committed = DOCS / path.name
        assert committed.is_file(), f"{committed} is missing: run make docs"
        assert committed.read_text() == path.read_text(), f"{committed} is stale: run make docs"


def test_every_stage_config_has_a_page_and_every_field_a_meaning():
    documented = {model for *_, sections, _ in PAGES for _, model in sections}
    stage_models = {type(getattr(config.Profile(), name)) for name in config.Profile.model_fields if name != "name"}
    assert stage_models | {config.BenchmarkConfig} <= documented
    for model in documented:
        for name, field in model.model_fields.items():
            assert field.description, f"{model.__name__}.{name} has no description"
