"""A label's confidence: each signal on its own, their weighted mean, and the manifest of the synthetic walk,
where prompts moved onto an obstacle must lower it."""

import json

import numpy as np
import pytest

from egotrav.io.posed import PosedRecording
from egotrav.annotate import confidence, pipeline
from egotrav.config import ConfidenceConfig
from egotrav.synthetic import OBSTACLE, SyntheticWalk

from .test_pipeline import annotate


def test_leave_one_out_subsets():
    prompts = np.array([[1.0, 1], [2, 2], [3, 3]])
    subsets = confidence.prompt_subsets(prompts)
    assert [s.tolist() for s in subsets] == [[[2, 2], [3, 3]], [[1, 1], [3, 3]], [[1, 1], [2, 2]]]
    assert confidence.prompt_subsets(prompts[:1]) == []


def test_mask_agreement_is_the_mean_iou_and_a_missing_mask_counts_zero():
    mask = np.zeros((4, 4), bool)
    mask[:2] = True
    half = np.zeros_like(mask)
    half[:1] = True
    assert confidence.mask_agreement(mask, [mask, half]) == pytest.approx(0.75)
    assert confidence.mask_agreement(mask, [mask, None]) == pytest.approx(0.5)
    assert confidence.mask_agreement(mask, []) is None


def test_footstep_coverage_counts_footsteps_on_the_label():
    values = np.zeros((10, 10), np.float32)
    values[5:] = 0.25  # a road label (0.25) still counts as covered
    pixels = np.array([[2.0, 7], [3, 8], [4, 1], [5, 2]])
    assert confidence.footstep_coverage(values, pixels) == 0.5
    assert confidence.footstep_coverage(values, np.zeros((0, 2))) is None


def test_colour_consistency_is_the_share_of_the_label_like_the_walked_surface():
    image = np.full((20, 20, 3), 128, np.uint8)
    image[:, 15:] = (30, 160, 40)  # green grass beside a grey path
    values = np.zeros((20, 20), np.float32)
    values[:, 10:] = 1  # the label takes 5 columns of path and 5 of grass
    pixels = np.array([[11.0, 5], [12, 10], [13, 15]])
    assert confidence.colour_consistency(image, values, pixels, ConfidenceConfig()) == pytest.approx(0.5)
    assert confidence.colour_consistency(image, np.zeros_like(values), pixels, ConfidenceConfig()) is None


def test_the_confidence_is_the_weighted_mean_of_the_measured_signals():
    config = ConfidenceConfig(prompt_agreement=1, footstep_coverage=3, colour_consistency=0, footstep_visibility=0,
                              neighbour_agreement=0, caps=[])
    assert confidence.combine({"prompt_agreement": 0.2, "footstep_coverage": 0.6, "colour_consistency": 0.0},
                              config) == pytest.approx(0.5)
    assert confidence.combine({"prompt_agreement": None, "footstep_coverage": 0.6}, config) == pytest.approx(0.6)
    assert confidence.combine({"prompt_agreement": None, "footstep_coverage": None}, config) is None
    with pytest.raises(ValueError, match="at least one confidence weight"):
        ConfidenceConfig(prompt_agreement=0, footstep_coverage=0, colour_consistency=0, footstep_visibility=0,
                         neighbour_agreement=0)


def test_prompts_moved_onto_an_obstacle_lower_the_confidence(tmp_path, monkeypatch):
    """Frame 5 of the synthetic walk sees the bench; its footsteps are moved onto the bench's face, as a
    track hidden behind it would project. The manifest records the confidence and every signal, each in
    [0, 1], and the broken frame's confidence falls below the clean frames'."""
    walk = SyntheticWalk(duration=4.0, fps=5.0)
    folder = walk.write(tmp_path / "walk")
    bench = np.argwhere(walk.render(walk.frame_times[5]).semantic == OBSTACLE)[:, ::-1].astype(float)
    assert len(bench) > 100
    original = pipeline.footsteps_in_frame

    def moved_onto_the_bench(track, camera, frame, timestamp, config):
        steps = original(track, camera, frame, timestamp, config)
        if frame != 5:
            return steps
        from dataclasses import replace

        spots = bench[np.linspace(0, len(bench) - 1, len(steps.pixels)).astype(int)]
        return replace(steps, pixels=spots, prompts=spots[np.linspace(0, len(spots) - 1, len(steps.prompts)).astype(int)])

    monkeypatch.setattr(pipeline, "footsteps_in_frame", moved_onto_the_bench)
    annotate(folder, tmp_path / "data", select="every:1")
    records = {r["frame"]: r for r in map(json.loads, (tmp_path / "data/manifest.jsonl").read_text().splitlines())
               if "skip" not in r}
    for record in records.values():
        assert 0 <= record["confidence"] <= 1
        assert set(record["confidence_signals"]) == set(ConfidenceConfig().weights())
        assert all(v is None or 0 <= v <= 1 for v in record["confidence_signals"].values())
    assert 5 in records
    clean = [r["confidence"] for frame, r in records.items() if frame != 5]
    assert records[5]["confidence"] < min(clean), (records[5], clean)


def test_prompt_agreement_is_measured_when_it_has_a_weight(tmp_path):
    from egotrav.annotate.pipeline import run_annotate

    from .test_pipeline import profile, walk_recording

    folder = SyntheticWalk(duration=2.0, fps=5.0).write(tmp_path / "walk")
    weighted = profile().model_copy(update={"confidence": ConfidenceConfig(prompt_agreement=0.5)})
    run_annotate(PosedRecording.open(walk_recording(folder)), tmp_path / "data", weighted, select="every:4")
    records = [json.loads(line) for line in (tmp_path / "data/manifest.jsonl").read_text().splitlines()]
    assert records and all(0.9 <= r["confidence_signals"]["prompt_agreement"] <= 1 for r in records)


def test_ground_agreement_carries_a_label_through_the_ground_plane():
    """Two frames 0.5 s apart on the synthetic walk: their exact labels agree through the ground homography,
    a label moved sideways by a fifth of the frame does not, and an empty common ground is not judged."""
    walk = SyntheticWalk(duration=4.0, fps=10.0)
    (a, b), config = walk.frame_times[[10, 15]], ConfidenceConfig()
    label_a, label_b = (walk.render(t).traversability for t in (a, b))
    pose_a, pose_b = walk.poses(np.array([a, b]))
    up, ground = np.array([0.0, 0, 1]), 0.12  # the sidewalk's top
    same = confidence.ground_agreement(label_a, pose_a, label_b, pose_b, walk.camera, up, ground, config)
    moved = confidence.ground_agreement(np.roll(label_a, walk.width // 5, axis=1), pose_a, label_b, pose_b,
                                        walk.camera, up, ground, config)
    assert same > 0.95 and moved < 0.6, (same, moved)
    assert confidence.ground_agreement(np.zeros_like(label_a), pose_a, np.zeros_like(label_b), pose_b, walk.camera,
                                       up, ground, config) is None


def test_annotate_with_scene_points_records_hidden_footsteps_and_neighbour_agreement(tmp_path):
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.io.points import write_ply

    from .test_pipeline import profile, walk_recording

    walk = SyntheticWalk(duration=3.0, fps=5.0)
    folder = walk.write(tmp_path / "walk")
    points = walk.points()
    write_ply(tmp_path / "points.ply", points, np.zeros((len(points), 3), np.uint8))
    weighted = profile().model_copy(update={"confidence": ConfidenceConfig(neighbour_agreement=1, footstep_visibility=1)})
    recording = walk_recording(folder).model_copy(update={"points": tmp_path / "points.ply"})
    run_annotate(PosedRecording.open(recording), tmp_path / "data", weighted, select="every:2")
    records = [json.loads(line) for line in (tmp_path / "data/manifest.jsonl").read_text().splitlines()]
    assert len(records) >= 3
    for record in records:
        signals = record["confidence_signals"]
        assert record["occluded"] == [] and signals["footstep_visibility"] == 1.0
        assert 0.8 <= signals["neighbour_agreement"] <= 1, signals
        assert record["confidence"] == pytest.approx(confidence.combine(signals, weighted.confidence), abs=1e-4)
    metadata = [json.loads(line) for line in (tmp_path / "data/metadata.jsonl").read_text().splitlines()]
    assert [m["confidence"] for m in metadata] == [r["confidence"] for r in records]

    # The walk's depth images give the same answer: nothing hides the walker's footsteps.
    with_depth = walk_recording(folder).model_copy(update={"depth": folder / "depth"})
    run_annotate(PosedRecording.open(with_depth), tmp_path / "depth_data", weighted, select="every:2")
    for line in (tmp_path / "depth_data/manifest.jsonl").read_text().splitlines():
        record = json.loads(line)
        assert record["occluded"] == [] and record["confidence_signals"]["footstep_visibility"] == 1.0


def test_a_label_above_the_horizon_caps_the_confidence():
    """The walk's exact sidewalk label looks at the ground; a label on the building and sky above the horizon
    does not, and its on_ground share bounds the confidence however well the weighted signals agree."""
    walk = SyntheticWalk(duration=1.0, fps=10.0)
    t = walk.frame_times[0]
    frame, pose = walk.render(t), walk.poses(np.array([t]))[0]
    up, ground, config = np.array([0.0, 0, 1]), 0.12, ConfidenceConfig()
    assert confidence.on_ground(frame.traversability, pose, walk.camera, up, ground, config) > 0.99  # all but beyond 50 m
    above = np.zeros_like(frame.traversability)
    above[:25] = 1  # the horizon is at row 119.5 - 192 tan(25 deg) = 30: above it, facades and sky
    assert confidence.on_ground(above, pose, walk.camera, up, ground, config) == 0.0
    assert confidence.on_ground(np.zeros_like(above), pose, walk.camera, up, ground, config) is None
    signals = {"footstep_coverage": 1.0, "colour_consistency": 1.0, "neighbour_agreement": 0.95, "on_ground": 0.8}
    assert confidence.combine(signals, config) == 0.8
    assert confidence.combine({**signals, "on_ground": None}, config) > 0.95


def test_neighbours_too_close_in_time_are_skipped():
    """A sample 50 ms away would agree with anything; with an empty label there it would also drag the
    agreement down. The neighbours are the nearest samples at least neighbour_min_gap_s away."""
    walk = SyntheticWalk(duration=2.0, fps=20.0)
    times = [0.0, 0.05, 0.6]
    labels = {f"s{i}": (lambda t=t, i=i: np.zeros((walk.height, walk.width), np.float32) if i == 1
                        else walk.render(t).traversability) for i, t in enumerate(times)}
    records = [{"id": f"s{i}", "timestamp": t, "ground_height": 0.12} for i, t in enumerate(times)]
    scores = confidence.neighbour_agreements(records, labels, walk.trajectory(), walk.camera, ConfidenceConfig())
    assert scores["s0"] > 0.9, scores
    everything = confidence.neighbour_agreements(records, labels, walk.trajectory(), walk.camera,
                                                 ConfidenceConfig(neighbour_min_gap_s=0))
    assert everything["s0"] < 0.6, everything


def test_a_track_bent_behind_an_obstacle_is_seen_through_the_scene_points(tmp_path, monkeypatch):
    """Frame 5's track is bent behind the obstacles in view (its middle third on their pixels, a metre
    beyond them), as when the walker went round them. With the walk's scene points those footsteps are
    hidden: none of them is a prompt, the manifest lists them, and footstep_visibility falls below 1 while
    every clean frame keeps 1."""
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.io.points import write_ply
    from egotrav.synthetic import inject_failure

    from .test_pipeline import profile, walk_recording

    walk = SyntheticWalk(duration=4.0, fps=5.0)
    folder = walk.write(tmp_path / "walk")
    points = walk.points()
    write_ply(tmp_path / "points.ply", points, np.zeros((len(points), 3), np.uint8))
    original, bent = pipeline.footsteps_in_frame, {}

    def behind_an_obstacle(track, camera, frame, timestamp, config):
        steps = original(track, camera, frame, timestamp, config)
        if frame != 5:
            return steps
        bent["steps"] = inject_failure(steps, walk.render(timestamp), "track_behind_obstacle", np.random.default_rng(0))
        return bent["steps"]

    monkeypatch.setattr(pipeline, "footsteps_in_frame", behind_an_obstacle)
    recording = walk_recording(folder).model_copy(update={"points": tmp_path / "points.ply"})
    run_annotate(PosedRecording.open(recording), tmp_path / "data", profile(), select="every:1")
    records = {r["frame"]: r for r in map(json.loads, (tmp_path / "data/manifest.jsonl").read_text().splitlines())}
    obstacle = walk.render(walk.frame_times[5]).semantic == OBSTACLE
    hidden = np.array(records[5]["occluded"])
    assert len(hidden) >= 3 and obstacle[tuple(np.round(hidden[:, ::-1]).astype(int).T)].all()
    assert not any(obstacle[round(v), round(u)] for u, v in records[5]["prompts"])
    assert records[5]["confidence_signals"]["footstep_visibility"] < 1
    assert all(r["confidence_signals"]["footstep_visibility"] == 1 for f, r in records.items() if f != 5)
