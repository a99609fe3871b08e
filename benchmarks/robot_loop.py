"""The robot's loop on this CPU: the estimator's default before #22 (240 px, ONNX Runtime with dynamic
shapes) against today's default (`TrainConfig`'s image size and decoder width, `auto` with static shapes), in
the same run, and `egotrav map`'s loop (estimator plus map update) pipelined and in sequence.

The estimators are the demo's architecture, Segformer-b0 with 150 ADE20K classes and the 1x1 head,
randomly initialised (latency does not depend on the weights), exported to ONNX. The frame is the bundled
ORFD frame at 640x360 (depth resized with nearest neighbours). Estimator rows: the whole `predict` (resize,
normalise, network, one resize of the logits, sigmoid), timed round-robin after a warm-up round with a
pause before each call (each backend's threads spin for a while after a run), medians. Cold start: a fresh
interpreter importing the runtime, loading the default's file with `auto` and predicting one frame, with and
without the measured choice cached beside the model. Loop: `run_map` with the default over `--frames`
copies of the frame along a straight track, a 20 m map of 0.05 m cells (the frame's depths start at 5.5 m;
400 x 400 cells, as the paper's 10 m at 0.025 m), its `loop_hz` and `estimator_hz`, pipelined and
sequential runs interleaved.

    .venv/bin/python benchmarks/robot_loop.py
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
from estimator_latency import interleaved_ms

from egotrav.config import MapConfig, TrainConfig
from egotrav.deploy.export import run_export
from egotrav.deploy.navigate import run_map
from egotrav.deploy.runtime import TraversabilityRuntime, cpu_name
from egotrav.io.recording import Recording

ORFD = Path(__file__).resolve().parents[1] / "data" / "orfd"
WIDTH, HEIGHT = 640, 360
#: The estimator's default before #22: 240 px, the full decoder (256), run by ONNX Runtime with dynamic shapes.
BEFORE = (240, None)


def estimator_file(folder: Path, image_size: int, decoder_width: int | None) -> Path:
    """A randomly initialised estimator of the demo's architecture at `image_size` px, exported to ONNX."""
    import torch
    from transformers import SegformerConfig

    from egotrav.model.estimator import EstimatorConfig, TraversabilityEstimator

    torch.manual_seed(0)
    segformer = SegformerConfig(num_labels=150, decoder_hidden_size=decoder_width or 256).to_dict()
    name = f"model_{image_size}x{decoder_width or 256}"
    TraversabilityEstimator(EstimatorConfig(segformer=segformer, image_size=image_size)).eval().save_pretrained(
        folder / name)
    return run_export(folder / name, folder / f"{name}.onnx")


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
    default = TrainConfig()
    print(f"# {cpu_name()}, {os.cpu_count()} cores, {platform.machine()}, Python {platform.python_version()}")
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        before = estimator_file(scratch, *BEFORE)
        model = estimator_file(scratch, default.image_size, default.decoder_width)
        shown = f"{default.image_size} px / {default.decoder_width or 256}"
        frame = cv2.resize(cv2.imread(str(next((ORFD / "rgb").glob("*.png")))), (WIDTH, HEIGHT),
                           interpolation=cv2.INTER_AREA)
        rows = {f"{BEFORE[0]} px, onnxruntime dynamic (the default before #22)": TraversabilityRuntime(
                    before, "onnxruntime", "fp32", static_shapes=0),
                f"{BEFORE[0]} px, openvino static": TraversabilityRuntime(before, "openvino", "fp32")}
        rows.update({f"default {shown}, {backend} static": TraversabilityRuntime(model, backend, "fp32")
                     for backend in ("onnxruntime", "openvino")})
        began = time.perf_counter()
        auto = TraversabilityRuntime(model)
        auto_load = time.perf_counter() - began
        rows[f"default {shown}, auto ({auto.backend} {auto.precision})"] = auto
        ms = interleaved_ms({name: functools.partial(runtime.predict, frame) for name, runtime in rows.items()},
                            args.rounds)
        baseline = ms[next(iter(rows))]
        print(f"\nEstimator, whole predict of a {WIDTH}x{HEIGHT} frame, medians of {args.rounds} interleaved rounds\n")
        print("| runtime | ms | Hz | speed-up over the default before #22 |\n| --- | ---: | ---: | ---: |")
        for name, value in ms.items():
            print(f"| {name} | {value:.1f} | {1000 / value:.1f} | {baseline / value:.2f}x |")
        print(f"\nauto's first load of the default (measuring every candidate): {auto_load:.2f} s")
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
        print(f"\nMap loop, {args.frames} frames of {WIDTH}x{HEIGHT} into a {config.size} m map of "
              f"{config.resolution} m cells, the default {shown} ({runs[True][0].semantic}), medians of "
              f"{args.map_runs} runs each, interleaved\n")
        print("| loop | loop Hz | estimator Hz | map update ms |\n| --- | ---: | ---: | ---: |")
        for pipeline, summaries in runs.items():
            median = {key: statistics.median(getattr(s, key) for s in summaries)
                      for key in ("loop_hz", "estimator_hz", "integrate_ms_mean")}
            print(f"| {'pipelined' if pipeline else 'sequential'} | {median['loop_hz']:.1f} | "
                  f"{median['estimator_hz']:.1f} | {median['integrate_ms_mean']:.1f} |")


if __name__ == "__main__":
    main()
