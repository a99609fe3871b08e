"""Latency of a trained estimator on every backend and precision, beside the paper's heuristic baselines.

One 640x360 frame, batch 1: for the estimator the runtime's whole `predict` (resize, normalise, network,
one resize of the logits to the frame, sigmoid), from PyTorch and from its exports (fp32, and int8
calibrated on `--calibration`) on ONNX Runtime and OpenVINO (fp32, bf16 where the CPU computes it
natively, int8); for the baselines, randomly initialised (latency does not depend on the weights),
Segformer-b0 with 150 ADE20K classes and a Mask2Former of about the paper's size (Swin-T, 47.4 M
parameters), each with the per-class argmax and value lookup, at the frame's full size. The rows are
timed in interleaved rounds, so a load on the machine slows them alike and the ratios to ONNX Runtime fp32
hold; each time is the median of the rounds after a warm-up. Every estimator row is also scored on the
bundled hand-labelled GoPro frames: IoU against the labels, and the IoU of its mask with fp32's.
Last, seconds from a fresh `import egotrav.deploy.runtime` to the first prediction, per backend.

    .venv/bin/python benchmarks/estimator_latency.py --run out/demo/run --calibration out/demo/gopro/train_data
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import cv2
import torch
from transformers import (Mask2FormerConfig, Mask2FormerForUniversalSegmentation, SegformerConfig,
                          SegformerForSemanticSegmentation, SwinConfig)

from egotrav.deploy.export import run_export
from egotrav.deploy.runtime import PREPROCESSING_KEY, TraversabilityRuntime, native_bf16
from egotrav.model.estimator import load_estimator
from egotrav.evaluate.metrics import Counts
from egotrav.model.preprocess import preprocess

HEIGHT, WIDTH = 360, 640
LABELLED = Path(__file__).resolve().parents[1] / "data" / "gopro_max_walk" / "labels"


def heuristics() -> dict:
    """The paper's baselines on a full-size frame: name -> (predict(frame), parameters)."""
    torch.manual_seed(0)
    values = torch.rand(150)  # a hand-set traversability value per class
    segformer = SegformerForSemanticSegmentation(SegformerConfig(num_labels=150)).eval()
    swin_tiny = SwinConfig(embed_dim=96, depths=[2, 2, 6, 2], num_heads=[3, 6, 12, 24],
                           out_features=["stage1", "stage2", "stage3", "stage4"])
    mask2former = Mask2FormerForUniversalSegmentation(
        Mask2FormerConfig(backbone_config=swin_tiny.to_dict(), num_labels=65, use_pretrained_backbone=False)).eval()

    def pixels(frame):
        return torch.from_numpy(preprocess(frame, min(frame.shape[:2]))[None])

    @torch.no_grad()
    def segformer_heuristic(frame):
        logits = segformer(pixel_values=pixels(frame)).logits
        logits = torch.nn.functional.interpolate(logits, size=frame.shape[:2], mode="bilinear", align_corners=False)
        return values[logits.argmax(1)]

    @torch.no_grad()
    def mask2former_heuristic(frame):
        out = mask2former(pixel_values=pixels(frame))
        classes = out.class_queries_logits.softmax(-1)[..., :-1]  # drop "no object"
        masks = torch.nn.functional.interpolate(out.masks_queries_logits, size=frame.shape[:2], mode="bilinear",
                                                align_corners=False).sigmoid()
        return values[:65][torch.einsum("bqc,bqhw->bchw", classes, masks).argmax(1)]

    def size(model):
        return sum(p.numel() for p in model.parameters())

    return {"Segformer-b0 + argmax + lookup": (segformer_heuristic, size(segformer)),
            "Mask2Former (Swin-T) + argmax + lookup": (mask2former_heuristic, size(mask2former))}


def interleaved_ms(calls: dict, repeats: int, pause_s: float = 0.1) -> dict:
    """Median milliseconds per call, timed round-robin after one warm-up round. Each backend's worker
    threads spin for a while after a call returns; the pause keeps them off the next row's cores (measured:
    without it OpenVINO after ONNX Runtime int8 took 85 ms instead of 66)."""
    times = {name: [] for name in calls}
    for round_ in range(repeats + 1):
        for name, call in calls.items():
            time.sleep(pause_s)
            started = time.perf_counter()
            call()
            if round_:
                times[name].append(1000 * (time.perf_counter() - started))
    return {name: statistics.median(values) for name, values in times.items()}


def before_issue_15(run: Path, out: Path) -> Path:
    """The export as it was: the model's own graph, the full decode head and the full-size sigmoid (which
    the runtime then resized again)."""
    import json

    import onnx

    model = load_estimator(run)
    axes = {0: "batch", 2: "height", 3: "width"}
    size = model.config.image_size
    with warnings.catch_warnings():  # the tracer's warnings, as in egotrav.deploy.export
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (torch.zeros(1, 3, size, size),), str(out), input_names=["pixel_values"],
                          output_names=["traversability"], dynamic_axes={"pixel_values": axes, "traversability": axes},
                          opset_version=17, dynamo=False)
    graph = onnx.load(str(out))
    graph.metadata_props.add(key=PREPROCESSING_KEY, value=json.dumps({"image_size": size}))
    onnx.save(graph, str(out))
    return out


def startup_s(path: Path, backend: str, precision: str, cache: Path) -> float:
    """Seconds from a fresh interpreter's import of the runtime to its first prediction."""
    code = ("import time; started = time.perf_counter(); import numpy; "
            "from egotrav.deploy.runtime import TraversabilityRuntime; "
            f"TraversabilityRuntime({str(path)!r}, {backend!r}, {precision!r}).predict(numpy.zeros(({HEIGHT}, {WIDTH}, 3), numpy.uint8)); "
            "print(time.perf_counter() - started)")
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                env={**os.environ, "XDG_CACHE_HOME": str(cache)}).stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="a trained run (egotrav demo writes DIR/run)")
    parser.add_argument("--calibration", type=Path, required=True, help="the run's dataset, for the int8 export")
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()

    folder = Path(tempfile.mkdtemp())
    fp32 = run_export(args.run, folder / "fp32" / "model.onnx", format="openvino")
    int8 = run_export(args.run, folder / "int8" / "model.onnx", int8=True, calibration=args.calibration, format="openvino")
    ir32, ir8 = fp32.with_suffix(".xml"), int8.with_suffix(".xml")
    estimators = {"estimator, PyTorch fp32": TraversabilityRuntime(args.run),
                  "estimator, ONNX Runtime fp32, graph before #15": TraversabilityRuntime(
                      before_issue_15(args.run, folder / "before.onnx"), "onnxruntime", "fp32"),
                  "estimator, ONNX Runtime fp32": TraversabilityRuntime(fp32, "onnxruntime", "fp32"),
                  "estimator, ONNX Runtime int8": TraversabilityRuntime(int8, "onnxruntime", "int8"),
                  "estimator, OpenVINO fp32": TraversabilityRuntime(ir32, "openvino", "fp32")}
    if native_bf16():
        estimators["estimator, OpenVINO bf16"] = TraversabilityRuntime(ir32, "openvino", "bf16")
    estimators["estimator, OpenVINO int8"] = TraversabilityRuntime(ir8, "openvino", "int8")
    baselines = heuristics()

    pairs = [(cv2.imread(str(image)), cv2.imread(str(LABELLED / "labels" / image.name), cv2.IMREAD_GRAYSCALE))
             for image in sorted((LABELLED / "images").iterdir())]
    reference = [estimators["estimator, ONNX Runtime fp32"].predict(image) >= 0.5 for image, _ in pairs]
    scores = {}
    for name, runtime in estimators.items():
        counts, agreement = Counts(), []
        for (image, label), fp32_mask in zip(pairs, reference):
            prediction = runtime.predict(image)
            counts.add(prediction, label)
            mask = prediction >= 0.5
            agreement.append((mask & fp32_mask).sum() / max(1, (mask | fp32_mask).sum()))
        scores[name] = (counts.summary()["iou"], min(agreement))

    frame = cv2.resize(pairs[0][0], (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA)
    calls = {name: (lambda r=runtime: r.predict(frame)) for name, runtime in estimators.items()}
    calls.update({name: (lambda p=predict: p(frame)) for name, (predict, _) in baselines.items()})
    ms = interleaved_ms(calls, args.repeats)

    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{WIDTH}x{HEIGHT} frame, batch 1, median of {args.repeats} interleaved rounds after warm-up; {cpu}, "
          f"{platform.machine()}, {os.cpu_count()} cores, native bf16: {'yes' if native_bf16() else 'no'}, "
          f"load average {load:.1f} at the end")
    print("IoU: against the hand labels of data/gopro_max_walk/labels; vs fp32: of the mask with ONNX Runtime fp32's "
          "(the lower of the frames)")
    baseline = ms["estimator, ONNX Runtime fp32"]
    parameters = load_estimator(args.run).num_parameters()
    print(f"| {'model':48s} | params (M) | ms | Hz | x ORT fp32 | IoU | IoU vs fp32 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name in calls:
        size = parameters if name in estimators else baselines[name][1]
        iou, agreement = (f"{s:.3f}" for s in scores[name]) if name in estimators else ("-", "-")
        print(f"| {name:48s} | {size / 1e6:.1f} | {ms[name]:.1f} | {1000 / ms[name]:.1f} | {baseline / ms[name]:.2f} "
              f"| {iou} | {agreement} |")
    if not native_bf16():
        print("OpenVINO bf16: not measured, this CPU has neither AMX nor AVX512-BF16 (OpenVINO would run f32)")
    fastest = min(ms[name] for name in estimators)
    print(f"Mask2Former heuristic / fastest estimator: {ms['Mask2Former (Swin-T) + argmax + lookup'] / fastest:.1f}x")
    cache = Path(tempfile.mkdtemp())  # OpenVINO's compiled-model cache: empty at the first start, full at the second
    for label, path, backend, precision in (("ONNX Runtime fp32, .onnx", fp32, "onnxruntime", "fp32"),
                                            ("OpenVINO fp32, .xml", ir32, "openvino", "fp32"),
                                            ("OpenVINO int8, .xml", ir8, "openvino", "int8")):
        first, second = (startup_s(path, backend, precision, cache) for _ in range(2))
        print(f"import to first prediction, {label}: {first:.2f} s, restarted {second:.2f} s")


if __name__ == "__main__":
    main()
