"""Training by recording: a campaign folder's labelled recordings (never a left-out one), whole recordings held
out for validation, and the split recorded with names that begin with the recording's."""

import json

import numpy as np
import pytest

from egotrav.config import TrainConfig
from egotrav.errors import InputError
from egotrav.io.dataset import DatasetWriter
from egotrav.train.data import list_samples, split_by_recording, training_recordings
from egotrav.train.loop import run_train


def tiny_dataset(folder, frames=3, seed=0):
    """`frames` 48 x 64 samples, the lower half traversable."""
    writer = DatasetWriter(folder)
    rng = np.random.default_rng(seed)
    label = np.zeros((48, 64), np.float32)
    label[24:] = 1
    for index in range(frames):
        writer.add(f"frame_{index:06d}", rng.integers(0, 255, (48, 64, 3), dtype=np.uint8), label,
                   {"frame": index, "timestamp": index / 10, "confidence": 0.9})
    return folder


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A campaign of three labelled walks and one left out (whose dataset is there, to be sure it is not read)."""
    root = tmp_path_factory.mktemp("campaign")
    entries = []
    for seed, (name, status) in enumerate([("GX0042", "labelled"), ("walk_b", "labelled"), ("walk_c", "labelled"),
                                           ("bad_walk", "left out")]):
        tiny_dataset(root / "datasets" / name, seed=seed)
        entries.append({"name": name, "path": f"walks/{name}.mp4", "status": status,
                        "reason": "the gravity check failed" if status == "left out" else None,
                        "poses": f"poses/{name}", "dataset": f"datasets/{name}"})
    (root / "campaign.json").write_text(json.dumps({"recordings": entries}))
    return root


def test_a_campaign_trains_on_its_labelled_recordings_only(campaign):
    recordings, left_out = training_recordings([campaign])
    assert [r.name for r in recordings] == ["GX0042", "walk_b", "walk_c"]
    assert left_out == {"bad_walk": "the gravity check failed"}
    names = [sample.name for sample in list_samples([campaign])[0]]
    assert len(names) == 9 and {name.split("/")[0] for name in names} == {"GX0042", "walk_b", "walk_c"}


def test_whole_recordings_are_held_out_and_too_many_is_refused(campaign):
    names = [sample.name for sample in list_samples([campaign])[0]]
    parts = split_by_recording(names, 1, seed=0)
    (held,) = parts["recordings"]["val"]
    assert parts["val"] == [n for n in sorted(names) if n.startswith(f"{held}/")]
    assert not any(n.startswith(f"{held}/") for n in parts["train"]) and len(parts["train"]) == 6
    assert split_by_recording(names, 1, seed=0) == parts  # the seed repeats it
    with pytest.raises(InputError, match="--val-recordings 3 would hold out every one of the 3 recordings.*at most 2"):
        split_by_recording(names, 3, seed=0)


def test_plain_dataset_folders_are_one_recording_each_and_names_must_differ(tmp_path):
    first, second = tiny_dataset(tmp_path / "a" / "walk"), tiny_dataset(tmp_path / "b" / "walk")
    other = tiny_dataset(tmp_path / "other")
    assert [r.name for r in training_recordings([first, other])[0]] == ["walk", "other"]
    with pytest.raises(InputError, match="two of the recordings given are named walk"):
        training_recordings([first, second])


def test_a_campaign_with_nothing_labelled_is_one_sentence(tmp_path):
    (tmp_path / "campaign.json").write_text(json.dumps({"recordings": [
        {"name": "a", "path": "a.mp4", "status": "left out", "reason": "too short", "poses": "poses/a",
         "dataset": "datasets/a"}]}))
    with pytest.raises(InputError, match="no recording of the campaign .* is labelled, so none can be trained on "
                                         ".left out: a: too short"):
        training_recordings([tmp_path])


def test_the_runs_split_json_holds_whole_recordings_out(campaign, tmp_path):
    config = TrainConfig(steps=1, batch_size=2, image_size=32, val_recordings=1, augment=False, loss="bce")
    summary = run_train([campaign], tmp_path / "run", config)
    parts = json.loads((tmp_path / "run" / "split.json").read_text())
    (held,) = parts["recordings"]["val"]
    assert summary.val_samples == 3 and summary.val_recordings == [held]
    assert all(name.startswith(f"{held}/") for name in parts["val"])
    assert sorted(parts["recordings"]["train"] + [held]) == ["GX0042", "walk_b", "walk_c"]
    assert parts["recordings_left_out"] == {"bad_walk": "the gravity check failed"}


def test_too_many_validation_recordings_is_refused_before_a_file_is_written(campaign, tmp_path):
    config = TrainConfig(steps=1, batch_size=2, image_size=32, val_recordings=3)
    with pytest.raises(InputError, match="--val-recordings 3 would hold out every one of the 3 recordings"):
        run_train([campaign], tmp_path / "run", config)
    assert not (tmp_path / "run").exists()
