"""egotrav poses on a recording longer than a chunk: overlapping chunks mapped on their own, one merged
trajectory, and footsteps and labels whose geometry does not change with the chunking."""

import json

import numpy as np
import pytest

from egotrav.annotate.footsteps import PoseChunks, Posed, footsteps_in_frame, pose_chunks, for_poses
from egotrav.camera import CameraModel
from egotrav.config import FootstepsConfig, PosesConfig
from egotrav.errors import InputError
from egotrav.geometry import make_pose
from egotrav.io.recording import Recording
from egotrav.io.trajectory import Trajectory, read_tum
from egotrav.poses.pipeline import chunk_spans, run_poses
from egotrav.io.posed import PosedRecording
from egotrav.io.poses_report import PosesReport

#: Two chunks on the walk's 5 s bag (conftest.BAG_SECONDS): 0-4.4 s and 0.6-5 s.
SMALL_CHUNKS = {"chunk_seconds": 4.4, "chunk_overlap_seconds": 3.4}


def test_chunks_overlap_by_the_overlap_and_the_last_runs_to_the_end():
    times = np.arange(0.0, 10.5, 1 / 30)
    assert chunk_spans(times, 120.0, 10.0) == [(0.0, times[-1])]  # a short clip stays one chunk
    spans = chunk_spans(times, 6.0, 3.5)
    assert spans[:2] == [(0.0, 6.0), (2.5, 8.5)] and spans[2] == (times[-1] - 6.0, times[-1])  # a whole chunk
    # Every frame's next 3.5 s (or what is left of the recording) lies whole inside one chunk.
    for t in times:
        assert any(start <= t and min(t + 3.5, times[-1]) <= end for start, end in spans)


def test_a_short_tail_is_mapped_with_the_chunk_before_it():
    # The 4x walk (42 s) in 20 s chunks: 2 s past the third chunk's end made a 12 s fourth chunk of its own.
    walk = np.arange(0.0, 42.0 + 1e-9, 1 / 30)
    assert chunk_spans(walk, 20.0, 10.0) == [(0.0, 20.0), (10.0, 30.0), (20.0, walk[-1])]
    assert len(chunk_spans(walk[walk <= 22.0], 20.0, 10.0)) == 1  # 2 s past one chunk: still one
    assert chunk_spans(walk[walk <= 25.0], 20.0, 10.0)[-1] == (5.0, 25.0)  # half a step past: a chunk of its own
    # The 8x walk (84 s) in 20 s chunks overlapping 6 s: the last is 64-84 s, not a 14 s chunk from 70 s.
    walk = np.arange(0.0, 84.0 + 1e-9, 1 / 30)
    assert chunk_spans(walk, 20.0, 6.0)[-2:] == [(56.0, 76.0), (walk[-1] - 20.0, walk[-1])]


def test_a_frame_takes_the_first_chunk_that_holds_its_horizon():
    camera = CameraModel(300.0, 300.0, 320.0, 180.0, width=640, height=360)
    config = FootstepsConfig(height=1.5, horizon=3.0)

    def chunk(start, end):
        times = np.arange(start, end + 1e-9, 0.5)
        return Posed(Trajectory(times, make_pose(np.tile(np.eye(3), (len(times), 1, 1)), np.zeros((len(times), 3)))),
                     camera, config)

    first, second = chunk(0.0, 6.0), chunk(2.5, 10.5)
    chunks = PoseChunks([first, second])
    assert chunks.at(1.0) is first and chunks.at(3.0) is first  # 3 + 3 s still inside the first
    assert chunks.at(3.5) is second  # 6.5 s is past the first chunk's end
    assert chunks.at(9.0) is second  # the recording ends first: the chunk reaching furthest
    assert chunks.at(11.0) is None


@pytest.fixture(scope="module")
def walk_poses(walk_bag, bag_poses, tmp_path_factory):
    """The walk's 5 s bag (424x240, IMU) mapped whole (the session's run at default flags) and in two chunks
    given the lens the whole run estimated: a chunk of a few seconds alone does not pin the lens down
    (estimated per 6 s chunk of the walk at 640x360, the footsteps moved 4-5 px from the whole run's, and two
    runs of the same chunk differed by 2 px), so what is measured here is what the chunking itself changes."""
    (whole, report), chunked = bag_poses, tmp_path_factory.mktemp("chunked_bag")
    return {"whole": whole, "chunked": chunked}, report, run_poses(
        bag_recording(walk_bag), chunked, PosesConfig(**SMALL_CHUNKS), calib=whole / "camera.yaml")


def test_a_long_recording_is_mapped_in_chunks_and_merged(walk_poses):
    folders, whole, report = walk_poses
    assert not whole.chunks and len(report.chunks) == 2
    saved = json.loads((folders["chunked"] / "poses.json").read_text())
    starts = [c["span_s"][0] for c in saved["chunks"]]  # on the bag's clock
    assert np.subtract(starts, starts[0]) == pytest.approx([0.0, 0.6], abs=0.05)
    for index, chunk in enumerate(saved["chunks"]):
        own = PosesReport.read(folders["chunked"] / chunk["folder"])  # each chunk is a poses folder of its own
        assert (own.folder / "colmap/database.db").is_file()
        assert chunk["checks"] == json.loads((own.folder / "poses.json").read_text())["checks"]
        assert f"chunk {index:03d} registered_fraction" in saved["checks"]
    assert [j["chunks"] for j in saved["junctions"]] == [[0, 1]]
    for junction in saved["junctions"]:
        assert junction["shared_keyframes"] >= 10 and junction["residual_fraction"] < 0.05
        assert abs(junction["scale_ratio"] - 1) < 0.1  # each chunk's own height scale agrees with the next
    assert saved["checks"]["scale_along_track"]["passed"] and saved["failed_checks"] is None
    merged = read_tum(folders["chunked"] / "trajectory.tum")
    assert len(merged.timestamps) == report.registered_keyframes == whole.registered_keyframes
    assert report.path_length_m == pytest.approx(whole.path_length_m, rel=0.05)


def test_chunked_footsteps_match_the_unchunked_ones(walk_poses, tmp_path):
    from egotrav.annotate.footsteps import read_footsteps, run_footsteps

    folders, _, _ = walk_poses
    differences, counts = [], {}
    steps = {}
    for name in ("whole", "chunked"):
        posed = PosedRecording.open(poses=folders[name])
        config = FootstepsConfig(horizon=3.0)
        counts[name] = run_footsteps(posed, tmp_path / f"{name}.jsonl", config)
        chunks = pose_chunks(posed, for_poses(config, posed))
        steps[name] = {}
        for index, t in enumerate(posed.source.timestamps()):
            chunk = chunks.at(t)
            if chunk is not None:
                steps[name][index] = footsteps_in_frame(chunk.track, chunk.camera, index, t, chunk.config)
    assert counts["chunked"].with_pose == counts["whole"].with_pose > 100
    assert len(read_footsteps(tmp_path / "chunked.jsonl")) == counts["chunked"].with_pose
    for index, whole in steps["whole"].items():
        chunked = steps["chunked"][index]
        shared, here, there = np.intersect1d(whole.times, chunked.times, return_indices=True)
        differences += list(np.linalg.norm(whole.pixels[here] - chunked.pixels[there], axis=1))
    print(f"footsteps chunked vs whole: median {np.median(differences):.2f} px, 90th percentile "
          f"{np.percentile(differences, 90):.2f} px over {len(differences)} footsteps")
    assert len(differences) > 500 and np.median(differences) < 2.0


def test_a_horizon_longer_than_the_overlap_is_refused(walk_poses):
    folders, _, _ = walk_poses
    posed = PosedRecording.open(poses=folders["chunked"])
    config = FootstepsConfig(height=posed.height, horizon=4.5)
    with pytest.raises(InputError, match="overlapping by 3.4 s, shorter than the footsteps' horizon of 4.5 s"):
        pose_chunks(posed, config)


def test_chunked_labels_match_the_unchunked_ones(walk_poses, tmp_path):
    import cv2

    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import load_profile

    folders, _, _ = walk_poses
    (tmp_path / "frames.txt").write_text("15\n90\n")  # one in each chunk
    labels = {}
    for name in ("whole", "chunked"):
        summary = run_annotate(PosedRecording.open(poses=folders[name]), tmp_path / name, load_profile("urban"),
                               select=f"list:{tmp_path / 'frames.txt'}")
        assert summary.written == 2
        labels[name] = [cv2.imread(str(tmp_path / name / f"labels/frame_{frame:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
                        for frame in (15, 90)]
    for whole, chunked in zip(labels["whole"], labels["chunked"]):
        assert (whole & chunked).sum() / (whole | chunked).sum() > 0.9


def bag_recording(walk_bag) -> Recording:
    from ..conftest import BAG_TOPICS

    return Recording(path=walk_bag, image_topic=BAG_TOPICS[1], imu_topic=BAG_TOPICS[3])


def test_a_finished_chunk_is_never_mapped_again(walk_poses, walk_bag, tmp_path):
    import shutil

    folders, _, report = walk_poses
    out, config, calib = tmp_path / "chunked", PosesConfig(**SMALL_CHUNKS), folders["whole"] / "camera.yaml"
    shutil.copytree(folders["chunked"], out)
    logs = sorted(out.glob("chunks/*/colmap/colmap.log"))
    stamps = [log.stat().st_mtime_ns for log in logs]
    again = run_poses(bag_recording(walk_bag), out, config, calib=calib)
    assert [log.stat().st_mtime_ns for log in logs] == stamps and len(stamps) == 2
    assert again.chunks == report.chunks and again.junctions == report.junctions
    # A chunk whose record of its settings does not match is mapped again, and only that one: here without
    # the chunk before's database, so every pair is matched again, to the same trajectory byte for byte.
    shared = (out / "chunks/001/trajectory.tum").read_bytes()
    assert report.chunks[1]["matched_pairs_copied"] >= 10 and report.chunks[0]["matched_pairs_copied"] == 0
    (out / "chunks/001/chunk.json").write_text("{}")
    (out / "chunks/000/colmap/database.db").rename(out / "moved.db")
    again = run_poses(bag_recording(walk_bag), out, config, calib=calib)
    assert [log.stat().st_mtime_ns == stamp for log, stamp in zip(logs, stamps)] == [True, False]
    assert again.chunks[1]["matched_pairs_copied"] == 0
    assert (out / "chunks/001/trajectory.tum").read_bytes() == shared


def test_ray_maps_the_same_chunks(walk_poses, walk_bag, tmp_path):
    import shutil

    import ray

    folders, _, report = walk_poses
    # The first chunk finished already (copied from the local run): Ray maps the second and the merge reads
    # both.
    shutil.copytree(folders["chunked"] / report.chunks[0]["folder"], tmp_path / report.chunks[0]["folder"])
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = run_poses(bag_recording(walk_bag), tmp_path, PosesConfig(**SMALL_CHUNKS), backend="ray",
                           calib=folders["whole"] / "camera.yaml")
    finally:
        ray.shutdown()
    assert [c["registered_keyframes"] for c in on_ray.chunks] == [c["registered_keyframes"] for c in report.chunks]
    assert (tmp_path / report.chunks[1]["folder"] / "colmap/colmap.log").is_file()  # mapped in a Ray task
    for chunk in report.chunks:  # poses repeat byte for byte (test_repeatable.py), in a Ray worker too
        local, remote = ((root / chunk["folder"] / "trajectory.tum").read_bytes()
                         for root in (folders["chunked"], tmp_path))
        assert local == remote, chunk["folder"]
    assert (folders["chunked"] / "trajectory.tum").read_bytes() == (tmp_path / "trajectory.tum").read_bytes()


def made_up_chunks(scale_errors: list[float]) -> list[Trajectory]:
    """A 50 s stretch of the synthetic city-block loop round its first corner, cut into 20 s chunks
    overlapping by 10 s, each in a world of its own (turned, shifted) and metric up to its scale error."""
    from scipy.spatial.transform import Rotation

    from egotrav.synthetic import CityBlockLoop

    loop = CityBlockLoop(start=60.0)
    rng = np.random.default_rng(0)
    tracks = []
    for index, error in enumerate(scale_errors):
        times = np.round(np.arange(60.0 + 10 * index, 80.0 + 10 * index + 1e-9, 0.2), 6)  # shared: equal
        poses = loop.poses(times)
        turn = Rotation.from_euler("z", rng.uniform(-np.pi, np.pi)).as_matrix()
        poses[:, :3, :3] = turn @ poses[:, :3, :3]
        poses[:, :3, 3] = (1 + error) * poses[:, :3, 3] @ turn.T + rng.normal(0, 50, 3)
        tracks.append(Trajectory(times, poses))
    return tracks


def test_scale_along_track_refuses_one_chunk_with_its_scale_off():
    from egotrav.poses.pipeline import chain_chunks, scale_along_track

    tolerance = PosesConfig().scale_tolerance
    chain, junctions = chain_chunks(made_up_chunks([0.0, 0.0, 0.0, 0.0]))
    assert scale_along_track(chain, tolerance).passed and scale_along_track(chain, tolerance).value < 1e-9
    assert all(j["residual_fraction"] < 1e-9 for j in junctions)
    # The third chunk's scale 25 % long: its junctions still fit (a similarity absorbs it), the scales do not.
    chain, junctions = chain_chunks(made_up_chunks([0.0, 0.0, 0.25, 0.0]))
    check = scale_along_track(chain, tolerance)
    assert check.passed is False and check.value == pytest.approx(0.25, abs=1e-6)
    assert all(j["residual_fraction"] < 1e-9 for j in junctions)
    assert scale_along_track(chain_chunks(made_up_chunks([0.0, 0.1, 0.0]))[0], tolerance).passed  # within 15 %


def test_a_chunk_makes_the_database_it_would_make_without_copying(walk_poses, tmp_path):
    """Features and matched pairs copied from an overlapping chunk's database give the same database as
    making them all, table by table; where the first chunk estimated its own lens, the copied matches are
    verified again with this chunk's (chunk 001 of a run without --calib)."""
    import sqlite3

    from egotrav.io.calibration import read_calibration
    from egotrav.poses import sfm

    folders, _, _ = walk_poses
    images = folders["chunked"] / "keyframes"
    names = sorted(p.name for p in images.glob("*.png"))[:12]
    camera = read_calibration(folders["whole"] / "camera.yaml").camera
    config = PosesConfig()

    def database(name: str, keyframes: list[str], lens, earlier=None) -> tuple[dict, int]:
        path = tmp_path / f"{name}.db"
        sfm._features(images, keyframes, path, config, 424, 240, lens, earlier)
        copied = 0 if earlier is None else sfm._copy_matches(earlier, path)
        sfm._matches(path, config)
        with sqlite3.connect(path) as db:
            tables = ("images", "keypoints", "descriptors", "frames", "frame_data", "cameras", "matches",
                      "two_view_geometries")
            return {t: db.execute(f"SELECT * FROM {t} ORDER BY 1").fetchall() for t in tables}, copied

    database("first", names[:8], None)  # its lens a prior, as chunk 000's without --calib
    made, _ = database("made", names[4:], camera)
    copied, pairs = database("copied", names[4:], camera, tmp_path / "first.db")
    assert pairs == 6 and made["two_view_geometries"]  # the 4 shared keyframes' pairs
    assert copied == made
    database("second", names[:8], camera)  # the same lens: the verified geometries are copied too
    again, pairs = database("again", names[4:], camera, tmp_path / "second.db")
    assert pairs == 6 and again == made
