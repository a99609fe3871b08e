"""COLMAP's global bundle adjustment settings, measured: each finished poses folder's keyframe databases (every
chunk's, or the clip's) mapped again by the incremental mapper with each variant, timed, and compared with the
folder's ground truth where there is one and with the default variant's cameras. A walk played forward and
back (benchmarks/poses.py's 1x-16x clips, `pingpong:FRAMES`, the walk's frame count) is its own truth: each
pass shows the frames of the pass before in reverse, so where a chunk holds two passes their cameras at the
same frame of the walk are in the same place (`pass_gap_pct`: their RMS distance, % of a pass's path).

    python benchmarks/mapping_options.py out/benchmarks/poses/long/8x_c20o6=pingpong:315 \
        out/poses_kitti06=kitti:data/kitti06 out/loop_0.5min_c20o6=loop:0.5:0 --out out/benchmarks/mapping

Each mapping is seeded and on one thread, as egotrav's own (sfm.incremental_options); the errors are of the
cameras' centres after a similarity alignment (COLMAP's scale is arbitrary), as % of the path. Rows are added to
OUT/mapping.jsonl as they are measured."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import pycolmap

from egotrav.config import PosesConfig
from egotrav.deploy.runtime import cpu_name
from egotrav.io.trajectory import read_kitti
from egotrav.poses import sfm
from egotrav.poses.scale import similarity

#: Each variant's settings on top of egotrav's: (the pipeline's options, the mapper's options).
VARIANTS: dict[str, tuple[dict, dict]] = {
    "default": ({}, {}),
    "global ratio 1.3": ({"ba_global_frames_ratio": 1.3, "ba_global_points_ratio": 1.3}, {}),
    "global ratio 1.5": ({"ba_global_frames_ratio": 1.5, "ba_global_points_ratio": 1.5}, {}),
    "global refinements 2": ({"ba_global_max_refinements": 2}, {}),
    "redundant points left out": ({}, {"ba_global_ignore_redundant_points3D": True}),
}


def databases(folder: Path) -> list[Path]:
    """The chunks' databases in order, or the clip's own."""
    chunks = sorted((folder / "chunks").glob("*/colmap/database.db"))
    return chunks or [folder / "colmap" / "database.db"]


def keyframe_times(folder: Path) -> dict[str, float]:
    saved = json.loads((folder / "keyframes" / "keyframes.json").read_text())
    return {k["name"]: k["timestamp"] for k in saved["keyframes"]}


def truth_positions(spec: str | None, times: np.ndarray) -> np.ndarray | None:
    """Ground-truth camera centres at `times`: `kitti:DIR` (poses.txt, times.txt) or `loop:MINUTES:START`."""
    if spec is None:
        return None
    kind, _, rest = spec.partition(":")
    if kind == "kitti":
        truth = read_kitti(Path(rest) / "poses.txt", Path(rest) / "times.txt")
        return truth.positions[np.searchsorted(truth.timestamps, times - 1e-6)]
    if kind == "loop":
        from egotrav.synthetic import CityBlockLoop

        minutes, start = (float(v) for v in rest.split(":"))
        walk = CityBlockLoop(duration=60 * minutes, start=start)
        return walk.poses(times + walk.start)[:, :3, 3]
    raise SystemExit(f"unknown truth {spec!r}: kitti:DIR or loop:MINUTES:START")


def walk_frame(index: np.ndarray, frames: int) -> np.ndarray:
    """The frame of the walk that a ping-pong clip's frame `index` shows (every other pass runs backwards)."""
    return np.where((index // frames) % 2 == 0, index % frames, frames - 1 - index % frames)


def pass_gap_pct(index: np.ndarray, positions: np.ndarray, frames: int) -> float | None:
    """RMS distance between neighbouring passes' cameras (clip frame `index`, `positions`) at the same frame
    of the walk (the later pass's interpolated at the earlier's frames), as % of the earlier pass's path;
    None with one pass."""
    passes, source = index // frames, walk_frame(index, frames)
    gaps, path = [], 0.0
    for first, second in zip(np.unique(passes)[:-1], np.unique(passes)[1:], strict=True):
        a, b = passes == first, passes == second
        order_a, order_b = np.argsort(source[a]), np.argsort(source[b])
        sa, pa, sb, pb = source[a][order_a], positions[a][order_a], source[b][order_b], positions[b][order_b]
        inside = (sa >= sb[0]) & (sa <= sb[-1])
        if inside.sum() < 3:
            continue
        between = np.stack([np.interp(sa[inside], sb, pb[:, axis]) for axis in range(3)], -1)
        gaps.extend(np.linalg.norm(pa[inside] - between, axis=1))
        path = max(path, float(np.sum(np.linalg.norm(np.diff(pa, axis=0), axis=1))))
    return float(100 * np.sqrt(np.mean(np.square(gaps))) / path) if gaps else None


def similarity_error_pct(ours: np.ndarray, truth: np.ndarray) -> float:
    """RMS distance of `ours` to `truth` after the best similarity (Umeyama), as % of truth's path."""
    scale, rotation, shift = similarity(ours, truth)
    error = np.sqrt(np.mean(np.sum((scale * ours @ rotation.T + shift - truth) ** 2, axis=1)))
    return float(100 * error / np.sum(np.linalg.norm(np.diff(truth, axis=0), axis=1)))


def mapped(database: Path, images: Path, variant: str) -> tuple[dict[str, np.ndarray], float]:
    """Camera centres by image name of the largest model, and the mapping's seconds."""
    overrides, mapper_overrides = VARIANTS[variant]
    options = sfm.incremental_options(PosesConfig(), seed=0)
    for name, value in overrides.items():
        setattr(options, name, value)
    for name, value in mapper_overrides.items():
        setattr(options.mapper, name, value)
    with tempfile.TemporaryDirectory() as work:
        copy = Path(work) / "database.db"
        shutil.copy(database, copy)
        (Path(work) / "out").mkdir()
        started = time.perf_counter()
        models = pycolmap.incremental_mapping(copy, images, Path(work) / "out", options)
        seconds = time.perf_counter() - started
    if not models:
        return {}, seconds
    model = max(models.values(), key=lambda r: r.num_reg_images())
    return {image.name: image.projection_center() for image in model.images.values()}, seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+",
                        help="Poses folders, each optionally =TRUTH (kitti:DIR, loop:MIN:START, pingpong:FRAMES).")
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks/mapping"))
    parser.add_argument("--variants", default=",".join(VARIANTS), help="Comma-separated, from: " + ", ".join(VARIANTS))
    parser.add_argument("--chunks", help="Only these chunks, comma-separated (e.g. 000,003).")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = args.out / "mapping.jsonl"
    print(f"# {cpu_name()}, {os.cpu_count()} cores", flush=True)
    for run in args.runs:
        path, _, spec = run.partition("=")
        walk_frames = int(spec.split(":")[1]) if spec.startswith("pingpong:") else None
        truth = None if walk_frames or not spec else spec
        folder = Path(path)
        times = keyframe_times(folder)
        for database in databases(folder):
            if args.chunks and database.parents[1].name not in args.chunks.split(","):
                continue
            reference = None
            for variant in args.variants.split(","):
                centres, seconds = mapped(database, folder / "keyframes", variant)
                names = sorted(centres)
                reference = reference or centres  # the first variant's cameras
                shared = [n for n in names if n in reference]
                row = {"database": str(database), "variant": variant, "registered": len(names),
                       "seconds": round(seconds, 1)}
                if len(shared) >= 3 and centres is not reference:
                    row["vs_first_variant_pct"] = round(similarity_error_pct(
                        np.array([centres[n] for n in shared]), np.array([reference[n] for n in shared])), 3)
                if walk_frames:
                    gap = pass_gap_pct(np.array([int(Path(n).stem) for n in names]),
                                       np.array([centres[n] for n in names]), walk_frames)
                    row["pass_gap_pct"] = None if gap is None else round(gap, 3)
                positions = truth_positions(truth, np.array([times[n] for n in names]))
                if positions is not None and len(names) >= 3:
                    row["vs_truth_pct"] = round(similarity_error_pct(np.array([centres[n] for n in names]),
                                                                     positions), 3)
                with results.open("a") as file:
                    file.write(json.dumps(row) + "\n")
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
