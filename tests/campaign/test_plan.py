"""A campaign's PLAN: a folder of recordings or a YAML file, each recording with a unique name and its settings."""

import pytest

from egotrav.campaign.plan import read_plan
from egotrav.errors import InputError


def test_a_folder_is_its_recordings_named_by_stem_and_made_unique(tmp_path):
    (tmp_path / "walks").mkdir()
    for name in ("b.mp4", "a.mp4", "a.mov", ".hidden.mp4", "my walk.MP4"):
        (tmp_path / "walks" / name).write_bytes(b"")
    (tmp_path / "walks" / "frames").mkdir()
    planned = read_plan(tmp_path / "walks")
    assert [(p.name, p.path.name) for p in planned] == [("a", "a.mov"), ("a-2", "a.mp4"), ("b", "b.mp4"),
                                                        ("frames", "frames"), ("my_walk", "my walk.MP4")]
    assert all(p.path.is_absolute() for p in planned)


def test_a_yaml_plan_takes_the_flags_without_dashes_relative_to_itself(tmp_path):
    plan = tmp_path / "plans" / "plan.yaml"
    plan.parent.mkdir()
    plan.write_text("defaults: {profile: field, select: 'every:2'}\n"
                    "recordings:\n"
                    "  - {path: ../walks/a.mp4, height: 1.45}\n"
                    "  - {path: ../walks/frames, fps: 15, times: ../walks/t.txt, accept_failed_checks: true}\n"
                    "  - {path: ../walks/frames, name: again, profile: urban}\n")
    first, second, third = read_plan(plan)
    assert (first.name, first.path, first.settings.height) == ("a", tmp_path / "walks/a.mp4", 1.45)
    assert first.settings.profile == "field" and first.settings.select == "every:2"
    assert second.settings.times == tmp_path / "walks/t.txt" and second.settings.fps == 15
    assert second.settings.accept_failed_checks and not first.settings.accept_failed_checks
    assert (third.name, third.settings.profile) == ("again", "urban")


@pytest.mark.parametrize("text, words", [
    ("recordings:\n  - {path: a.mp4, hieght: 1.45}\n", ["recordings.0", "hieght", "extra inputs"]),
    ("recordings:\n  - {path: a.mp4}\n  - {path: b.mp4, fps: -1}\n", ["recordings.1", "b.mp4", "fps"]),
    ("recordings:\n  - {height: 1.5}\n", ["recordings.0", "path", "required"]),
    ("recordings: []\n", ["recordings"]),
    ("walks: [a.mp4]\n", ["recordings", "required"]),
    ("recordings:\n  - a.mp4\n", ["recordings.0", "dictionary"]),
    ("recordings: [\n", ["not valid YAML"]),
])
def test_a_bad_plan_is_one_sentence_naming_the_key(tmp_path, text, words):
    plan = tmp_path / "plan.yaml"
    plan.write_text(text)
    with pytest.raises(InputError) as error:
        read_plan(plan)
    for word in words:
        assert word in str(error.value)
    assert "\n" not in str(error.value)


def test_an_empty_or_missing_plan_is_one_sentence(tmp_path):
    with pytest.raises(InputError, match="holds no recording"):
        read_plan(tmp_path)
    with pytest.raises(InputError, match="does not exist"):
        read_plan(tmp_path / "nothing.yaml")
