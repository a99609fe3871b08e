"""The estimator's speed-accuracy front: image size x decoder width, each trained the same number of steps on
the same labels, timed through `TraversabilityRuntime` and scored on frames training never saw.

Labels: the demo's automatic GoPro labels (`--dataset`, the demo's DIR/gopro/dataset; keyframes within the
demo's `held_out_s` of a hand-labelled frame left out) and the synthetic walk's first 8 s (exact labels,
every third frame of a 9 fps walk, its frames written as an image folder so a teacher can see them all).
Scores: IoU on the hand-labelled GoPro frames (data/gopro_max_walk/labels) and on the synthetic walk's
frames from 9 s on (a stretch of street not in training). Speed: the row's ONNX export through the runtime
on one 640x360 frame, ONNX Runtime and OpenVINO (and OpenVINO at bf16 where the CPU computes it natively,
scored too, since bf16 is another network's numbers), medians of interleaved rounds (a load on the machine
slows every row alike), Hz the fastest's.

Each row is kept in OUT/rows/NAME-STEPS.json, so a second run only adds rows (and times every row again); a
row's training killed midway resumes from its last checkpoint (the same weights as a run not killed), and
a second run with more --steps trains each row on from where the first stopped.
`--teacher SIZExWIDTH --student SIZExWIDTH` adds the student trained with that row's run as its teacher
(egotrav train --teacher) beside the same student without one.

    nice -n 19 .venv/bin/python benchmarks/estimator_front.py --dataset out/demo/gopro/dataset --out out/front \
        [--rows 240x256 180x256 ...] [--steps 80] [--teacher 360x256 --student 180x128]
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import platform
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import DemoConfig, TrainConfig
from egotrav.deploy.export import run_export
from egotrav.deploy.runtime import TraversabilityRuntime, native_bf16
from egotrav.evaluate.metrics import Counts
from egotrav.files import read_json, write_json
from egotrav.io.dataset import DatasetWriter, copy_subset
from egotrav.io.video import VideoFrames
from egotrav.synthetic import SyntheticWalk
from egotrav.train.loop import run_train
from estimator_latency import interleaved_ms

DATA = Path(__file__).resolve().parents[1] / "data" / "gopro_max_walk"
HAND = DATA / "labels"
SIZES, WIDTHS = (144, 160, 180, 240, 360), (256, 128, 64)
WALK = SyntheticWalk(duration=12.0, fps=9.0, width=640, height=360)
TRAIN_UNTIL_S, TEST_FROM_S, KEYFRAME_EVERY = 8.0, 9.0, 3
HEIGHT, WIDTH = 360, 640
#: What each row is timed on (backend, precision, the name of its column): bf16 only where it is native.
SERVED = [("onnxruntime", "fp32", "ms_onnxruntime"), ("openvino", "fp32", "ms_openvino")] + (
    [("openvino", "bf16", "ms_openvino_bf16")] if native_bf16() else [])


def gopro_train_data(dataset: Path, work: Path) -> Path:
    """The demo's training copy: keyframes within held_out_s of a hand-labelled frame left out."""
    folder = work / "gopro_train"
    if not (folder / "manifest.jsonl").is_file():
        fps = VideoFrames(DATA / "max-heromode.mp4").fps
        labelled = [int(p.stem.split("_")[1]) for p in (HAND / "labels").glob("*.png")]
        held_out_s = DemoConfig().held_out_s
        copy_subset(dataset, folder, lambda r: all(abs(r["frame"] - f) / fps > held_out_s for f in labelled))
    return folder


def synthetic_data(work: Path) -> tuple[Path, list[tuple[np.ndarray, np.ndarray]]]:
    """The walk's training dataset (keyframes of its first 8 s, their source an image folder of every frame)
    and its held-out frames with labels (255 traversable, 0 not)."""
    folder, frames = work / "synthetic_train", work / "synthetic_walk"
    test_folder = work / "synthetic_test"
    if not (test_folder / "done").is_file():
        frames.mkdir(parents=True, exist_ok=True)
        (test_folder / "images").mkdir(parents=True, exist_ok=True)
        (test_folder / "labels").mkdir(parents=True, exist_ok=True)
        writer, times = DatasetWriter(folder), []
        for index, t in enumerate(WALK.frame_times):
            if TRAIN_UNTIL_S <= t < TEST_FROM_S or (t >= TEST_FROM_S and index % KEYFRAME_EVERY):
                continue
            frame, name = WALK.render(t), f"{index:06d}.png"
            if t < TRAIN_UNTIL_S:
                cv2.imwrite(str(frames / name), frame.rgb)
                times.append(t)
                if index % KEYFRAME_EVERY == 0:
                    writer.add(f"frame_{index:06d}", frame.rgb, frame.traversability,
                               {"source": str(frames), "frame": index, "timestamp": float(t)})
            else:
                cv2.imwrite(str(test_folder / "images" / name), frame.rgb)
                cv2.imwrite(str(test_folder / "labels" / name), (255 * frame.traversability).astype(np.uint8))
        (frames / "times.txt").write_text("".join(f"{t:.6f}\n" for t in times))
        (test_folder / "done").write_text("")
    return folder, _pairs(test_folder)


def _pairs(folder: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(cv2.imread(str(image)), cv2.imread(str(folder / "labels" / image.name), cv2.IMREAD_GRAYSCALE))
            for image in sorted((folder / "images").glob("*.png"))]


def iou(runtime: TraversabilityRuntime, pairs) -> float:
    counts = Counts()
    for image, label in pairs:
        counts.add(runtime.predict(image), label)
    return counts.summary()["iou"]


def run_row(name: str, config: TrainConfig, datasets: list[Path], work: Path, tests: dict) -> dict:
    """Train, export and score one row (kept in OUT/rows/NAME-STEPS.json)."""
    record = work / "rows" / f"{name}-{config.steps}.json"
    if record.is_file():
        return read_json(record, "front row")
    run = work / "runs" / name
    resume = (run / "last" / "training_state.json").is_file()  # a killed benchmark goes on where it stopped
    summary = run_train(datasets, run, config, resume=resume, fresh=not resume)
    model = run_export(run, run / "model.onnx")
    runtime = TraversabilityRuntime(model, "onnxruntime", "fp32")
    row = {"name": name, "image_size": config.image_size, "decoder_width": config.decoder_width,
           "teacher": config.teacher, "steps": summary.steps, "train_samples": summary.train_samples,
           **{f"iou_{key}": round(iou(runtime, pairs), 4) for key, pairs in tests.items()}}
    if native_bf16():
        bf16 = TraversabilityRuntime(model, "openvino", "bf16")
        row.update({f"iou_{key}_bf16": round(iou(bf16, pairs), 4) for key, pairs in tests.items()})
    record.parent.mkdir(exist_ok=True)
    write_json(record, row)
    print(row, flush=True)
    return row


def time_rows(rows: list[dict], work: Path, repeats: int) -> None:
    """Milliseconds per 640x360 frame for every row's export on both backends, in interleaved rounds."""
    frame = cv2.resize(cv2.imread(str(sorted((HAND / "images").glob("*.png"))[0])), (WIDTH, HEIGHT),
                       interpolation=cv2.INTER_AREA)
    calls = {}
    for row, (backend, precision, column) in itertools.product(rows, SERVED):
        runtime = TraversabilityRuntime(work / "runs" / row["name"] / "model.onnx", backend, precision)
        calls[(row["name"], column)] = lambda r=runtime: r.predict(frame)
    ms = interleaved_ms(calls, repeats)
    for row in rows:
        row.update({column: round(ms[(row["name"], column)], 1) for _, _, column in SERVED})
        row["hz"] = round(1000 / min(row[column] for _, _, column in SERVED), 1)


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 4), sharex=True)
    markers = {256: "o", 128: "s", 64: "^"}
    for axis, key, label in ((axes[0], "iou_gopro", "IoU, GoPro hand-labelled frames"),
                             (axes[1], "iou_synthetic", "IoU, held-out synthetic frames")):
        for width in sorted({r["decoder_width"] for r in rows if not r["teacher"]}, reverse=True):
            line = sorted((r for r in rows if r["decoder_width"] == width and not r["teacher"]), key=lambda r: r["hz"])
            axis.plot([r["hz"] for r in line], [r[key] for r in line], marker=markers.get(width, "x"),
                      label=f"decoder width {width}")
            for r in line:
                axis.annotate(f"{r['image_size']}", (r["hz"], r[key]), textcoords="offset points", xytext=(4, 4),
                              fontsize=8)
        for r in (r for r in rows if r["teacher"]):
            axis.plot([r["hz"]], [r[key]], marker="*", markersize=12, linestyle="none", color="black",
                      label=f"{r['image_size']} px / {r['decoder_width']}, with teacher")
        axis.set_xlabel("Hz, 640x360 frame, TraversabilityRuntime (the fastest of the rows' backends)")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.suptitle(title, fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=100)


def size_width(text: str) -> tuple[int, int]:
    size, width = text.split("x")
    return int(size), int(width)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True, help="the demo's DIR/gopro/dataset")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--rows", nargs="*", type=size_width, default=list(itertools.product(SIZES, WIDTHS)),
                        help="SIZExWIDTH rows to train (default: every size and width), in this order")
    parser.add_argument("--steps", type=int, default=DemoConfig().train.steps)
    parser.add_argument("--teacher", type=size_width, help="a row whose run teaches --student")
    parser.add_argument("--student", type=size_width)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    work = args.out
    datasets = [gopro_train_data(args.dataset, work)]
    synthetic, synthetic_test = synthetic_data(work)
    datasets.append(synthetic)
    tests = {"gopro": _pairs(HAND), "synthetic": synthetic_test}
    base = DemoConfig().train
    rows = []
    for size, width in args.rows:
        config = base.model_copy(update={"steps": args.steps, "image_size": size, "decoder_width": width})
        rows.append(run_row(f"{size}x{width}", config, datasets, work, tests))
    if args.teacher and args.student:
        teacher = work / "runs" / "{}x{}".format(*args.teacher)
        config = base.model_copy(update={"steps": args.steps, "image_size": args.student[0],
                                         "decoder_width": args.student[1], "teacher": str(teacher)})
        rows.append(run_row("{}x{}-teacher-{}x{}".format(*args.student, *args.teacher), config, datasets, work, tests))
    time_rows(rows, work, args.repeats)
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor())
    machine = f"{cpu}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end"
    bf16 = ["iou_gopro_bf16", "iou_synthetic_bf16"] if native_bf16() else []
    fields = ["name", "image_size", "decoder_width", "teacher", "steps", "train_samples", "iou_gopro",
              "iou_synthetic", *bf16, *(column for _, _, column in SERVED), "hz"]
    with (work / "front.csv").open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fields)
        writer.writeheader()
        writer.writerows(rows)
    write_json(work / "front.json", {"machine": machine, "steps": args.steps, "rows": rows})
    plot(rows, work / "front.png", f"{args.steps} steps each, batch {base.batch_size}; {machine}")
    print(machine)
    for row in rows:
        print(",".join(str(row[f]) for f in fields))


if __name__ == "__main__":
    main()
