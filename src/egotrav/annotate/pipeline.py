"""`egotrav annotate`: footsteps -> prompts -> mask -> label for the selected frames, into a dataset folder.

Resumable: the dataset writer knows which samples are done (written or skipped with a reason), so the
same command started again after a kill finishes the rest. Skips are recorded, not fatal.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from egotrav.annotate.footsteps import footsteps_in_frame, load_inputs
from egotrav.annotate.prompt import load_segmenter, segment, walked_corridor
from egotrav.annotate.refine import apply_rule
from egotrav.annotate.semantic import load_semantic
from egotrav.config import Profile, dump_config
from egotrav.errors import InputError
from egotrav.io.dataset import DatasetWriter


def resolve_poses(poses: Path) -> tuple[Path, Path, float | None]:
    """trajectory.tum, camera.yaml and the measured camera height from an `egotrav poses` folder."""
    trajectory, calib, report = poses / "trajectory.tum", poses / "camera.yaml", poses / "poses.json"
    if not trajectory.is_file() or not calib.is_file():
        raise InputError(f"{poses} is not an `egotrav poses` folder (no trajectory.tum and camera.yaml)")
    height = json.loads(report.read_text()).get("camera_height_for_footsteps_m") if report.is_file() else None
    return trajectory, calib, height


def select_frames(how: str, frame_times: np.ndarray, keyframe_times: np.ndarray) -> set[int]:
    """Frame indices to label: `keyframes` (the trajectory's own, as in the paper), `all`, `every:N`, `list:FILE`."""
    if how == "keyframes":
        spacing = np.median(np.diff(frame_times)) if len(frame_times) > 1 else 1.0
        nearest = np.abs(frame_times[None, :] - keyframe_times[:, None]).argmin(axis=1)
        close = np.abs(frame_times[nearest] - keyframe_times) < spacing / 2
        return set(nearest[close].tolist())
    if how == "all":
        return set(range(len(frame_times)))
    kind, _, value = how.partition(":")
    if kind == "every" and value.isdigit() and int(value) > 0:
        return set(range(0, len(frame_times), int(value)))
    if kind == "list":
        path = Path(value)
        if not path.is_file():
            raise InputError(f"frame list {path} does not exist")
        try:
            return {int(line.split()[0]) for line in path.read_text().splitlines() if line.strip()}
        except ValueError:
            raise InputError(f"{path} must hold one frame index per line") from None
    raise InputError(f"--select must be keyframes, all, every:N or list:FILE, not {how!r}")


def run_annotate(frames: Path, out: Path, profile: Profile, trajectory: Path | None = None, calib: Path | None = None,
                 poses: Path | None = None, select: str = "keyframes", overlays: bool = False, **inputs) -> dict:
    started = time.perf_counter()
    footsteps = profile.footsteps
    if poses is not None:
        trajectory, calib, measured = resolve_poses(Path(poses))
        if footsteps.height is None and measured is not None:
            footsteps = footsteps.model_copy(update={"height": measured})
    if trajectory is None or calib is None:
        raise InputError("annotate needs --poses DIR, or --trajectory FILE with --calib FILE")
    profile = profile.model_copy(update={"footsteps": footsteps})
    source, track, camera, up = load_inputs(frames, trajectory, calib, footsteps, **inputs)
    chosen = select_frames(select, source.timestamps(), track.timestamps)
    segmenter = load_segmenter(profile.prompt)
    semantic = load_semantic(profile.refine.semantic_model, profile.refine.class_map)
    writer = DatasetWriter(out)
    dump_config(profile, Path(out) / "config.yaml")
    already = len(chosen & {int(i.split("_")[1]) for i in writer.done})
    counts: Counter = Counter()
    progress = Progress(TextColumn("annotate"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.speed} fps"),
                        TimeRemainingColumn(), transient=True)
    with progress:
        task = progress.add_task("annotate", total=len(chosen) - already)
        for frame in source:
            sample_id = f"frame_{frame.index:06d}"
            if frame.index not in chosen or sample_id in writer.done:
                continue
            record = {"source": str(frames), "frame": frame.index, "timestamp": frame.timestamp}
            reason = _label_frame(frame, sample_id, record, track, camera, profile, segmenter, semantic, writer,
                                  out, overlays)
            counts[reason or "written"] += 1
            progress.advance(task)
    return {"selected": len(chosen), "done_before": already, **dict(counts), "up": up,
            "seconds": round(time.perf_counter() - started, 2)}


def _label_frame(frame, sample_id, record, track, camera, profile, segmenter, semantic, writer, out,
                 overlays) -> str | None:
    """Label one frame into the dataset; returns the skip reason, or None when a sample was written."""
    if not track.covers(frame.timestamp):
        writer.skip(sample_id, "no pose", record)
        return "no pose"
    steps = footsteps_in_frame(track, camera, frame.index, frame.timestamp, profile.footsteps)
    record.update({"footsteps": np.round(steps.pixels, 2).tolist(), "prompts": np.round(steps.prompts, 2).tolist()})
    if len(steps.prompts) == 0:
        writer.skip(sample_id, "no footsteps in view", record)
        return "no footsteps in view"
    corridor = walked_corridor(frame.image.shape[:2], steps.pixels, steps.depths, camera.fx, profile.prompt.corridor_width_m)
    mask = segment(segmenter, frame.image, steps.prompts, profile.prompt, corridor)
    if mask is None:
        writer.skip(sample_id, "mask below the area threshold", record)
        return "mask below the area threshold"
    roles = semantic.roles(frame.image) if semantic is not None else None
    label = apply_rule(mask, steps.pixels, roles, profile.refine)
    record.update({"rule": label.rule, "models": {"prompt": profile.prompt.model,
                                                   "semantic": profile.refine.semantic_model}})
    writer.add(sample_id, frame.image, label.values, record)
    if overlays:
        from egotrav.io.dataset import write_png
        from egotrav.viz import draw_annotation

        (Path(out) / "overlays").mkdir(exist_ok=True)
        write_png(Path(out) / "overlays" / f"{sample_id}.png",
                  draw_annotation(frame.image, steps, mask, label.values, profile.footsteps.horizon))
    return None
