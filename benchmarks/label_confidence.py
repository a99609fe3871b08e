"""Does a label's confidence say which labels are wrong? (prints numbers only)

On the synthetic walk (exact truth), every labelled frame is annotated as `egotrav annotate` does it, and a
share of them is broken on purpose first (egotrav.synthetic.inject_failure: a prompt moved onto an
obstacle, the whole track shifted sideways, the track passing behind an obstacle). The walk's scene points
stand in for the SfM points (annotate/scene.py), and the neighbour signal is computed once every frame is
labelled, as annotate does it. Printed: each frame's confidence, signals and IoU against
the exact traversability; the Spearman rank correlation between confidence and IoU; and the mean IoU of
the labels kept at a few confidence thresholds against all labels, for three seeds. Then the same on the GoPro walk's two
hand-labelled frames (poses from the bundled clip first, which takes a few minutes).

    .venv/bin/python benchmarks/label_confidence.py [--no-gopro] [--every-signal] [--seeds 0,1,2]

--every-signal also computes the signals whose weight is 0 (at a weight too small to matter), so that
each can be judged on its own from the printed rows. --seeds picks other broken frames (the weights were
chosen on seeds 0-2; 3-5 are held out).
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
from egotrav.config import Profile, load_profile
from egotrav.io.dataset import DatasetWriter
from egotrav.io.video import Frame
from egotrav.synthetic import CROSSWALK, FAILURES, SyntheticWalk, inject_failure

DATA = Path(__file__).resolve().parents[1] / "data"
THRESHOLDS = (0.8, 0.9, 0.95, 0.98)
SEEDS = (0, 1, 2)  # which frames break, and how


def iou(label: np.ndarray, truth: np.ndarray, valid: np.ndarray) -> float:
    return float((label & truth & valid).sum() / max(1, ((label | truth) & valid).sum()))


def benchmark_profile(height: float) -> Profile:
    """The urban profile at the given camera height; with --every-signal, no signal has a weight of 0."""
    profile = load_profile("urban")
    update = {"footsteps": profile.footsteps.model_copy(update={"height": height})}
    if "--every-signal" in sys.argv:
        update["confidence"] = profile.confidence.model_copy(
            update={name: weight or 1e-9 for name, weight in profile.confidence.weights().items()})
    return profile.model_copy(update=update)


def synthetic_rows(every: int = 5, broken_share: float = 0.4, seed: int = 0) -> list[dict]:
    """One row per labelled frame of a 16 s synthetic walk, `broken_share` of them with an injected failure."""
    walk = SyntheticWalk(duration=16.0, fps=10.0)
    profile = benchmark_profile(walk.camera_height)
    rng = np.random.default_rng(seed)
    rows, outcomes = [], {}
    with tempfile.TemporaryDirectory() as out:
        writer = DatasetWriter(Path(out))
        labeller = pipeline.Labeller(Path(out), profile, walk.trajectory(), walk.camera, None, "synthetic walk",
                                     walk.points())
        original = pipeline.footsteps_in_frame
        for index in range(0, len(walk.frame_times) - 10, every):  # frames with at least 1 s of track ahead
            t = float(walk.frame_times[index])
            rendered = walk.render(t)
            kind = str(rng.choice(FAILURES)) if rng.random() < broken_share else None

            def footsteps(*args, **kwargs):
                steps = original(*args, **kwargs)
                return steps if kind is None else inject_failure(steps, rendered, kind, rng)

            with mock.patch.object(pipeline, "footsteps_in_frame", footsteps):
                outcome = labeller.label(Frame(index, t, rendered.rgb))
            row = {"frame": index, "failure": kind}
            if outcome["skip"] is None:
                writer.commit(outcome["id"], outcome["record"])
                label = cv2.imread(str(Path(out) / "labels" / f"{outcome['id']}.png"), cv2.IMREAD_GRAYSCALE) > 127
                truth = rendered.traversability > 0.5
                row["iou"] = round(iou(label, truth, np.ones_like(truth)), 3)
                row["iou_without_crosswalk"] = round(iou(label, truth, rendered.semantic != CROSSWALK), 3)
                row["occluded"] = len(outcome["record"]["occluded"])
                outcomes[outcome["id"]] = row
            else:
                row["skip"] = outcome["skip"]
            rows.append(row)
        pipeline.add_neighbour_agreement(writer, labeller.chunks, profile)
        for record in writer.records:
            outcomes[record["id"]].update(confidence=record["confidence"], **record["confidence_signals"])
    return rows


def gopro_rows() -> list[dict]:
    """The GoPro walk's two hand-labelled frames, annotated from poses of the bundled clip."""
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.config import PosesConfig
    from egotrav.io.recording import Recording
    from egotrav.poses.pipeline import run_poses
    from egotrav.io.posed import PosedRecording

    labels = DATA / "gopro_max_walk/labels"
    frames = sorted(int(p.stem.split("_")[1]) for p in (labels / "labels").glob("frame_*.png"))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run_poses(Recording(path=DATA / "gopro_max_walk/max-heromode.mp4"), tmp / "poses", PosesConfig())
        posed = PosedRecording.open(poses=tmp / "poses")
        profile = benchmark_profile(posed.height)
        (tmp / "frames.txt").write_text("".join(f"{f}\n" for f in frames))
        run_annotate(posed, tmp / "data", profile, select=f"list:{tmp / 'frames.txt'}")
        records = {json.loads(line)["id"]: json.loads(line) for line in (tmp / "data/manifest.jsonl").read_text().splitlines()}
        rows = []
        for frame in frames:
            truth = cv2.imread(str(labels / f"labels/frame_{frame:03d}.png"), cv2.IMREAD_GRAYSCALE)
            record = records[f"frame_{frame:06d}"]
            label = cv2.imread(str(tmp / f"data/labels/frame_{frame:06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
            rows.append({"frame": frame, "iou": round(iou(label, truth == 255, truth != 128), 3),
                         "confidence": record["confidence"], **record["confidence_signals"]})
    return rows


def summarise(name: str, rows: list[dict], key: str = "iou") -> None:
    scored = [r for r in rows if key in r]
    ious = np.array([r[key] for r in scored])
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
    seeds = [int(s) for s in sys.argv[sys.argv.index("--seeds") + 1].split(",")] if "--seeds" in sys.argv else SEEDS
    for seed in seeds:
        rows = synthetic_rows(seed=seed)
        for row in rows:
            print(json.dumps({"seed": seed, **row}))
        summarise(f"synthetic walk, seed {seed}", rows)
        pooled += rows
    summarise("synthetic walk, all seeds", pooled)
    # The offline segmenter has no semantic model to add the crosswalk, and no signal inside a label can
    # tell that a crosswalk in view was left out: the same scores with the crosswalk's pixels not judged.
    summarise("synthetic walk, all seeds, crosswalk pixels not judged", pooled, "iou_without_crosswalk")
    if "--no-gopro" not in sys.argv:
        rows = gopro_rows()
        for row in rows:
            print(json.dumps(row))
        summarise("GoPro hand-labelled frames", rows)
    print(f"machine: {platform.machine()}, {__import__('os').cpu_count()} cores")


if __name__ == "__main__":
    main()
