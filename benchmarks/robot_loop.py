"""The robot's loop on this CPU: the estimator through `TraversabilityRuntime` with dynamic shapes (the
runtime before #22) and with static shapes, in the same run, and `egotrav map`'s loop (estimator plus map
update) pipelined and in sequence.

The estimator is the demo's architecture, Segformer-b0 with 150 ADE20K classes and the 1x1 head at 240 px
(the demo's training size), randomly initialised (latency does not depend on the weights), exported to
ONNX. The frame is the bundled ORFD frame at 640x360 (depth resized with nearest neighbours). Estimator
rows: the whole `predict` (resize, normalise, network, one resize of the logits, sigmoid), timed in
interleaved rounds after a warm-up, each round in a rotated order (ONNX Runtime's threads spin for a while
after a run, slowing whichever row comes next), medians. Cold start: a fresh interpreter importing the runtime,
loading the file with `auto` and predicting one frame, with and without the measured choice cached beside
the model. Loop: `run_map` over `--frames` copies of the frame along a straight track, a 20 m map of 0.05 m cells
(the frame's depths start at 5.5 m; 400 x 400 cells, as the paper's 10 m at 0.025 m), its `loop_hz` and
`estimator_hz`, pipelined and sequential runs interleaved.

    .venv/bin/python benchmarks/robot_loop.py
"""

from __future__ import annotations

import argparse
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import MapConfig
from egotrav.deploy.export import run_export
from egotrav.deploy.navigate import run_map
from egotrav.deploy.runtime import TraversabilityRuntime, cpu_name
from egotrav.io.recording import Recording

ORFD = Path(__file__).resolve().parents[1] / "data" / "orfd"
WIDTH, HEIGHT = 640, 360


def demo_like_model(folder: Path) -> Path:
    import torch
    from transformers import SegformerConfig

    from egotrav.model.estimator import EstimatorConfig, TraversabilityEstimator

    torch.manual_seed(0)
    config = EstimatorConfig(segformer=SegformerConfig(num_labels=150).to_dict(), image_size=240)
    TraversabilityEstimator(config).eval().save_pretrained(folder / "model")
    return run_export(folder / "model", folder / "model.onnx")


def rgbd_walk(folder: Path, frames: int) -> Recording:
    """`frames` copies of the ORFD frame at 640x360, the camera 5 cm further forward each time."""
    stem = next((ORFD / "rgb").glob("*.png")).stem
    rgb = cv2.resize(cv2.imread(str(ORFD / "rgb" / f"{stem}.png")), (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    depth = cv2.resize(cv2.imread(str(ORFD / "dense_depth" / f"{stem}.png"), cv2.IMREAD_UNCHANGED), (WIDTH, HEIGHT),
                       interpolation=cv2.INTER_NEAREST)
    for sub, image in (("rgb", rgb), ("depth", depth)):
        (folder / sub).mkdir(parents=True)
        for k in range(frames):
            cv2.imwrite(str(folder / sub / f"{k:04d}.png"), image)
    (folder / "trajectory.tum").write_text("".join(f"{k / 30} 0 0 {0.05 * k} 0 0 0 1\n" for k in range(frames)))
    k_line = (ORFD / "calib.txt").read_text().split("cam_K:")[1].split()
    fx, cx, fy, cy = (float(k_line[i]) * WIDTH / 1280 for i in (0, 2, 4, 5))
    (folder / "intrinsics.txt").write_text(f"{fx} {fy} {cx} {cy}\n")
    return Recording(path=folder, trajectory=folder / "trajectory.tum", calibration=folder / "intrinsics.txt")


def cold_start(model: Path) -> float:
    code = ("import time; began = time.perf_counter(); import numpy; from egotrav.deploy.runtime import "
            f"TraversabilityRuntime; TraversabilityRuntime({str(model)!r}).predict(numpy.zeros(({HEIGHT}, {WIDTH}, 3), "
            "numpy.uint8)); print(time.perf_counter() - began)")
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=40, help="Interleaved rounds of the estimator rows.")
    parser.add_argument("--frames", type=int, default=60, help="RGB-D frames per map run.")
    parser.add_argument("--map-runs", type=int, default=3, help="Map runs each, pipelined and sequential.")
    args = parser.parse_args()
    print(f"# {cpu_name()}, {platform.machine()}, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        model = demo_like_model(scratch)
        frame = cv2.resize(cv2.imread(str(next((ORFD / "rgb").glob("*.png")))), (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
        rows = {f"{backend}, {kind}": TraversabilityRuntime(model, backend, "fp32", static_shapes=shapes)
                for backend in ("onnxruntime", "openvino") for kind, shapes in (("dynamic", 0), ("static", 4))}
        began = time.perf_counter()
        auto = TraversabilityRuntime(model)
        rows[f"auto ({auto.backend} {auto.precision}), static"] = auto
        auto_load = time.perf_counter() - began
        times = {name: [] for name in rows}
        for name, runtime in rows.items():  # warm-up: compiles the frame's size
            runtime.predict(frame)
        names = list(rows)
        for round in range(args.rounds):  # each round starts one row later: no row always follows the same one
            for name in names[round % len(names):] + names[:round % len(names)]:
                runtime = rows[name]
                began = time.perf_counter()
                runtime.predict(frame)
                times[name].append(1000 * (time.perf_counter() - began))
        baseline = statistics.median(times["onnxruntime, dynamic"])
        print(f"\nEstimator, whole predict of a {WIDTH}x{HEIGHT} frame, medians of {args.rounds} interleaved rounds\n")
        print("| runtime | ms | Hz | speed-up over ONNX Runtime dynamic |\n| --- | ---: | ---: | ---: |")
        for name, values in times.items():
            ms = statistics.median(values)
            print(f"| {name} | {ms:.1f} | {1000 / ms:.1f} | {baseline / ms:.2f}x |")
        print(f"\nauto's first load (measuring every candidate): {auto_load:.2f} s")
        print(f"cold start to the first prediction, fresh interpreter, auto with its choice cached: "
              f"{cold_start(model):.2f} s", end="")
        model.with_name(f"{model.name}.auto.json").unlink()
        print(f"; without the cache (measuring): {cold_start(model):.2f} s")

        recording = rgbd_walk(scratch / "walk", args.frames)
        config = MapConfig(depth_scale=256, size=20, resolution=0.05)  # 400 x 400 cells, as the paper's 10 m at 0.025 m
        runs = {True: [], False: []}
        for run in range(args.map_runs):
            for pipeline in (True, False):
                out = scratch / f"map_{pipeline}_{run}"
                runs[pipeline].append(run_map(recording, out, config.model_copy(update={"pipeline": pipeline}),
                                              model=model))
                shutil.rmtree(out)
        print(f"\nMap loop, {args.frames} frames of {WIDTH}x{HEIGHT} into a {config.size} m map of {config.resolution} m "
              f"cells ({runs[True][0].semantic}), medians of {args.map_runs} runs each, interleaved\n")
        print("| loop | loop Hz | estimator Hz | map update ms |\n| --- | ---: | ---: | ---: |")
        for pipeline, summaries in runs.items():
            median = {key: statistics.median(getattr(s, key) for s in summaries)
                      for key in ("loop_hz", "estimator_hz", "integrate_ms_mean")}
            print(f"| {'pipelined' if pipeline else 'sequential'} | {median['loop_hz']:.1f} | {median['estimator_hz']:.1f} | "
                  f"{median['integrate_ms_mean']:.1f} |")


if __name__ == "__main__":
    main()
