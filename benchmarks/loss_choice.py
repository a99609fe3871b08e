"""Which loss to train from scratch with: the paper's against binary cross-entropy (prints numbers only).

Both train for the same time on the GoPro walk's automatic labels (the demo's dataset, keyframes within
1 s of a hand-labelled frame left out), then are scored on the two hand-labelled frames.

    .venv/bin/python benchmarks/loss_choice.py --dataset out/demo/gopro/dataset [--seconds 120]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import TrainConfig
from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.io.dataset import copy_subset
from egotrav.train.loop import run_train

LABELS = Path(__file__).resolve().parents[1] / "data" / "gopro_max_walk" / "labels"
FPS = 30000 / 1001


def held_out_copy(dataset: Path, work: Path) -> Path:
    """The dataset without samples within 1 s of a hand-labelled frame."""
    labelled = [int(p.stem.split("_")[1]) for p in (LABELS / "labels").glob("*.png")]
    copy_subset(dataset, work / "train_data", lambda r: all(abs(r["frame"] - f) / FPS > 1.0 for f in labelled))
    return work / "train_data"


def iou_on_hand_labels(run: Path) -> list[float]:
    runtime = TraversabilityRuntime(run)
    scores = []
    for path in sorted((LABELS / "images").glob("*.png")):
        truth = cv2.imread(str(LABELS / "labels" / path.name), cv2.IMREAD_GRAYSCALE)
        predicted = runtime.predict(cv2.imread(str(path))) >= 0.5
        valid, walkable = truth != 128, truth == 255
        scores.append(float((predicted & walkable & valid).sum() / ((predicted | walkable) & valid).sum()))
    return scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--seconds", type=float, default=120.0)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp())
    data = held_out_copy(args.dataset, work)
    print(f"{len((data / 'manifest.jsonl').read_text().splitlines())} training samples; {args.seconds:.0f} s each, "
          f"from scratch, on {platform.machine()} ({os.cpu_count()} cores)")
    for loss in ("paper", "bce"):
        config = TrainConfig(loss=loss, epochs=1000, batch_size=8, lr=1e-3, image_size=240, val_fraction=0.1,
                             time_budget_s=args.seconds)
        summary = run_train([data], work / loss, config)
        scores = iou_on_hand_labels(work / loss)
        print(f"{loss:6s} epochs {summary.epochs_run:3d}  IoU on hand labels {np.round(scores, 3).tolist()}  "
              f"mean {np.mean(scores):.3f}")


if __name__ == "__main__":
    main()
