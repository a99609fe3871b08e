"""IoU of the classical prompt segmenter against hand labels and the synthetic walk (prints numbers only).

Prompts: three points spread over the labelled walkable region (CamVid pavement, the GoPro walk's
hand-labelled sidewalk), or the exact footsteps of the synthetic walk. Each proposal is scored, then the
filtered result (area filter, largest contour) that the annotation stage uses.

    .venv/bin/python benchmarks/prompt_segmenter.py
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.annotate.footsteps import footsteps_in_frame
from egotrav.annotate.prompt import ClassicalSegmenter, filter_proposals, prompts_inside
from egotrav.config import FootstepsConfig, PromptConfig
from egotrav.synthetic import SyntheticWalk

DATA = Path(__file__).resolve().parents[1] / "data"
PROPOSALS = ("grabcut", "flood")


def iou(mask: np.ndarray, truth: np.ndarray, ignore: np.ndarray) -> float:
    valid = ~ignore
    return float((mask & truth & valid).sum() / max(1, ((mask | truth) & valid).sum()))


def cases():
    for path in sorted((DATA / "gopro_max_walk/labels/images").glob("*.png")):
        label = cv2.imread(str(path.parent.parent / "labels" / path.name), cv2.IMREAD_GRAYSCALE)
        yield f"gopro/{path.stem}", cv2.imread(str(path)), label == 255, label == 128, prompts_inside(label == 255)
    for path in sorted((DATA / "camvid/images").glob("*.png")):
        label = cv2.imread(str(path.parent.parent / "labels" / path.name), cv2.IMREAD_GRAYSCALE)
        yield f"camvid/{path.stem}", cv2.imread(str(path)), label == 4, label == 11, prompts_inside(label == 4)
    walk = SyntheticWalk(duration=6.0, width=640, height=480)
    config = FootstepsConfig(height=walk.camera_height, horizon=3.0)
    for index in (5, 15, 25):
        t = walk.frame_times[index]
        frame = walk.render(t)
        steps = footsteps_in_frame(walk.trajectory(), walk.camera, index, t, config)
        yield f"synthetic/{index}", frame.rgb, frame.traversability > 0.5, frame.semantic == 0, steps.prompts


def main() -> None:
    config = PromptConfig()
    segmenter = ClassicalSegmenter(config)
    rows, seconds = [], []
    for name, image, truth, ignore, prompts in cases():
        started = time.perf_counter()
        proposals = segmenter.propose(image, prompts)
        final = filter_proposals(proposals, config)
        final = np.zeros_like(truth) if final is None else final
        seconds.append(time.perf_counter() - started)
        row = {"image": name, **{p: round(iou(m, truth, ignore), 3) for p, m in zip(PROPOSALS, proposals)},
               "filtered": round(iou(final, truth, ignore), 3)}
        rows.append(row)
        print(json.dumps(row))
    for group in ("gopro", "camvid", "synthetic"):
        scores = [r["filtered"] for r in rows if r["image"].startswith(group)]
        print(f"{group}: mean filtered IoU {np.mean(scores):.3f} over {len(scores)} images")
    print(f"{np.mean(seconds):.2f} s per image (2 proposals, {config.working_width} px wide) on "
          f"{platform.machine()}, {__import__('os').cpu_count()} cores")


if __name__ == "__main__":
    main()
