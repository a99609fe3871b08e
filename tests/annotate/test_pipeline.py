"""egotrav annotate on the synthetic walk: labels, skips, frame selection, and resuming after a kill."""

import json

import cv2
import numpy as np
import pytest

from egotrav.annotate import pipeline
from egotrav.annotate.pipeline import run_annotate, select_frames
from egotrav.config import load_profile
from egotrav.errors import InputError
from egotrav.io.recording import Recording
from egotrav.io.posed import PosedRecording
from egotrav.synthetic import SyntheticWalk


@pytest.fixture(scope="module")
def walk_folder(tmp_path_factory):
    return SyntheticWalk(duration=4.0, fps=5.0).write(tmp_path_factory.mktemp("walk"))


def profile(height=1.36):
    base = load_profile("urban")
    return base.model_copy(update={"footsteps": base.footsteps.model_copy(update={"height": height})})


def walk_recording(folder):
    return Recording(path=folder / "images", times=folder / "times.txt", trajectory=folder / "trajectory.tum",
                     calibration=folder / "camera.yaml")


def annotate(folder, out, **options):
    return run_annotate(PosedRecording.open(walk_recording(folder)), out, profile(), **options)


def test_labels_match_the_synthetic_ground_truth(walk_folder, tmp_path):
    summary = annotate(walk_folder, tmp_path / "data", select="all", overlays=tmp_path / "data" / "overlays")
    assert summary.selected == 20
    # The last 3 s have ever fewer footsteps ahead; the final frames have none in view.
    assert summary.written >= 10 and summary.written + summary.outcomes.get("no footsteps in view", 0) == 20
    records = [json.loads(line) for line in (tmp_path / "data/manifest.jsonl").read_text().splitlines()]
    assert {"id", "source", "frame", "timestamp", "footsteps", "prompts", "rule", "models"} <= set(records[0])
    assert records[0]["rule"] == "prompt_mask" and records[0]["models"] == {"prompt": "classical", "semantic": "none"}
    for record in records[:5]:
        label = cv2.imread(str(tmp_path / "data/labels" / f"{record['id']}.png"), cv2.IMREAD_GRAYSCALE) > 127
        truth = cv2.imread(str(walk_folder / "traversability" / f"{record['frame']:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        assert (label & truth).sum() / (label | truth).sum() > 0.9
    assert len(list((tmp_path / "data/overlays").glob("*.png"))) == summary.written
    assert (tmp_path / "data/config.yaml").is_file()


def test_a_killed_run_resumes_where_it_stopped(walk_folder, tmp_path, monkeypatch):
    batches = []
    original = pipeline.Labeller.label_batch

    def dies_in_the_second_batch(self, frames):
        if batches:
            raise KeyboardInterrupt
        batches.append(len(frames))
        return original(self, frames)

    monkeypatch.setattr(pipeline.Labeller, "label_batch", dies_in_the_second_batch)
    with pytest.raises(KeyboardInterrupt):
        annotate(walk_folder, tmp_path / "data", select="every:2")
    monkeypatch.setattr(pipeline.Labeller, "label_batch", original)
    summary = annotate(walk_folder, tmp_path / "data", select="every:2")
    assert summary.done_before == batches[0] == profile().prompt.batch_size
    fresh = annotate(walk_folder, tmp_path / "fresh", select="every:2")
    assert_same_dataset(tmp_path / "data", tmp_path / "fresh")
    assert fresh.done_before == 0


def assert_same_dataset(first, second):
    for name in ("manifest.jsonl", "skips.jsonl"):
        assert (first / name).read_text().splitlines() == (second / name).read_text().splitlines()
    labels = sorted(p.name for p in (first / "labels").glob("*.png"))
    assert labels == sorted(p.name for p in (second / "labels").glob("*.png"))
    for name in labels:
        assert np.array_equal(cv2.imread(str(first / "labels" / name)), cv2.imread(str(second / "labels" / name)))


def test_the_ray_backend_writes_the_same_dataset(walk_folder, tmp_path):
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        summary = annotate(walk_folder, tmp_path / "ray", select="all", backend="ray", workers=2)
    finally:
        ray.shutdown()
    local = annotate(walk_folder, tmp_path / "local", select="all")
    assert summary.backend == "ray" and summary.written == local.written
    assert_same_dataset(tmp_path / "ray", tmp_path / "local")


def test_frame_selection():
    frames = np.arange(30) / 30.0
    assert select_frames("keyframes", frames, np.array([0.0, 0.2, 0.401, 5.0])) == {0, 6, 12}
    assert select_frames("every:10", frames, frames) == {0, 10, 20}
    assert len(select_frames("all", frames, frames)) == 30
    with pytest.raises(InputError, match="--select"):
        select_frames("some", frames, frames)


def test_annotate_needs_poses_or_a_trajectory(walk_folder, tmp_path):
    with pytest.raises(InputError, match="give a poses folder from egotrav poses, or a trajectory"):
        PosedRecording.open(Recording(path=walk_folder / "images", times=walk_folder / "times.txt"))
    with pytest.raises(InputError, match="not an `egotrav poses` folder"):
        PosedRecording.open(poses=tmp_path)


def test_an_unreadable_frame_is_a_recorded_skip(walk_folder, tmp_path):
    import shutil

    folder = tmp_path / "walk"
    shutil.copytree(walk_folder, folder)
    (folder / "images" / "000003.png").write_bytes(b"not a png")
    summary = annotate(folder, tmp_path / "data", select="every:3")
    assert summary.outcomes["decode error"] == 1
    skips = [json.loads(line) for line in (tmp_path / "data/skips.jsonl").read_text().splitlines()]
    assert {"id": "frame_000003", "reason": "decode error"}.items() <= skips[0].items()


def test_resuming_with_other_scene_points_is_refused(walk_folder, tmp_path):
    """The hidden-footstep check is part of every label: a dataset started without points cannot go on with
    them (or with other points), and each record says what the check saw."""
    from egotrav.io.points import write_ply

    annotate(walk_folder, tmp_path / "data", select="every:8")
    record = json.loads((tmp_path / "data/manifest.jsonl").read_text().splitlines()[0])
    assert record["scene_inputs"] == {"points": None, "depth": None} and record["occluded"] is None
    write_ply(tmp_path / "p.ply", np.array([[0.0, 0, 0]]), np.zeros((1, 3), np.uint8))
    with_points = walk_recording(walk_folder).model_copy(update={"points": tmp_path / "p.ply"})
    with pytest.raises(InputError, match="other points or depth images"):
        run_annotate(PosedRecording.open(with_points), tmp_path / "data", profile(), select="every:4")


def test_depth_images_pair_with_frames_by_name_or_natural_order(tmp_path):
    """2.png comes before 10.png (a video's depth numbered without zeros), and an image folder's depth with
    the same names pairs by name."""
    import cv2

    from egotrav.annotate.pipeline import depth_images
    from egotrav.io.video import ImageFolderFrames

    (tmp_path / "depth").mkdir()
    (tmp_path / "rgb").mkdir()
    for index in range(12):
        cv2.imwrite(str(tmp_path / "depth" / f"{index}.png"), np.full((6, 8), 1000 + index, np.uint16))
        cv2.imwrite(str(tmp_path / "rgb" / f"{index}.png"), np.zeros((6, 8, 3), np.uint8))

    class Video:  # what depth_images reads of a video's frames
        width, height = 8, 6

        def timestamps(self):
            return np.arange(12) / 10

    assert [p.stem for p in depth_images(tmp_path / "depth", Video(), 1000)] == [str(i) for i in range(12)]
    folder = ImageFolderFrames(tmp_path / "rgb", fps=10)
    assert [p.stem for p in depth_images(tmp_path / "depth", folder, 1000)] == [p.stem for p in folder.files]


def test_a_bad_depth_image_mid_run_is_a_recorded_skip(walk_folder, tmp_path):
    """The first depth image is checked before the run; a later one of another size or damaged skips its
    frame, and the run finishes (and resumes) instead of stopping half way."""
    import shutil

    depth = tmp_path / "depth"
    shutil.copytree(walk_folder / "depth", depth)
    cv2.imwrite(str(depth / "000003.png"), np.full((60, 80), 2000, np.uint16))
    (depth / "000006.png").write_bytes(b"not a png")
    recording = walk_recording(walk_folder).model_copy(update={"depth": depth})
    summary = run_annotate(PosedRecording.open(recording), tmp_path / "data", profile(), select="every:3")
    assert summary.outcomes["depth image of another size"] == 1 and summary.outcomes["depth image unreadable"] == 1
    skips = {line["id"]: line["reason"] for line in map(json.loads, (tmp_path / "data/skips.jsonl").read_text().splitlines())}
    assert skips["frame_000003"] == "depth image of another size" and skips["frame_000006"] == "depth image unreadable"
    written = (tmp_path / "data/manifest.jsonl").read_text()
    assert '"frame_000009"' in written  # frames after the bad ones were labelled
    run_annotate(PosedRecording.open(recording), tmp_path / "data", profile(), select="every:3")  # resumes: nothing left to do
    assert (tmp_path / "data/manifest.jsonl").read_text() == written


def test_records_name_their_recording_and_resuming_as_another_is_refused(walk_folder, tmp_path):
    annotate(walk_folder, tmp_path / "data", select="every:10", recording_name="walk_1")
    rows = [json.loads(line) for line in (tmp_path / "data/metadata.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and {row["recording"] for row in rows} == {"walk_1"}
    with pytest.raises(InputError, match="holds labels of the recording walk_1, not walk_2: resuming would mix"):
        annotate(walk_folder, tmp_path / "data", select="every:5", recording_name="walk_2")
    with pytest.raises(InputError, match="recording name must be a plain name"):
        annotate(walk_folder, tmp_path / "other", recording_name="../walk")
