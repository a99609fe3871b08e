"""Every verb under bad input: exit status 2, one sentence on stderr, no traceback, and nothing written that
looks like a result. The cases run in-process through `egotrav.cli.main`, so a few hundred cost seconds.

Each case builds its broken input under its own temporary folder and returns the command line; the words
listed with it must appear in the sentence, so a case also checks that the sentence names the problem.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from egotrav.config import TrainConfig
from egotrav.io.lock import LOCK_NAME, exclusive
from egotrav.synthetic import SyntheticWalk

from .test_cli import PROGRESS, egotrav


@dataclass
class World:
    """Good inputs every case may read (never write): a synthetic walk, a KITTI clip, a dataset, a trained
    run, a labelled set, an RGB-D folder, a map, a benchmark config and tiny random models."""

    root: Path
    data: Path

    @property
    def walk(self) -> Path:
        return self.root / "walk"

    @property
    def kitti(self) -> Path:
        return self.data / "kitti06"

    @property
    def dataset(self) -> Path:
        return self.root / "dataset"

    @property
    def run(self) -> Path:
        return self.root / "run"

    @property
    def labelled(self) -> Path:
        return self.root / "labelled"

    @property
    def rgbd(self) -> Path:
        return self.data / "kitti_depth"

    @property
    def map(self) -> Path:
        return self.root / "map"

    @property
    def ade(self) -> Path:
        return self.root / "segformer_ade"


@pytest.fixture(scope="module")
def world(tmp_path_factory, data_dir, synthetic_dataset) -> World:
    from egotrav.deploy.navigate import run_map
    from egotrav.config import load_profile
    from egotrav.io.recording import Recording
    from egotrav.model.baselines import save_random_semantic_model
    from egotrav.train.loop import run_train

    root = tmp_path_factory.mktemp("world")
    world = World(root, data_dir)
    SyntheticWalk(duration=3.0, fps=5.0).write(world.walk)
    shutil.copytree(synthetic_dataset, world.dataset)
    run_train([world.dataset], world.run, TrainConfig(epochs=1, batch_size=4, image_size=64, val_fraction=0.25, loss="bce"))
    from egotrav.evaluate.labels import run_labels_convert

    run_labels_convert(data_dir / "camvid", world.labelled, "camvid")
    config = load_profile("urban").map.model_copy(update={"size": 20.0, "resolution": 0.2, "depth_scale": 256.0})
    run_map(Recording(path=world.rgbd, calibration=world.rgbd / "intrinsics.txt"), world.map, config,
            model=None, traversability=world.rgbd / "traversability", up=None)
    save_random_semantic_model("segformer", world.ade, ["road", "sidewalk", "grass", "earth", "path", "wall", "sky"],
                               size="tiny")
    return world


# --- helpers that build broken inputs ------------------------------------------------------------------------

def text(tmp: Path, name: str, content: str | bytes) -> Path:
    path = tmp / name
    path.parent.mkdir(parents=True, exist_ok=True)
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    return path


def copy(source: Path, tmp: Path, name: str | None = None) -> Path:
    target = tmp / (name or source.name)
    (shutil.copytree if source.is_dir() else shutil.copy)(source, target)
    return target


def walk_camera(w: World, tmp: Path, **values) -> Path:
    """The walk's ORB-SLAM3 settings with some entries replaced, e.g. fx="0.0"."""
    content = (w.walk / "camera.yaml").read_text()
    for key, value in values.items():
        content = re.sub(rf"(Camera1?\.{key}:)\s*\S+", rf"\g<1> {value}", content)
    return text(tmp, "camera.yaml", content)


def footsteps(w: World, tmp: Path, **changes) -> list:
    """`egotrav footsteps` on the synthetic walk, with some flags replaced (None drops one)."""
    flags = {"--trajectory": w.walk / "trajectory.tum", "--calib": w.walk / "camera.yaml",
             "--times": w.walk / "times.txt", "--height": 1.36, "--out": tmp / "out" / "footsteps.jsonl"}
    flags.update(changes)
    recording = flags.pop("RECORDING", w.walk / "images")
    return ["footsteps", *([] if recording is None else [recording]),
            *[x for k, v in flags.items() if v is not None for x in (k, v)]]


def kitti_footsteps(w: World, tmp: Path, **changes) -> list:
    flags = {"--trajectory": w.kitti / "poses.txt", "--trajectory-format": "kitti", "--times": w.kitti / "times.txt",
             "--calib": w.kitti / "calib.txt", "--height": 1.65, "--up": "0,-1,0", "--out": tmp / "out" / "f.jsonl"}
    flags.update(changes)
    return ["footsteps", w.kitti / "image_0", *[x for k, v in flags.items() if v is not None for x in (k, v)]]


def annotate(w: World, tmp: Path, *extra) -> list:
    return ["annotate", w.walk / "images", "--trajectory", w.walk / "trajectory.tum", "--calib",
            w.walk / "camera.yaml", "--times", w.walk / "times.txt", "--height", 1.36, "--out", tmp / "out", *extra]


def poses(w: World, tmp: Path, *extra, recording=None) -> list:
    return ["poses", recording or w.walk / "images", "--times", w.walk / "times.txt", "--out", tmp / "out", *extra]


def train(w: World, tmp: Path, *extra, dataset=None) -> list:
    return ["train", dataset or w.dataset, "--out", tmp / "out", "--epochs", 1, "--image-size", 64, *extra]


def with_review(w: World, tmp: Path, lines: str) -> Path:
    folder = copy(w.dataset, tmp, "dataset")
    text(folder, "review.jsonl", lines)
    return folder


def depth_folder(w: World, tmp: Path, count: int, size: tuple[int, int]) -> Path:
    folder = tmp / "depth"
    folder.mkdir()
    for index in range(count):
        cv2.imwrite(str(folder / f"{index:06d}.png"), np.full(size[::-1], 2000, np.uint16))
    return folder


def dark_images(w: World, tmp: Path) -> Path:
    """The walk's first frames at 4 % of their brightness: not blank, but nothing like real frames."""
    folder = tmp / "dark"
    folder.mkdir()
    for path in sorted((w.walk / "images").glob("*.png"))[:3]:
        cv2.imwrite(str(folder / path.name), (cv2.imread(str(path)) * 0.04).astype(np.uint8))
    return folder


def blank_images(tmp: Path) -> Path:
    """A calibration folder of two black frames."""
    folder = tmp / "black"
    folder.mkdir()
    for name in ("a.png", "b.png"):
        cv2.imwrite(str(folder / name), np.zeros((96, 128, 3), np.uint8))
    return folder


def without_confidence(w: World, tmp: Path) -> Path:
    """The dataset with its second sample's confidence gone (as an older egotrav or another tool wrote it)."""
    records = [json.loads(line) for line in (w.dataset / "manifest.jsonl").read_text().splitlines()]
    records[1].pop("confidence", None)
    return dataset_with_manifest(w, tmp, "".join(json.dumps(r) + "\n" for r in records))


def dataset_with_manifest(w: World, tmp: Path, lines: str | bytes) -> Path:
    folder = copy(w.dataset, tmp, "dataset")
    text(folder, "manifest.jsonl", lines)
    return folder


def first_manifest_line(w: World) -> str:
    return (w.dataset / "manifest.jsonl").read_text().splitlines()[0]


def broken_png(tmp: Path, folder: Path, sub: str) -> Path:
    """A copy of a labelled set whose first PNG in `sub` is cut to 100 bytes."""
    target = copy(folder, tmp, "set")
    first = sorted((target / sub).glob("*.png"))[0]
    first.write_bytes(first.read_bytes()[:100])
    return target


def relabelled(w: World, tmp: Path, make) -> Path:
    """A copy of the labelled set whose first label is replaced by make(label)."""
    target = copy(w.labelled, tmp, "set")
    first = sorted((target / "labels").glob("*.png"))[0]
    cv2.imwrite(str(first), make(cv2.imread(str(first), cv2.IMREAD_GRAYSCALE)))
    return target


def rgbd_with_depth(w: World, tmp: Path, depth) -> Path:
    """A copy of the RGB-D folder whose depth image is replaced by a .npy array."""
    target = copy(w.rgbd, tmp, "rgbd")
    for path in (target / "depth").iterdir():
        path.unlink()
    stem = next((target / "rgb").iterdir()).stem
    if isinstance(depth, bytes):
        text(target / "depth", f"{stem}.npy", depth)
    elif isinstance(depth, np.ndarray) and depth.dtype != object:
        cv2.imwrite(str(target / "depth" / f"{stem}.png"), depth) if depth.dtype in (np.uint8, np.uint16) \
            else np.save(target / "depth" / f"{stem}.npy", depth)
    else:
        np.save(target / "depth" / f"{stem}.npy", depth, allow_pickle=True)
    return target


def map_cmd(w: World, tmp: Path, *extra, rgbd=None) -> list:
    return ["map", rgbd or w.rgbd, "--calib", w.rgbd / "intrinsics.txt", "--depth-scale", 256, "--size", 20,
            "--resolution", 0.2, "--out", tmp / "out", *extra]


def rgbd_bag(w: World, tmp: Path, frames: int = 1, poses: bool = False, **odometry) -> Path:
    """The bundled RGB-D frame `frames` times as a ROS 2 bag (colour, 16-bit depth, with `poses` PoseStamped
    or as `odometry` says, see write_rgbd_bag)."""
    from .deploy.bags import write_rgbd_bag

    folder = tmp / "rgbd"
    for sub in ("rgb", "depth"):
        (folder / sub).mkdir(parents=True)
        for k in range(frames):
            shutil.copy(next((w.rgbd / sub).glob("*.png")), folder / sub / f"{k}.png")
    return write_rgbd_bag(folder, tmp / "bag", [np.eye(4)] * frames if poses else None, **odometry)


def bag_map(w: World, tmp: Path, *extra, frames: int = 1, depth_topic: str | None = None) -> list:
    from .deploy.bags import DEPTH, RGB

    return map_cmd(w, tmp, "--rgb-topic", RGB, *(["--depth-topic", depth_topic or DEPTH] if depth_topic != "" else []),
                   *extra, rgbd=rgbd_bag(w, tmp, frames))


def map_with(w: World, tmp: Path, layers: bytes | None = None, **arrays) -> Path:
    """A copy of the map with map.npz replaced by bytes, or some of its arrays replaced."""
    target = copy(w.map, tmp, "map")
    if layers is not None:
        (target / "map.npz").write_bytes(layers)
    if arrays:
        with np.load(target / "map.npz") as saved:
            content = {name: saved[name] for name in saved.files}
        np.savez(target / "map.npz", **{**content, **arrays})
    return target


def pickled_npz(tmp: Path) -> bytes:
    path = tmp / "pickle.npz"
    np.savez(path, geometric=np.array([{"a": 1}], dtype=object))
    return path.read_bytes()


def navigate(w: World, tmp: Path, *extra, map_dir=None) -> list:
    return ["navigate", "--map", map_dir or w.map, "--out", tmp / "out", *extra]


def model_folder_with(w: World, tmp: Path, keep: str | None, cut: bool = False, extra: dict | None = None) -> Path:
    """A copy of the run's best/ model folder: only `keep` of its weights (None: none), cut short, or with
    additional files."""
    target = copy(w.run / "best", tmp, "model")
    weights = target / "model.safetensors"
    if cut:
        weights.write_bytes(weights.read_bytes()[:1000])
    if keep != "model.safetensors":
        weights.unlink()
    for name, content in (extra or {}).items():
        text(target, name, content)
    return target


def held(folder: Path, name: str = LOCK_NAME) -> Path:
    """The folder, with its lock held by 'another process' (this one, through a second descriptor)."""
    context = exclusive(folder, name=name)
    context.__enter__()
    HELD.append(context)
    return folder


def frames(w: World) -> int:
    return len(list((w.walk / "images").glob("*.png")))


HELD: list = []
GOPRO = Path(__file__).resolve().parents[1] / "data" / "gopro_max_walk" / "max-heromode.mp4"


def benchmark_config(w: World, tmp: Path, body: str) -> Path:
    return text(tmp, "bench.yaml", body)


def crafted_benchmark(w: World, tmp: Path, record_id: str) -> Path:
    import json

    dataset = copy(w.dataset, tmp, "dataset")
    record = json.loads(first_manifest_line(w))
    record["id"] = record_id
    (dataset / "manifest.jsonl").write_text(json.dumps(record) + "\n")
    return text(tmp, "bench.yaml", f"dataset: {dataset}\nlabelled: {w.labelled}\nrows: [ours]\n")


# --- the cases: name -> (command line builder, words the sentence must hold) ---------------------------------

CASES = {
    # usage
    "unknown verb": (lambda w, t: ["fly"], ["fly"]),
    "missing argument": (lambda w, t: ["poses", "--out", t / "out"], ["RECORDING"]),
    "unknown flag": (lambda w, t: footsteps(w, t, **{"--wings": 2}), ["--wings"]),
    "a number that is not one": (lambda w, t: train(w, t, "--epochs", "many"), ["--epochs"]),
    "yaw not a number": (lambda w, t: navigate(w, t, "--goal", "1,0", "--yaw", "left"), ["--yaw"]),
    # campaign
    "campaign: no such plan": (lambda w, t: ["campaign", t / "none.yaml", "--out", t / "out"], ["none.yaml", "does not exist"]),
    "campaign: empty plan folder": (lambda w, t: ["campaign", (t / "walks").mkdir() or t / "walks", "--out", t / "out"], ["no recording"]),
    "campaign: misspelt plan key": (lambda w, t: ["campaign", text(t, "plan.yaml", "recordings:\n  - {path: a.mp4, hieght: 1.45}\n"), "--out", t / "out"], ["recordings.0", "hieght"]),
    "campaign: plan value out of range": (lambda w, t: ["campaign", text(t, "plan.yaml", "recordings:\n  - {path: a.mp4, fps: 0}\n"), "--out", t / "out"], ["fps", "greater than 0"]),
    "campaign: plan with an unknown profile": (lambda w, t: ["campaign", text(t, "plan.yaml", "recordings:\n  - {path: a.mp4, profile: desert}\n"), "--out", t / "out"], ["desert"]),
    "campaign: unknown backend": (lambda w, t: ["campaign", w.walk / "images", "--out", t / "out", "--backend", "spark"], ["spark"]),
    "campaign: ray address without ray": (lambda w, t: ["campaign", w.walk / "images", "--out", t / "out", "--ray-address", "auto"], ["--backend ray"]),
    "campaign: held output": (lambda w, t: ["campaign", text(t, "plan.yaml", "recordings:\n  - {path: a.mp4}\n"), "--out", held(t / "held")], ["in use"]),
    # poses
    "poses: no such recording": (lambda w, t: poses(w, t, recording=t / "nowhere"), ["does not exist"]),
    "poses: text as video": (lambda w, t: poses(w, t, recording=text(t, "clip.mp4", "hello")), ["clip.mp4"]),
    "poses: a GoPro chapter missing": (lambda w, t: poses(w, t, recording=[text(t, f"GX0{k}0042.MP4", "") for k in (1, 3)][1]),
                                       ["chapter 2 of GoPro recording GX0042 is missing"]),
    "poses: chapters of two recordings": (lambda w, t: ["poses", text(t, "GX010042.MP4", ""), text(t, "GX020043.MP4", ""),
                                                        "--out", t / "out"], ["GX0042, GX0043"]),
    "poses: negative height": (lambda w, t: poses(w, t, "--height", -1.65), ["--height"]),
    "poses: nan height": (lambda w, t: poses(w, t, "--height", "nan"), ["--height"]),
    "poses: unknown backend": (lambda w, t: poses(w, t, "--height", 1.5, "--backend", "spark"), ["--backend", "local, ray"]),
    "poses: zero keyframe rate": (lambda w, t: poses(w, t, "--keyframes-per-second", 0), ["--keyframes-per-second"]),
    "poses: unknown scale": (lambda w, t: poses(w, t, "--scale", "magic"), ["--scale"]),
    "poses: unknown mapper": (lambda w, t: poses(w, t, "--mapper", "magic"), ["--mapper"]),
    "poses: zero up": (lambda w, t: poses(w, t, "--up", "0,0,0"), ["up"]),
    "poses: up not numbers": (lambda w, t: poses(w, t, "--up", "a,b,c"), ["up"]),
    "poses: imu scale without imu": (lambda w, t: poses(w, t, "--scale", "imu"), ["imu"]),
    "poses: malformed yaml calib": (lambda w, t: poses(w, t, "--calib", text(t, "c.yaml", "%YAML:1.0\n---\nCamera1.fx: [1, 2\n")), ["c.yaml"]),
    "poses: tab in calib": (lambda w, t: poses(w, t, "--calib", walk_camera(w, t, fx="300.0\t")), ["camera.yaml"]),
    "poses: zero focal": (lambda w, t: poses(w, t, "--calib", walk_camera(w, t, fx="0.0")), ["focal"]),
    "poses: calib of another size": (lambda w, t: poses(w, t, "--calib", walk_camera(w, t, width="640")), ["640"]),
    "poses: empty folder": (lambda w, t: poses(w, t, recording=(t / "empty").mkdir() or t / "empty"), ["empty"]),
    "poses: one image": (lambda w, t: ["poses", one_image(w, t), "--fps", 5, "--out", t / "out"], ["1 frame"]),
    "poses: unknown profile": (lambda w, t: poses(w, t, "--profile", "mars"), ["mars"]),
    "poses: profile with unknown key": (lambda w, t: poses(w, t, "--profile", text(t, "p.yaml", "poses:\n  speed: 3\n")), ["speed"]),
    "poses: profile with nan": (lambda w, t: poses(w, t, "--profile", text(t, "p.yaml", "poses:\n  keyframes_per_second: .nan\n")), ["keyframes_per_second"]),
    "poses: profile not yaml": (lambda w, t: poses(w, t, "--profile", text(t, "p.yaml", "poses: [\n")), ["p.yaml"]),
    "poses: chunk overlap not shorter than the chunk": (lambda w, t: poses(w, t, "--profile", text(
        t, "p.yaml", "poses:\n  chunk_seconds: 5\n  chunk_overlap_seconds: 5\n")), ["chunk_overlap_seconds", "shorter"]),
    "poses: times of another length": (lambda w, t: poses(w, t, "--times", text(t, "times.txt", "0\n0.1\n")), ["times.txt"]),
    "poses: bad fps": (lambda w, t: ["poses", w.walk / "images", "--fps", 0, "--out", t / "out"], ["--fps"]),
    # footsteps
    "footsteps: nan in trajectory": (lambda w, t: footsteps(w, t, **{"--trajectory": text(t, "n.tum", "0 0 0 0 0 0 0 1\n0.1 nan 0 0 0 0 0 1\n")}), ["non-finite"]),
    "footsteps: garbage trajectory": (lambda w, t: footsteps(w, t, **{"--trajectory": text(t, "g.tum", bytes(range(256)))}), ["g.tum"]),
    "footsteps: one pose": (lambda w, t: footsteps(w, t, **{"--trajectory": text(t, "o.tum", "0 0 0 0 0 0 0 1\n")}), ["one pose"]),
    "footsteps: time going back": (lambda w, t: footsteps(w, t, **{"--trajectory": text(t, "b.tum", "0.2 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n0.3 2 0 0 0 0 0 1\n")}), ["b.tum"]),
    "footsteps: zero quaternion": (lambda w, t: footsteps(w, t, **{"--trajectory": text(t, "q.tum", "0 0 0 0 0 0 0 0\n0.1 1 0 0 0 0 0 0\n")}), ["q.tum"]),
    "footsteps: missing height": (lambda w, t: footsteps(w, t, **{"--height": None}), ["--height"]),
    "footsteps: negative height": (lambda w, t: footsteps(w, t, **{"--height": -1}), ["--height"]),
    "footsteps: zero horizon": (lambda w, t: footsteps(w, t, **{"--horizon": 0}), ["--horizon"]),
    "footsteps: infinite horizon": (lambda w, t: footsteps(w, t, **{"--horizon": "inf"}), ["--horizon"]),
    "footsteps: no prompts": (lambda w, t: footsteps(w, t, **{"--prompts": 0}), ["--prompts"]),
    "footsteps: nan up": (lambda w, t: footsteps(w, t, **{"--up": "nan,0,1"}), ["up"]),
    "footsteps: unknown trajectory format": (lambda w, t: footsteps(w, t, **{"--trajectory-format": "gpx"}), ["gpx"]),
    "footsteps: calib of another size": (lambda w, t: footsteps(w, t, **{"--calib": walk_camera(w, t, width="160", height="120")}), ["160x120"]),
    "footsteps: zero focal": (lambda w, t: footsteps(w, t, **{"--calib": walk_camera(w, t, fx="0.0")}), ["focal"]),
    "footsteps: negative focal": (lambda w, t: footsteps(w, t, **{"--calib": walk_camera(w, t, fy="-300.0")}), ["focal"]),
    "footsteps: nan centre": (lambda w, t: footsteps(w, t, **{"--calib": walk_camera(w, t, cx=".nan")}), ["camera.yaml"]),
    "footsteps: calib file missing": (lambda w, t: footsteps(w, t, **{"--calib": t / "none.yaml"}), ["does not exist"]),
    "footsteps: unknown calib format": (lambda w, t: footsteps(w, t, **{"--calib-format": "blender"}), ["blender"]),
    "footsteps: singular kitti P0": (lambda w, t: kitti_footsteps(w, t, **{"--calib": text(t, "calib.txt", "P0: " + " ".join(["0"] * 12) + "\n")}), ["calib.txt"]),
    "footsteps: negative kitti focal": (lambda w, t: kitti_footsteps(w, t, **{"--calib": text(t, "calib.txt", "P0: -707 0 601 0 0 -707 183 0 0 0 1 0\n")}), ["focal"]),
    "footsteps: kitti calib cut": (lambda w, t: kitti_footsteps(w, t, **{"--calib": text(t, "calib.txt", "P0: 707 0 601\n")}), ["calib.txt"]),
    "footsteps: kitti camera not in calib": (lambda w, t: kitti_footsteps(w, t, **{"--camera": 7}), ["7"]),
    "footsteps: kitti poses of 11 columns": (lambda w, t: kitti_footsteps(w, t, **{"--trajectory": text(t, "p.txt", "1 0 0 0 0 1 0 0 0 0 1\n" * 11)}), ["p.txt"]),
    "footsteps: kitti poses without times": (lambda w, t: kitti_footsteps(w, t, **{"--times": None}), ["--times"]),
    "footsteps: nan in times": (lambda w, t: footsteps(w, t, **{"--times": text(t, "times.txt", "0\nnan\n0.2\n")}), ["times.txt"]),
    "footsteps: all times zero": (lambda w, t: footsteps(w, t, **{"--times": text(t, "times.txt", "0\n" * frames(w))}), ["times.txt"]),
    "footsteps: times too few": (lambda w, t: footsteps(w, t, **{"--times": text(t, "times.txt", "0\n0.1\n")}), ["times.txt"]),
    "footsteps: trajectory from another clip": (lambda w, t: footsteps(w, t, **{"--trajectory": text(t, "late.tum", "100 0 0 0 0 0 0 1\n101 1 0 0 0 0 0 1\n102 2 0 0 0 0 0 1\n")}), ["same clock"]),
    "footsteps: no such poses folder": (lambda w, t: footsteps(w, t, **{"--trajectory": None, "--calib": None, "--poses": t / "none"}), ["poses"]),
    "footsteps: damaged poses folder": (lambda w, t: footsteps(w, t, **{"--trajectory": None, "--calib": None, "--poses": damaged_poses(t)}), ["poses.json"]),
    "footsteps: poses and trajectory": (lambda w, t: footsteps(w, t, **{"--poses": t}), ["not both"]),
    "footsteps: no recording no poses": (lambda w, t: footsteps(w, t, RECORDING=None), ["recording"]),
    "footsteps: without calibration": (lambda w, t: footsteps(w, t, **{"--calib": None}), ["--calib"]),
    "footsteps: zero fps": (lambda w, t: footsteps(w, t, **{"--times": None, "--fps": 0}), ["--fps"]),
    "footsteps: held output": (lambda w, t: footsteps(w, t, **{"--out": held(t / "out", ".f.jsonl.lock") / "f.jsonl"}), ["in use"]),
    # annotate
    "annotate: list past the clip": (lambda w, t: annotate(w, t, "--select", frame_list(t, "0\n500\n")), ["500"]),
    "annotate: list missing": (lambda w, t: annotate(w, t, "--select", f"list:{t / 'none.txt'}"), ["does not exist"]),
    "annotate: list of words": (lambda w, t: annotate(w, t, "--select", frame_list(t, "first\n")), ["l.txt"]),
    "annotate: recording name a path": (lambda w, t: annotate(w, t, "--recording-name", "../walk"), ["--recording-name"]),
    "annotate: empty list": (lambda w, t: annotate(w, t, "--select", frame_list(t, "")), ["no frame"]),
    "annotate: every zero": (lambda w, t: annotate(w, t, "--select", "every:0"), ["--select"]),
    "annotate: unknown selection": (lambda w, t: annotate(w, t, "--select", "best"), ["--select"]),
    "annotate: unknown backend": (lambda w, t: annotate(w, t, "--backend", "spark"), ["spark"]),
    "annotate: zero workers": (lambda w, t: annotate(w, t, "--workers", 0), ["--workers"]),
    "annotate: depth for fewer frames": (lambda w, t: annotate(w, t, "--depth", depth_folder(w, t, 3, (320, 240))), ["3 depth images for 15 frames"]),
    "annotate: depth of another size": (lambda w, t: annotate(w, t, "--depth", depth_folder(w, t, 15, (160, 120))), ["160x120", "aligned"]),
    "annotate: missing point cloud": (lambda w, t: annotate(w, t, "--points", t / "none.ply"), ["none.ply", "does not exist"]),
    "annotate: point cloud without points": (lambda w, t: annotate(w, t, "--points", text(t, "p.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n")), ["no finite point"]),
    "annotate: select list without a file": (lambda w, t: annotate(w, t, "--select", "list:"), ["list:FILE"]),
    "annotate: point cloud that is not PLY": (lambda w, t: annotate(w, t, "--points", text(t, "p.ply", "x y z\n")), ["not a PLY"]),
    "annotate: no such prompt model": (lambda w, t: annotate(w, t, "--prompt-model", t / "sam"), ["sam"]),
    "annotate: prompt model without weights": (lambda w, t: annotate(w, t, "--prompt-model", sam_without_weights(t)), ["weights"]),
    "annotate: prompt model without its decoder": (lambda w, t: annotate(w, t, "--prompt-model", sam_without_decoder(t)), ["mask_decoder"]),
    "annotate: pickle-only prompt model": (lambda w, t: annotate(w, t, "--prompt-model", sam_pickle_only(t)), ["cannot be read"]),
    "annotate: semantic model without decode head": (lambda w, t: annotate(w, t, "--semantic-model", segformer_without_head(w, t)), ["decode_head"]),
    "annotate: class map the model lacks": (lambda w, t: annotate(w, t, "--semantic-model", w.ade, "--class-map", "cityscapes"), ["cityscapes"]),
    "annotate: class map without a semantic model": (lambda w, t: annotate(w, t, "--class-map", "martian"), ["give a semantic model"]),
    "annotate: unknown class map": (lambda w, t: annotate(w, t, "--semantic-model", w.ade, "--class-map", "martian"), ["martian"]),
    "annotate: resumed with another height": (lambda w, t: annotate_twice(w, t, "--height", 0.8), ["height"]),
    "annotate: resumed with another profile": (lambda w, t: annotate_twice(w, t, "--profile", "field"), ["--fresh"]),
    "annotate: held output": (lambda w, t: annotate(w, t) + ["--out", held(t / "held")], ["in use"]),
    "annotate: damaged manifest to resume": (lambda w, t: annotate(w, t) + ["--out", dataset_with_manifest(w, t, b"\x00\xff garbage\n")], ["manifest"]),
    # prompt
    "prompt: no such image": (lambda w, t: ["prompt", t / "none.png", "--points", "10,10", "--out", t / "out" / "m.png"], ["does not exist"]),
    "prompt: points not numbers": (lambda w, t: ["prompt", w.walk / "images" / "000000.png", "--points", "a,b", "--out", t / "out" / "m.png"], ["--points"]),
    "prompt: point outside": (lambda w, t: ["prompt", w.walk / "images" / "000000.png", "--points", "5000,10", "--out", t / "out" / "m.png"], ["5000"]),
    "prompt: no points": (lambda w, t: ["prompt", w.walk / "images" / "000000.png", "--points", "", "--out", t / "out" / "m.png"], ["--points"]),
    "prompt: nan point": (lambda w, t: ["prompt", w.walk / "images" / "000000.png", "--points", "nan,3", "--out", t / "out" / "m.png"], ["--points"]),
    "prompt: corrupt image": (lambda w, t: ["prompt", text(t, "bad.png", b"\x89PNG\r\n\x1a\n" + bytes(50)), "--points", "10,10", "--out", t / "out" / "m.png"], ["bad.png"]),
    # telemetry
    "telemetry: text as video": (lambda w, t: ["telemetry", text(t, "notes.mp4", "hello"), "--out", t / "out"], ["not a readable video"]),
    "telemetry: video without telemetry": (lambda w, t: ["telemetry", plain_video(w, t), "--out", t / "out"], ["telemetry"]),
    "telemetry: no such file": (lambda w, t: ["telemetry", t / "none.mp4", "--out", t / "out"], ["does not exist"]),
    "telemetry: bag without imu topic": (lambda w, t: ["telemetry", bag(t), "--out", t / "out"], ["--imu-topic"]),
    # train
    "train: no such dataset": (lambda w, t: train(w, t, dataset=t / "none"), ["does not exist"]),
    "train: every recording for validation": (lambda w, t: train(w, t, "--val-recordings", 1), ["--val-recordings 1"]),
    "train: cut manifest line": (lambda w, t: train(w, t, dataset=dataset_with_manifest(w, t, first_manifest_line(w)[:40] + "\n")), ["manifest.jsonl"]),
    "train: random bytes manifest": (lambda w, t: train(w, t, dataset=dataset_with_manifest(w, t, bytes(range(256)))), ["manifest.jsonl"]),
    "train: id climbing out": (lambda w, t: train(w, t, dataset=dataset_with_manifest(w, t, first_manifest_line(w).replace('"frame_000000"', '"../../etc/passwd"'))), ["../../etc/passwd"]),
    "train: absolute id": (lambda w, t: train(w, t, dataset=dataset_with_manifest(w, t, first_manifest_line(w).replace('"frame_000000"', '"/etc/passwd"'))), ["/etc/passwd"]),
    "train: unknown loss": (lambda w, t: train(w, t, "--loss", "nope"), ["--loss"]),
    "train: unknown adaptor": (lambda w, t: train(w, t, "--adaptor", "mlp"), ["--adaptor"]),
    "train: unknown backbone": (lambda w, t: train(w, t, "--backbone", "vgg"), ["--backbone"]),
    "train: zero epochs": (lambda w, t: train(w, t, "--epochs", 0), ["--epochs"]),
    "train: zero steps": (lambda w, t: train(w, t, "--steps", 0), ["--steps"]),
    "train: negative lr": (lambda w, t: train(w, t, "--lr", -1), ["--lr"]),
    "train: nan lr": (lambda w, t: train(w, t, "--lr", "nan"), ["--lr"]),
    "train: zero batch": (lambda w, t: train(w, t, "--batch-size", 0), ["--batch-size"]),
    "train: validation over one": (lambda w, t: train(w, t, "--val-fraction", 1.5), ["--val-fraction"]),
    "train: tiny image size": (lambda w, t: train(w, t, "--image-size", 7), ["--image-size"]),
    "train: confidence over one": (lambda w, t: train(w, t, "--min-confidence", 2), ["--min-confidence"]),
    "train: hand-edited review decision": (lambda w, t: train(w, t, dataset=with_review(w, t, '{"id": "frame_000000", "decision": "REJECT"}\n')), ["review.jsonl line 1"]),
    "train: review line cut short": (lambda w, t: train(w, t, dataset=with_review(w, t, '{"id": "frame_000000", "decis')), ["review.jsonl line 1"]),
    "train: weighted by confidences never recorded": (lambda w, t: train(w, t, "--weight-by-confidence", dataset=without_confidence(w, t)), ["record no label confidence", "--weight-by-confidence"]),
    "train: threshold on confidences never recorded": (lambda w, t: train(w, t, "--min-confidence", 0.5, dataset=without_confidence(w, t)), ["record no label confidence", "--min-confidence"]),
    "train: resume with no run": (lambda w, t: train(w, t, "--resume"), ["nothing to resume"]),
    "train: over an existing run": (lambda w, t: ["train", w.dataset, "--out", copy(w.run, t, "run"), "--epochs", 1, "--image-size", 64], ["--fresh"]),
    "train: resume and fresh": (lambda w, t: train(w, t, "--resume", "--fresh"), ["--fresh"]),
    "train: resume with other settings": (lambda w, t: ["train", w.dataset, "--out", copy(w.run, t, "run"), "--resume", "--image-size", 96], ["image_size"]),
    "train: corrupt label": (lambda w, t: train(w, t, dataset=broken_png(t, w.dataset, "labels")), ["labels"]),
    "train: corrupt image": (lambda w, t: train(w, t, dataset=broken_png(t, w.dataset, "images")), ["images"]),
    "train: no such init": (lambda w, t: train(w, t, "--init", t / "segformer"), ["segformer"]),
    "train: init with cut weights": (lambda w, t: train(w, t, "--init", cut_segformer(w, t)), ["cannot be read"]),
    "train: empty dataset": (lambda w, t: train(w, t, dataset=dataset_with_manifest(w, t, "")), ["no sample"]),
    "train: no such teacher": (lambda w, t: train(w, t, "--teacher", t / "teacher"), ["--teacher", "does not exist"]),
    "train: teacher on a dataset that names no recording": (lambda w, t: train(w, t, "--teacher", w.run), ["records no recording", "--teacher"]),
    "footsteps: images of mixed sizes": (lambda w, t: footsteps(w, t, RECORDING=mixed_sizes(w, t)), ["one size", "000014.png"]),
    "predict: images of mixed sizes": (lambda w, t: ["predict", w.run, mixed_sizes(w, t), "--out", t / "out"], ["one size"]),
    "poses: bag image with a short step": (lambda w, t: ["poses", short_step_bag(t), "--image-topic", "/camera/image", "--height", 1.5, "--out", t / "out"], ["step is 20"]),
    "annotate: points beyond the PLY header's count": (lambda w, t: annotate(w, t, "--points", text(t, "p.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 5 6\n")), ["p.ply", "more vertex lines"]),
    "train: held output": (lambda w, t: train(w, t) + ["--out", held(t / "held")], ["in use"]),
    "train: a dataset annotate is writing": (lambda w, t: train(w, t, dataset=held(copy(w.dataset, t, "dataset"))), ["in use", "annotate"]),
    "poses: held output": (lambda w, t: poses(w, t) + ["--out", held(t / "held")], ["in use"]),
    "prompt: held output": (lambda w, t: ["prompt", w.walk / "images" / "000000.png", "--points", "10,10", "--out", held(t / "out", ".m.png.lock") / "m.png"], ["in use"]),
    "telemetry: held output": (lambda w, t: ["telemetry", GOPRO, "--out", held(t / "out")], ["in use"]),
    "predict: held output": (lambda w, t: ["predict", w.run, w.walk / "images", "--out", held(t / "out")], ["in use"]),
    "export: held output": (lambda w, t: ["export", w.run, "--out", held(t / "out", ".m.onnx.lock") / "m.onnx"], ["in use"]),
    "labels: held output": (lambda w, t: ["labels", "convert", w.data / "camvid", held(t / "out"), "--classes", "camvid"], ["in use"]),
    "evaluate: held output": (lambda w, t: ["evaluate", w.run, "--data", w.labelled, "--out", held(t / "out")], ["in use"]),
    "map: held output": (lambda w, t: map_cmd(w, t) + ["--out", held(t / "out")], ["in use"]),
    "navigate: held output": (lambda w, t: navigate(w, t, "--goal", "3,0") + ["--out", held(t / "out")], ["in use"]),
    "demo: held output": (lambda w, t: ["demo", "--out", held(t / "out")], ["in use"]),
    "export: calibration from a dataset annotate is writing": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--int8", "--calibration", held(copy(w.dataset, t, "dataset"))], ["in use"]),
    "review: a dataset annotate is writing": (lambda w, t: ["review", held(copy(w.dataset, t, "dataset"))], ["in use"]),
    # predict
    "predict: no such model": (lambda w, t: ["predict", t / "none", w.walk / "images", "--out", t / "out"], ["does not exist"]),
    "predict: cut weights": (lambda w, t: ["predict", model_folder_with(w, t, "model.safetensors", cut=True), w.walk / "images", "--out", t / "out"], ["cannot be read"]),
    "predict: pickle-only model": (lambda w, t: ["predict", model_folder_with(w, t, None, extra={"pytorch_model.bin": b"PK\x03\x04"}), w.walk / "images", "--out", t / "out"], ["safetensors"]),
    "predict: no weights": (lambda w, t: ["predict", model_folder_with(w, t, None), w.walk / "images", "--out", t / "out"], ["weights"]),
    "predict: garbage onnx": (lambda w, t: ["predict", text(t, "m.onnx", bytes(range(256))), w.walk / "images", "--out", t / "out"], ["m.onnx"]),
    "predict: pytorch backend for an export": (lambda w, t: ["predict", text(t, "m.onnx", b"never read"), w.walk / "images", "--out", t / "out", "--backend", "pytorch"], ["--backend pytorch"]),
    "predict: openvino xml without its bin": (lambda w, t: ["predict", text(t, "m.xml", "<net/>"), w.walk / "images", "--out", t / "out", "--backend", "openvino"], [".bin", "missing"]),
    "predict: out holds other PNGs": (lambda w, t: ["predict", w.run, w.walk / "images", "--out", w.walk / "depth"], ["did not write"]),
    "predict: marker that lists no files": (lambda w, t: ["predict", w.run, w.walk / "images", "--out", (text(t, "out/predict.json", '{"files": "frame_060"}')).parent], ["predict.json is damaged"]),
    "export: calibration frames too dark": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--int8", "--calibration", dark_images(w, t)], ["too dark"]),
    "predict: model metadata not JSON": (lambda w, t: ["predict", tiny_onnx(t, preprocessing="{size"), w.walk / "images", "--out", t / "out"], ["not a JSON object"]),
    "predict: model image size 0": (lambda w, t: ["predict", tiny_onnx(t, preprocessing={"image_size": 0}), w.walk / "images", "--out", t / "out"], ["image_size 0"]),
    "predict: model image size 200000": (lambda w, t: ["predict", tiny_onnx(t, preprocessing={"image_size": 200000}), w.walk / "images", "--out", t / "out"], ["image_size 200000"]),
    "predict: model channels xyz": (lambda w, t: ["predict", tiny_onnx(t, preprocessing={"image_size": 32, "channels": "xyz"}), w.walk / "images", "--out", t / "out", "--backend", "openvino"], ["channels 'xyz'"]),
    "predict: model input not pixel_values": (lambda w, t: ["predict", tiny_onnx(t, inputs=("image",)), w.walk / "images", "--out", t / "out"], ["pixel_values"]),
    "predict: out is the input": (lambda w, t: ["predict", w.run, w.walk / "images", "--out", w.walk / "images"], ["input folder"]),
    "predict: unknown backend": (lambda w, t: ["predict", w.run, w.walk / "images", "--out", t / "out", "--backend", "tensorflow"], ["--backend"]),
    "predict: int8 of a PyTorch run": (lambda w, t: ["predict", w.run, w.walk / "images", "--out", t / "out", "--precision", "int8"], ["egotrav export"]),
    "predict: no such recording": (lambda w, t: ["predict", w.run, t / "none", "--out", t / "out"], ["does not exist"]),
    "predict: truncated video": (lambda w, t: ["predict", w.run, truncated_video(w, t), "--out", t / "out"], ["cut.mp4"]),
    "predict: folder without images": (lambda w, t: ["predict", w.run, (t / "empty").mkdir() or t / "empty", "--out", t / "out"], ["empty"]),
    # export
    "export: no such run": (lambda w, t: ["export", t / "none", "--out", t / "out" / "m.onnx"], ["does not exist"]),
    "export: cut weights": (lambda w, t: ["export", model_folder_with(w, t, "model.safetensors", cut=True), "--out", t / "out" / "m.onnx"], ["cannot be read"]),
    "export: not a model": (lambda w, t: ["export", w.dataset, "--out", t / "out" / "m.onnx"], ["dataset"]),
    "export: int8 without calibration": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--int8"], ["--calibration"]),
    "export: unknown format": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--format", "tflite"], ["--format"]),
    "export: calibration without int8": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--calibration", w.dataset], ["--int8"]),
    "export: missing calibration folder": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--int8", "--calibration", t / "none"], ["does not exist"]),
    "export: blank calibration frames": (lambda w, t: ["export", w.run, "--out", t / "out" / "m.onnx", "--int8", "--calibration", blank_images(t)], ["blank"]),
    # labels
    "labels: unknown class map": (lambda w, t: ["labels", "convert", w.data / "camvid", t / "out", "--classes", "nope"], ["nope"]),
    "labels: no labels folder": (lambda w, t: ["labels", "convert", w.walk, t / "out", "--classes", "camvid"], ["labels"]),
    "labels: class yaml with unknown key": (lambda w, t: ["labels", "convert", w.data / "camvid", t / "out", "--classes", text(t, "c.yaml", "traversable: [1]\nroads: [2]\n")], ["roads"]),
    "labels: class yaml of words": (lambda w, t: ["labels", "convert", w.data / "camvid", t / "out", "--classes", text(t, "c.yaml", "traversable: [road]\n")], ["c.yaml"]),
    # evaluate
    "evaluate: threshold over one": (lambda w, t: ["evaluate", w.run, "--data", w.labelled, "--out", t / "out", "--threshold", 2], ["--threshold"]),
    "evaluate: nan threshold": (lambda w, t: ["evaluate", w.run, "--data", w.labelled, "--out", t / "out", "--threshold", "nan"], ["--threshold"]),
    "evaluate: label values outside": (lambda w, t: ["evaluate", w.run, "--data", relabelled(w, t, lambda x: np.full_like(x, 77)), "--out", t / "out"], ["77"]),
    "evaluate: colour labels": (lambda w, t: ["evaluate", w.run, "--data", colour_labels(w, t), "--out", t / "out"], ["3 channels"]),
    "evaluate: corrupt label": (lambda w, t: ["evaluate", w.run, "--data", broken_png(t, w.labelled, "labels"), "--out", t / "out"], ["labels"]),
    "evaluate: corrupt image": (lambda w, t: ["evaluate", w.run, "--data", broken_png(t, w.labelled, "images"), "--out", t / "out"], ["images"]),
    "evaluate: neither model nor predictions": (lambda w, t: ["evaluate", "--data", w.labelled, "--out", t / "out"], ["--predictions"]),
    "evaluate: predictions missing": (lambda w, t: ["evaluate", "--data", w.labelled, "--predictions", (t / "p").mkdir() or t / "p", "--out", t / "out"], ["p"]),
    "evaluate: value table the model lacks": (lambda w, t: ["evaluate", "heuristic", "--semantic-model", w.ade, "--values", "mapillary", "--data", w.labelled, "--out", t / "out"], ["mapillary"]),
    "evaluate: no such group file": (lambda w, t: ["evaluate", w.run, "--data", w.labelled, "--group-by", t / "g.txt", "--out", t / "out"], ["g.txt"]),
    "evaluate: no such labelled set": (lambda w, t: ["evaluate", w.run, "--data", t / "none", "--out", t / "out"], ["does not exist"]),
    # map
    "map: depth of objects": (lambda w, t: map_cmd(w, t, rgbd=rgbd_with_depth(w, t, np.array([{"a": 1}], dtype=object))), ["depth"]),
    "map: depth of garbage": (lambda w, t: map_cmd(w, t, rgbd=rgbd_with_depth(w, t, bytes(range(256)))), ["depth"]),
    "map: uint8 depth": (lambda w, t: map_cmd(w, t, rgbd=rgbd_with_depth(w, t, np.full((375, 1242), 9, np.uint8))), ["uint8"]),
    "map: bool depth": (lambda w, t: map_cmd(w, t, rgbd=rgbd_with_depth(w, t, np.ones((375, 1242), bool))), ["bool"]),
    "map: huge size": (lambda w, t: map_cmd(w, t, "--size", 1e9), ["cells"]),
    "map: zero resolution": (lambda w, t: map_cmd(w, t, "--resolution", 0), ["--resolution"]),
    "map: nan resolution": (lambda w, t: map_cmd(w, t, "--resolution", "nan"), ["--resolution"]),
    "map: zero depth scale": (lambda w, t: map_cmd(w, t, "--depth-scale", 0), ["--depth-scale"]),
    "map: no rgb folder": (lambda w, t: map_cmd(w, t, rgbd=w.walk), ["rgb"]),
    "map: zero up": (lambda w, t: map_cmd(w, t, "--up", "0,0,0"), ["up"]),
    "map: poses fewer than frames": (lambda w, t: map_cmd(w, t, "--poses", text(t, "p.tum", "")), ["p.tum"]),
    "map: without calibration": (lambda w, t: ["map", w.rgbd, "--out", t / "out"], ["--calib"]),
    "map: bag without a depth topic": (lambda w, t: bag_map(w, t, depth_topic=""), ["--depth-topic"]),
    "map: bag without that depth topic": (lambda w, t: bag_map(w, t, depth_topic="/nope"), ["/nope", "topics"]),
    "map: bag's depth topic holds colour": (lambda w, t: bag_map(w, t, depth_topic="/camera/color/image_raw"), ["bgr8"]),
    "map: bag of several frames without poses": (lambda w, t: bag_map(w, t, frames=2), ["--pose-topic"]),
    "map: bag with --poses": (lambda w, t: bag_map(w, t, "--poses", w.walk / "trajectory.tum"), ["--pose-topic"]),
    "map: bag's pose topic holds images": (lambda w, t: bag_map(w, t, "--pose-topic", "/camera/color/image_raw"), ["Odometry"]),
    "map: odometry the bag does not link to the camera": (lambda w, t: map_cmd(
        w, t, "--rgb-topic", "/camera/color/image_raw", "--depth-topic", "/camera/depth/image_raw", "--odom-topic", "/odom",
        rgbd=rgbd_bag(w, t, 2, poses=True, odometry=True, tf_static=False)), ["/tf_static", "base_link"]),
    "map: topics for a folder": (lambda w, t: map_cmd(w, t, "--rgb-topic", "/camera"), ["not a ROS bag"]),
    "map: bag out exists": (lambda w, t: map_cmd(w, t, "--bag-out", (t / "run").mkdir() or t / "run"), ["exists"]),
    # navigate
    "navigate: nan goal": (lambda w, t: navigate(w, t, "--goal", "nan,nan"), ["--goal"]),
    "navigate: infinite goal": (lambda w, t: navigate(w, t, "--goal", "inf,0"), ["--goal"]),
    "navigate: nan ahead": (lambda w, t: navigate(w, t, "--ahead", "nan"), ["--ahead"]),
    "navigate: negative ahead": (lambda w, t: navigate(w, t, "--ahead", -3), ["--ahead"]),
    "navigate: one number goal": (lambda w, t: navigate(w, t, "--goal", "1"), ["--goal"]),
    "navigate: infinite yaw": (lambda w, t: navigate(w, t, "--ahead", 3, "--yaw", "inf"), ["--yaw"]),
    "navigate: goal outside the map": (lambda w, t: navigate(w, t, "--goal", "500,0"), ["500"]),
    "navigate: zero time budget": (lambda w, t: navigate(w, t, "--goal", "3,0", "--time-budget", 0), ["--time-budget"]),
    "navigate: garbage map": (lambda w, t: navigate(w, t, "--goal", "3,0", map_dir=map_with(w, t, bytes(range(256)))), ["map.npz"]),
    "navigate: pickled map": (lambda w, t: navigate(w, t, "--goal", "3,0", map_dir=map_with(w, t, pickled_npz(t))), ["map.npz"]),
    "navigate: zero resolution map": (lambda w, t: navigate(w, t, "--goal", "3,0", map_dir=map_with(w, t, resolution=np.float64(0))), ["map.npz", "positive"]),
    "navigate: no such map": (lambda w, t: navigate(w, t, "--goal", "3,0", map_dir=t / "none"), ["does not exist"]),
    # benchmark
    "benchmark: no such config": (lambda w, t: ["benchmark", "--config", t / "b.yaml", "--out", t / "out"], ["b.yaml"]),
    "benchmark: unknown key": (lambda w, t: ["benchmark", "--config", benchmark_config(w, t, f"dataset: {w.dataset}\nlabelled: {w.labelled}\nepochs: 3\n"), "--out", t / "out"], ["epochs"]),
    "benchmark: unknown row": (lambda w, t: ["benchmark", "--config", benchmark_config(w, t, f"dataset: {w.dataset}\nlabelled: {w.labelled}\nrows: [magic]\n"), "--out", t / "out"], ["magic"]),
    "benchmark: not yaml": (lambda w, t: ["benchmark", "--config", benchmark_config(w, t, "rows: [\n"), "--out", t / "out"], ["bench.yaml"]),
    "benchmark: absolute id": (lambda w, t: ["benchmark", "--config", crafted_benchmark(w, t, "/tmp/escaped"), "--out", t / "out", "--quick"], ["/tmp/escaped"]),
    "benchmark: id climbing out": (lambda w, t: ["benchmark", "--config", crafted_benchmark(w, t, "../../escaped"), "--out", t / "out", "--quick"], ["../../escaped"]),
    "benchmark: held output": (lambda w, t: ["benchmark", "--config", w.data / "benchmark" / "benchmark.yaml", "--out", held(t / "out"), "--quick"], ["in use"]),
    # review
    "review: no such dataset": (lambda w, t: ["review", t / "none"], ["does not exist"]),
    "review: port out of range": (lambda w, t: ["review", w.dataset, "--port", 70000], ["--port"]),
    "review: damaged manifest": (lambda w, t: ["review", dataset_with_manifest(w, t, bytes(range(256)))], ["manifest"]),
    # demo
    "demo: no such data": (lambda w, t: ["demo", "--data", t / "none", "--out", t / "out"], ["bundled samples"]),
    "demo: negative budget": (lambda w, t: ["demo", "--time-budget", -1, "--out", t / "out"], ["--time-budget"]),
    "demo: nan budget": (lambda w, t: ["demo", "--time-budget", "nan", "--out", t / "out"], ["--time-budget"]),
}


# --- builders used by several cases ---------------------------------------------------------------------------

def frame_list(tmp: Path, content: str) -> str:
    return f"list:{text(tmp, 'l.txt', content)}"


def one_image(w: World, tmp: Path) -> Path:
    folder = tmp / "one"
    folder.mkdir()
    shutil.copy(w.walk / "images" / "000000.png", folder)
    return folder


def damaged_poses(tmp: Path) -> Path:
    folder = tmp / "poses"
    text(folder, "poses.json", '{"checks": ')
    return folder


def plain_video(w: World, tmp: Path) -> Path:
    from egotrav.io.video import write_video

    frames = [cv2.imread(str(p)) for p in sorted((w.walk / "images").glob("*.png"))]
    return write_video(frames, tmp / "plain.mp4", fps=30.0)


def truncated_video(w: World, tmp: Path) -> Path:
    whole = plain_video(w, tmp)
    cut = tmp / "cut.mp4"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    return cut


def bag(tmp: Path) -> Path:
    from .poses.bags import write_walk_bag

    return write_walk_bag(GOPRO, tmp / "walk.bag", tf_static=False, seconds=1.0)


def mixed_sizes(w: World, tmp: Path) -> Path:
    """The walk's images with the last one at half size."""
    folder = copy(w.walk / "images", tmp, "mixed")
    last = sorted(folder.glob("*.png"))[-1]
    cv2.imwrite(str(last), cv2.resize(cv2.imread(str(last)), None, fx=0.5, fy=0.5))
    return folder


def short_step_bag(tmp: Path) -> Path:
    from .io.test_rosbag import write_bag

    return write_bag(tmp / "bag", 2, {0: {"step": 20}}) or tmp / "bag"


def tiny_onnx(tmp: Path, **made) -> Path:
    from .deploy.tiny_onnx import write_tiny_onnx

    return write_tiny_onnx(tmp / "model" / "m.onnx", **made)


def sam_folder(tmp: Path) -> Path:
    from .annotate.tiny_models import save_tiny_sam

    return save_tiny_sam(tmp / "sam")


def sam_without_weights(tmp: Path) -> Path:
    folder = sam_folder(tmp)
    (folder / "model.safetensors").unlink()
    return folder


def sam_without_decoder(tmp: Path) -> Path:
    from safetensors.torch import load_file, save_file

    folder = sam_folder(tmp)
    tensors = load_file(folder / "model.safetensors")
    save_file({k: v for k, v in tensors.items() if not k.startswith("mask_decoder.")}, folder / "model.safetensors",
              metadata={"format": "pt"})
    return folder


def sam_pickle_only(tmp: Path) -> Path:
    folder = sam_without_weights(tmp)
    (folder / "pytorch_model.bin").write_bytes(b"not really a pickle")
    return folder


def segformer_without_head(w: World, tmp: Path) -> Path:
    from safetensors.torch import load_file, save_file

    folder = copy(w.ade, tmp, "segformer")
    tensors = load_file(folder / "model.safetensors")
    save_file({k: v for k, v in tensors.items() if not k.startswith("decode_head.")}, folder / "model.safetensors",
              metadata={"format": "pt"})
    return folder


def cut_segformer(w: World, tmp: Path) -> Path:
    folder = copy(w.ade, tmp, "segformer")
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:1000])
    return folder


def colour_labels(w: World, tmp: Path) -> Path:
    target = copy(w.labelled, tmp, "set")
    first = sorted((target / "labels").glob("*.png"))[0]
    grey = cv2.imread(str(first), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(first), np.dstack([grey, np.zeros_like(grey), 255 - grey]))
    return target


def annotate_twice(w: World, tmp: Path, *changed) -> list:
    """An annotate run that finished into tmp/out, then the same command with other settings."""
    first = annotate(w, tmp, "--select", "every:3")
    result = egotrav(*first)
    assert result.returncode == 0, result.stderr
    return first + list(changed)


# --- running a case -------------------------------------------------------------------------------------------

def snapshot(folder: Path) -> dict:
    """Every file under the folder but the lock files (.lock): path -> (size, modification time)."""
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")
            if p.is_file() and not p.name.endswith(".lock")}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_one_sentence(name, world, tmp_path):
    build, words = CASES[name]
    try:
        args = build(world, tmp_path)
        before = snapshot(tmp_path)
        result = egotrav(*args)
        status, stdout, stderr = result.returncode, result.stdout, result.stderr
    finally:
        while HELD:
            HELD.pop().__exit__(None, None, None)
    lines = [line for line in stderr.splitlines() if line.strip() and not PROGRESS.match(line)]
    assert status == 2, f"exit {status}; stderr: {stderr}; stdout: {stdout[-500:]}"
    assert "Traceback" not in stderr + stdout
    assert len(lines) == 1, stderr
    for word in words:
        assert word in lines[0], lines[0]
    after = snapshot(tmp_path)
    written = sorted(str(p.relative_to(tmp_path)) for p in after if before.get(p) != after[p])
    assert not written, f"files written by a refused command: {written}"


def test_there_are_at_least_a_hundred_cases():
    assert len(CASES) >= 100
