"""Does a label's confidence say which labels are wrong? (prints numbers only)

On the synthetic walk (exact truth), every labelled frame is annotated as `egotrav annotate` does it, and a
share of them is broken on purpose first (egotrav.synthetic.inject_failure: a prompt moved onto an
obstacle, the whole track shifted sideways). Printed: each frame's confidence, signals and IoU against
the exact traversability; the Spearman rank correlation between confidence and IoU; and the mean IoU of
the labels kept at a few confidence thresholds against all labels, for three seeds. Then the same on the GoPro walk's two
hand-labelled frames (poses from the bundled clip first, which takes a few minutes).

    .venv/bin/python benchmarks/label_confidence.py [--no-gopro]
"""

from __future__ import annotations

import json
import platform
import sys
import tempfile
from pathlib import Path
from unittest import mock

import cv2
import numpy as np
from scipy.stats import spearmanr

from egotrav.annotate import pipeline
from egotrav.config import load_profile
from egotrav.io.video import Frame
from egotrav.synthetic import FAILURES, SyntheticWalk, inject_failure

DATA = Path(__file__).resolve().parents[1] / "data"
THRESHOLDS = (0.8, 0.9, 0.95, 0.98)
SEEDS = (0, 1, 2)  # which frames break, and how


def iou(label: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> float:
    return float((label & truth & valid).sum() / max(1, ((label | truth) & valid).sum()))


def synthetic_rows(every: int = 5, broken_share: float = 0.4, seed: int = 0) -> list[dict]:
    """One row per labelled frame of a 16 s synthetic walk, `broken_share` of them with an injected failure."""
    walk = SyntheticWalk(duration=16.0, fps=10.0)
    profile = load_profile("urban")
    profile = profile.model_copy(update={"footsteps": profile.footsteps.model_copy(update={"height": walk.camera_height})})
    rng = np.random.default_rng(seed)
    rows = []
    with tempfile.TemporaryDirectory() as out:
        for folder in ("images", "labels"):
            (Path(out) / folder).mkdir()
        labeller = pipeline.Labeller(Path(out), profile, walk.trajectory(), walk.camera, None, "synthetic walk")
        original = pipeline.footsteps_in_frame
        for index in range(0, len(walk.frame_times) - 10, every):  # frames with at least 1 s of track ahead
            t = float(walk.frame_times[index])
            rendered = walk.render(t)
            kind = str(rng.choice(FAILURES)) if rng.random() < broken_share else None

            def footsteps(*args, **kwargs):
                steps = original(*args, **kwargs)
                return steps if kind is None else inject_failure(steps, rendered.semantic, kind, rng)

            with mock.patch.object(pipeline, "footsteps_in_frame", footsteps):
                outcome = labeller.label(Frame(index, t, rendered.rgb))
            row = {"frame": index, "failure": kind}
            if outcome["skip"] is None:
                label = cv2.imread(str(Path(out) / "labels" / f"{outcome['id']}.png"), cv2.IMREAD_GRAYSCALE) > 127
                truth = rendered.traversability > 0.5
                row.update(iou=round(iou(label, truth, np.ones_like(truth)), 3),
                           confidence=outcome["record"]["confidence"], **outcome["record"]["confidence_signals"])
            else:
                row["skip"] = outcome["skip"]
            rows.append(row)
    return rows


def gopro_rows() -> list[dict]:
    """The GoPro walk's two hand-labelled frames, annotated from poses of the bundled clip."""
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import PosesConfig
    from egotrav.io.recording import Recording
    from egotrav.poses.pipeline import run_poses
    from egotrav.poses.result import recording_from_poses

    labels = DATA / "gopro_max_walk/labels"
    frames = sorted(int(p.stem.split("_")[1]) for p in (labels / "labels").glob("frame_*.png"))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run_poses(Recording(path=DATA / "gopro_max_walk/max-heromode.mp4"), tmp / "poses", PosesConfig())
        recording, height = recording_from_poses(tmp / "poses", None, accept_failed_checks=False)
        profile = load_profile("urban")
        profile = profile.model_copy(update={"footsteps": profile.footsteps.model_copy(update={"height": height})})
        (tmp / "frames.txt").write_text("".join(f"{f}\n" for f in frames))
        run_annotate(recording, tmp / "data", profile, select=f"list:{tmp / 'frames.txt'}")
        records = {json.loads(line)["id"]: json.loads(line) for line in (tmp / "data/manifest.jsonl").read_text().splitlines()}
        rows = []
        for frame in frames:
            truth = cv2.imread(str(labels / f"labels/frame_{frame:03d}.png"), cv2.IMREAD_GRAYSCALE)
            record = records[f"frame_{frame:06d}"]
            label = cv2.imread(str(tmp / f"data/labels/frame_{frame:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
            rows.append({"frame": frame, "iou": round(iou(label, truth == 255, truth != 128), 3),
                         "confidence": record["confidence"], **record["confidence_signals"]})
    return rows


def summarise(name: str, rows: list[dict]) -> None:
    scored = [r for r in rows if "iou" in r]
    ious = np.array([r["iou"] for r in scored])
    confidences = np.array([r["confidence"] for r in scored])
    print(f"{name}: {len(scored)} labels ({sum(r.get('failure') is not None for r in scored)} broken on purpose, "
          f"{len(rows) - len(scored)} skipped), mean IoU {ious.mean():.3f}")
    if len(scored) > 2:
        print(f"  Spearman rank correlation confidence vs IoU: {spearmanr(confidences, ious).statistic:.3f}")
        order = np.argsort(confidences)
        rest = ious[order[max(1, len(order) // 10):]]
        print(f"  without the lowest-confidence tenth: mean IoU {rest.mean():.3f} over {len(rest)}")
        for threshold in THRESHOLDS:
            kept = ious[confidences >= threshold]
            if len(kept):
                print(f"  confidence >= {threshold}: {len(kept)} kept, mean IoU {kept.mean():.3f}")


def main() -> None:
    pooled = []
    for seed in SEEDS:
        rows = synthetic_rows(seed=seed)
        for row in rows:
            print(json.dumps({"seed": seed, **row}))
        summarise(f"synthetic walk, seed {seed}", rows)
        pooled += rows
    summarise("synthetic walk, all seeds", pooled)
    if "--no-gopro" not in sys.argv:
        rows = gopro_rows()
        for row in rows:
            print(json.dumps(row))
        summarise("GoPro hand-labelled frames", rows)
    print(f"machine: {platform.machine()}, {__import__('os').cpu_count()} cores")


if __name__ == "__main__":
    main()
