"""Shared fixtures: paths to the bundled sample data (data/, see data/README.md)."""

import fcntl
import json
import os
import shutil
from pathlib import Path

# Tests never touch the network: Hugging Face loaders must fail at once on anything not on disk.
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["TRANSFORMERS_OFFLINE"] = "1"
# OpenMP threads (torch's, COLMAP's) wait for work by spinning: with both pytest workers running them, two
# trainings side by side took 48 s each against 11 s when waiting threads sleep instead (2-core AMD EPYC).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
# Ray starts its workers at niceness 15, so beside the other pytest worker (niceness 0) a Ray task got a few
# percent of a core: the chunked KITTI turn took 1078 s on Ray against 246 s in-process. Tests run them level.
os.environ["RAY_worker_niceness"] = "0"

import pytest

from egotrav.io.dataset import DatasetWriter
from egotrav.synthetic import SyntheticWalk

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def gopro_video() -> Path:
    return DATA / "gopro_max_walk" / "max-heromode.mp4"


def run_once(tmp_path_factory, name: str, make) -> Path:
    """The folder `make(folder)` fills, made once per test session even under `pytest -n 2`: the first
    worker makes it under a lock in the folder all workers share, the others wait and read it."""
    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the session's folder, above each worker's own
    out, done = root / name, root / f"{name}.done"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not done.exists():
            shutil.rmtree(out, ignore_errors=True)
            out.mkdir()
            make(out)
            done.touch()
    return out


def poses_command(out: Path, *arguments) -> None:
    """`egotrav poses ARGUMENTS --out OUT` in a process of its own, as a user runs it: an in-process run in a
    worker that ran other tests first gave another trajectory (not yet explained), while fresh processes
    repeat it byte for byte."""
    from .test_cli import egotrav_process

    result = egotrav_process("poses", *arguments, "--out", out)
    assert result.returncode == 0, result.stderr


@pytest.fixture(scope="session")
def gopro_poses(gopro_video, tmp_path_factory):
    """`egotrav poses` of the bundled GoPro walk at default flags (the output folder and its report): run
    once, read by the poses, annotation and README tests."""
    out = run_once(tmp_path_factory, "gopro_poses", lambda folder: poses_command(folder, gopro_video))
    return out, json.loads((out / "poses.json").read_text())


@pytest.fixture(scope="session")
def walk_dataset(gopro_poses, tmp_path_factory):
    """The automatic labels of the walk's keyframes from the session's poses, with overlays: what the README's
    `egotrav annotate --poses out/poses --out out/dataset --overlays` and the demo's labels stage both run
    (about 50 s of the suite each). Its dataset folder and the run's AnnotateReport."""
    from egotrav.annotate.pipeline import AnnotateReport, run_annotate
    from egotrav.config import load_profile
    from egotrav.io.posed import PosedRecording

    def make(folder):
        dataset = folder / "dataset"
        report = run_annotate(PosedRecording.open(poses=gopro_poses[0]), dataset, load_profile("urban"),
                              overlays=dataset / "overlays")
        (folder / "report.json").write_text(json.dumps(report.to_json()))

    folder = run_once(tmp_path_factory, "walk_dataset", make)
    return folder / "dataset", AnnotateReport.from_json(json.loads((folder / "report.json").read_text()))


#: The bag's span: the walk's first 5 s are enough for the incremental mapper, the IMU's scale and its mounting
#: (mapped in 16 s on a quiet 2-core machine; the whole walk's video takes 110 s).
BAG_SECONDS = 5.0


@pytest.fixture(scope="session")
def walk_bag(gopro_video, tmp_path_factory):
    """A ROS 2 bag of the walk's first BAG_SECONDS (424x240 images, an IMU mounted at an angle, /tf_static)."""
    from .poses.bags import write_walk_bag

    return run_once(tmp_path_factory, "walk_bag", lambda folder: write_walk_bag(
        gopro_video, folder / "walk", tf_static=True, seconds=BAG_SECONDS)) / "walk"


#: The bag's topics, as `egotrav poses` is given them.
BAG_TOPICS = ("--image-topic", "/camera/image_raw", "--imu-topic", "/imu/data")


@pytest.fixture(scope="session")
def bag_poses(walk_bag, tmp_path_factory):
    """`egotrav poses` of the walk's bag at default flags, run once: its folder and report."""
    from egotrav.io.poses_report import PosesReport

    out = run_once(tmp_path_factory, "bag_poses", lambda folder: poses_command(folder, walk_bag, *BAG_TOPICS))
    return out, PosesReport.read(out)


@pytest.fixture(scope="session")
def benchmark_table(tmp_path_factory):
    """`egotrav benchmark --config data/benchmark/benchmark.yaml --quick`'s output folder, run once."""
    from .test_cli import egotrav

    def make(folder):
        result = egotrav("benchmark", "--config", DATA / "benchmark" / "benchmark.yaml", "--out", folder, "--quick")
        assert result.returncode == 0, result.stderr

    return run_once(tmp_path_factory, "benchmark", make)


@pytest.fixture(scope="session")
def kitti_dir() -> Path:
    return DATA / "kitti06"


#: The README's KITTI poses command (its arguments after `egotrav poses`, without --out).
KITTI_POSES = ["data/kitti06/image_0", "--times", "data/kitti06/times.txt", "--calib", "data/kitti06/calib.txt",
               "--height", "1.65"]


@pytest.fixture(scope="session")
def kitti_poses(tmp_path_factory):
    """The README's `egotrav poses` of KITTI 06 (calibrated camera, given height): its folder and report,
    run once, read by the poses and README tests."""
    from egotrav.io.poses_report import PosesReport

    arguments = [DATA.parent / word if word.startswith("data/") else word for word in KITTI_POSES]
    out = run_once(tmp_path_factory, "kitti_poses", lambda folder: poses_command(folder, *arguments))
    return out, PosesReport.read(out)


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """Eight frames of the synthetic walk with their exact traversability as labels."""
    root = tmp_path_factory.mktemp("dataset")
    walk = SyntheticWalk(duration=1.6, fps=5.0, width=128, height=96)
    writer = DatasetWriter(root)
    for index, t in enumerate(walk.frame_times):
        frame = walk.render(t)
        writer.add(f"frame_{index:06d}", frame.rgb, frame.traversability, {"frame": index, "timestamp": float(t)})
    return root


@pytest.fixture(scope="session")
def trained_model(synthetic_dataset, tmp_path_factory) -> dict:
    """A briefly trained estimator (random weights predict nearly one value everywhere, which would hide int8's
    error) and its fp32 and static int8 exports, each with OpenVINO IR beside it: made once, read by the deploy
    tests, which write nothing into it but the runtime's `auto` choice beside a model. `int8_files` lists the
    int8 export's folder as the export left it."""
    from egotrav.config import TrainConfig
    from egotrav.deploy.export import run_export
    from egotrav.train.loop import run_train

    def make(folder):
        run_train([synthetic_dataset], folder / "run", TrainConfig(epochs=2, batch_size=4, lr=1e-3, image_size=64,
                                                               val_fraction=0.25, loss="bce"))
        run_export(folder / "run", folder / "fp32" / "model.onnx", format="openvino")
        run_export(folder / "run", folder / "int8" / "model.onnx", int8=True, calibration=synthetic_dataset,
                   format="openvino")
        (folder / "int8_files.json").write_text(json.dumps(sorted(p.name for p in (folder / "int8").iterdir())))

    folder = run_once(tmp_path_factory, "trained_model", make)
    return {"model": folder / "run", "fp32": folder / "fp32" / "model.onnx", "int8": folder / "int8" / "model.onnx",
            "int8_files": json.loads((folder / "int8_files.json").read_text())}


#: Measured: static int8 moves the briefly trained model's predictions by about 0.004.
INT8_TOLERANCE = 0.02


#: The suite's slowest files, slowest first (minutes each, measured in the suite): `make test` hands files to
#: its two workers in collection order (--no-loadscope-reorder), and a long file begun last kept one worker
#: busy for minutes after the other had finished.
SLOWEST_FIRST = ("test_readme.py", "poses/test_pipeline.py", "test_demo.py", "train/test_loop.py",
                 "poses/test_repeatable.py", "campaign/test_campaign.py", "poses/test_chunks.py",
                 "deploy/test_export_runtime.py", "deploy/test_runtime_backends.py", "test_no_writes_outside.py",
                 "io/test_chapters.py", "test_cli.py")


def pytest_collection_modifyitems(items):
    rank = {f"tests/{name}": index for index, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::")[0], len(rank)))  # stable: the rest keep their order
