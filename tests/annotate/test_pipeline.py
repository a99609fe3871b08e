"""egotrav annotate on the synthetic walk: labels, skips, frame selection, and resuming after a kill."""

import json

import cv2
import numpy as np
import pytest

from egotrav.annotate import pipeline
from egotrav.annotate.pipeline import run_annotate, select_frames
from egotrav.config import load_profile
from egotrav.errors import InputError
from egotrav.synthetic import SyntheticWalk


@pytest.fixture(scope="module")
def walk_folder(tmp_path_factory):
    return SyntheticWalk(duration=4.0, fps=5.0).write(tmp_path_factory.mktemp("walk"))


def profile(height=1.36):
    base = load_profile("urban")
    return base.model_copy(update={"footsteps": base.footsteps.model_copy(update={"height": height})})


def annotate(folder, out, **options):
    return run_annotate(folder / "images", out, profile(), folder / "trajectory.tum", folder / "camera.yaml",
                        times=folder / "times.txt", **options)


def test_labels_match_the_synthetic_ground_truth(walk_folder, tmp_path):
    summary = annotate(walk_folder, tmp_path / "data", select="all", overlays=True)
    assert summary["selected"] == 20
    # The last 3 s have ever fewer footsteps ahead; the final frames have none in view.
    assert summary["written"] >= 10 and summary["written"] + summary.get("no footsteps in view", 0) == 20
    records = [json.loads(line) for line in (tmp_path / "data/manifest.jsonl").read_text().splitlines()]
    assert {"id", "source", "frame", "timestamp", "footsteps", "prompts", "rule", "models"} <= set(records[0])
    assert records[0]["rule"] == "prompt_mask" and records[0]["models"] == {"prompt": "classical", "semantic": "none"}
    for record in records[:5]:
        label = cv2.imread(str(tmp_path / "data/labels" / f"{record['id']}.png"), cv2.IMREAD_GRAYSCALE) > 127
        truth = cv2.imread(str(walk_folder / "traversability" / f"{record['frame']:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        assert (label & truth).sum() / (label | truth).sum() > 0.9
    assert len(list((tmp_path / "data/overlays").glob("*.png"))) == summary["written"]
    assert (tmp_path / "data/config.yaml").is_file()


def test_a_killed_run_resumes_where_it_stopped(walk_folder, tmp_path, monkeypatch):
    calls = []
    original = pipeline._label_frame

    def dies_after_three(*args):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(args[1])
        return original(*args)

    monkeypatch.setattr(pipeline, "_label_frame", dies_after_three)
    with pytest.raises(KeyboardInterrupt):
        annotate(walk_folder, tmp_path / "data", select="every:2")
    monkeypatch.setattr(pipeline, "_label_frame", original)
    summary = annotate(walk_folder, tmp_path / "data", select="every:2")
    assert summary["done_before"] == 3
    fresh = annotate(walk_folder, tmp_path / "fresh", select="every:2")
    for name in ("manifest.jsonl", "skips.jsonl"):
        resumed = sorted((tmp_path / "data" / name).read_text().splitlines())
        assert resumed == sorted((tmp_path / "fresh" / name).read_text().splitlines())
    assert fresh["done_before"] == 0


def test_frame_selection():
    frames = np.arange(30) / 30.0
    assert select_frames("keyframes", frames, np.array([0.0, 0.2, 0.401, 5.0])) == {0, 6, 12}
    assert select_frames("every:10", frames, frames) == {0, 10, 20}
    assert len(select_frames("all", frames, frames)) == 30
    with pytest.raises(InputError, match="--select"):
        select_frames("some", frames, frames)


def test_annotate_needs_poses_or_a_trajectory(walk_folder, tmp_path):
    with pytest.raises(InputError, match="--poses DIR, or --trajectory"):
        run_annotate(walk_folder / "images", tmp_path, profile(), times=walk_folder / "times.txt")
    with pytest.raises(InputError, match="not an `egotrav poses` folder"):
        run_annotate(walk_folder / "images", tmp_path, profile(), poses=tmp_path)
