"""Pose quality and speed of `egotrav poses` at default flags on every bundled clip (prints numbers; asserts
nothing), and how its time grows with the number of keyframes.

- KITTI 06 (11 frames) and kitti_turn (51 frames, a 98-degree turn), calibration given, --height 1.65:
  ATE after a rigid alignment as a share of the path, and the scale error, against ground truth.
- The GoPro MAX walk, nothing given: IMU-scaled length against the GPS fit and the raw GPS track.
- The same walk re-encoded at 640x360 with no telemetry track, as a video and as an image folder, with
  --height set to the camera height the IMU run measured: length against the IMU run's.
- Seconds per keyframe for the first third, two thirds and all of the walk's frames (image folders at
  full size, --height): how the time grows toward an hour-long walk.
- Long walks (issue 20), each `egotrav poses` in a process of its own with chunks forced through a profile
  (`poses: {chunk_seconds: 20}` by default): the walk's 640x360 copy played forward and back 1x, 4x, 8x
  and 16x (--height 1.67), and the synthetic loop around a city block (egotrav.synthetic.CityBlockLoop,
  --height its exact camera height; its lens given as the walk's camera.yaml unless --loop-lens
  estimated, so that the row measures the mapping and not the lens estimate). For each: keyframes,
  seconds, seconds per keyframe by phase, CPU seconds per keyframe (the process tree's), peak memory (of
  the largest process, and of all its processes together), per-chunk trajectory and scale error against ground truth (the loop) or, for the ping-pong
  clips, the path against n times the 1x path and each chunk's pass gap (its passes' cameras at the same
  frame of the walk, which are in one place, apart by this % of a pass's path), the merged trajectory's
  end-to-end drift, and the wall time an hour of walking would take on 1, 4 and 16 machines from the
  measured chunk times. Each row is also written to OUT/long/<row>.json as soon as it is done.

    .venv/bin/python benchmarks/poses.py [--out out/benchmarks/poses] [--skip-growth]
    .venv/bin/python benchmarks/poses.py --long 1x,4x,8x,loop [--chunk-seconds 20] [--loop-minutes 10] \
        [--overlap-seconds 10] [--loop-start 0] [--loop-lens given|estimated]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from egotrav.config import PosesConfig
from egotrav.io.recording import Recording
from egotrav.io.trajectory import Trajectory, read_kitti, read_tum
from egotrav.io.video import VideoFrames, write_video
from egotrav.poses.pipeline import chunk_spans, run_poses
from mapping_options import pass_gap_pct, walk_frame
from memory import PeakMemory

DATA = Path(__file__).resolve().parents[1] / "data"
WALK = DATA / "gopro_max_walk" / "max-heromode.mp4"


def rigid_ate_and_scale(out: Path, folder: Path) -> dict:
    """ATE after a rigid alignment (as % of the path) and the scale error (%) against KITTI's ground truth."""
    return ate_and_scale(read_tum(out / "trajectory.tum"), read_kitti(folder / "poses.txt", folder / "times.txt"))


def ate_and_scale(ours: Trajectory, truth: Trajectory) -> dict:
    """ATE after a rigid alignment (as % of the path) and the scale error (%) of `ours` against `truth`, at
    ours' timestamps."""
    gt = truth.positions[np.searchsorted(truth.timestamps, ours.timestamps - 1e-6)]
    centred, centred_gt = ours.positions - ours.positions.mean(0), gt - gt.mean(0)
    u, d, vt = np.linalg.svd(centred_gt.T @ centred)
    sign = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    ate = np.sqrt(np.mean(np.sum((centred @ (u @ sign @ vt).T - centred_gt) ** 2, axis=1)))
    path = float(np.sum(np.linalg.norm(np.diff(gt, axis=0), axis=1)))
    scale = np.trace(np.diag(d) @ sign) / np.sum(centred**2)
    return {"ate_pct_of_path": round(100 * ate / path, 3), "scale_error_pct": round(100 * (1 / scale - 1), 2),
            "path_m": round(path, 1)}


def summary(report: dict) -> dict:
    return {"registered": f"{report['registered_keyframes']}/{report['total_keyframes']}",
            "mapper": report["mapper"], "failed_checks": report["failed_checks"],
            "seconds": round(report["seconds"], 1), "seconds_by_step": report["seconds_by_step"]}


def kitti(name: str, out: Path) -> dict:
    folder = DATA / name
    report = run_poses(Recording(path=folder / "image_0", times=folder / "times.txt"), out, PosesConfig(),
                       calib=folder / "calib.txt", height=1.65).to_json()
    return {**summary(report), **rigid_ate_and_scale(out, folder)}


def gopro(out: Path) -> tuple[dict, dict]:
    report = run_poses(Recording(path=WALK), out, PosesConfig()).to_json()
    lengths = report["path_length_m_by_source"]
    return report, {**summary(report), "length_m": round(report["path_length_m"], 2),
                    "imu_vs_gps_fit_pct": round(100 * (lengths["imu"] / lengths["gps"] - 1), 1),
                    "imu_vs_gps_track_pct": round(100 * (lengths["imu"] / report["gps_path_length_m"] - 1), 1),
                    "camera_height_m": round(report["camera_height_m"], 3)}


def no_telemetry(out: Path, imu_run: dict) -> dict:
    """The walk re-encoded at 640x360 without its telemetry, as a video and as an image folder."""
    video = VideoFrames(WALK)
    images = [cv2.resize(frame.image, (640, 360), interpolation=cv2.INTER_AREA) for frame in video]
    out.mkdir(parents=True, exist_ok=True)
    write_video(images, out / "walk_640x360.mp4", video.fps)
    (out / "frames").mkdir(exist_ok=True)
    for index, image in enumerate(images):
        cv2.imwrite(str(out / "frames" / f"{index:06d}.png"), image)
    results = {}
    for name, recording in (("video", Recording(path=out / "walk_640x360.mp4")),
                            ("image folder", Recording(path=out / "frames", fps=video.fps))):
        report = run_poses(recording, out / name.replace(" ", "_"), PosesConfig(),
                           height=imu_run["camera_height_m"]).to_json()
        results[name] = {**summary(report), "length_m": round(report["path_length_m"], 2),
                         "vs_imu_run_pct": round(100 * (report["path_length_m"] / imu_run["path_length_m"] - 1), 1)}
    return results


def growth(out: Path, height: float) -> list[dict]:
    """Seconds per keyframe for growing prefixes of the walk (full-size image folders, --height)."""
    video = VideoFrames(WALK)
    frames = out / "frames"
    frames.mkdir(parents=True, exist_ok=True)
    for frame in video:
        cv2.imwrite(str(frames / f"{frame.index:06d}.png"), frame.image)
    rows = []
    for share in (1 / 3, 2 / 3, 1.0):
        count = round(share * 315)
        prefix = out / f"first_{count}"
        (prefix / "images").mkdir(parents=True, exist_ok=True)
        for index in range(count):
            target = prefix / "images" / f"{index:06d}.png"
            if not target.exists():
                os.link(frames / f"{index:06d}.png", target)
        started = time.perf_counter()
        report = run_poses(Recording(path=prefix / "images", fps=video.fps), prefix / "poses", PosesConfig(),
                           height=height).to_json()
        seconds = time.perf_counter() - started
        rows.append({"frames": count, "keyframes": report["total_keyframes"], "seconds": round(seconds, 1),
                     "seconds_per_keyframe": round(seconds / report["total_keyframes"], 2),
                     "seconds_by_step": report["seconds_by_step"]})
    return rows


PINGPONG = {"1x": 1, "4x": 4, "8x": 8, "16x": 16}
MACHINES = (1, 4, 16)


def walk_frames() -> tuple[list[np.ndarray], float]:
    """The bundled walk at 640x360, as the issue's table re-encoded it (no telemetry track)."""
    video = VideoFrames(WALK)
    return [cv2.resize(frame.image, (640, 360), interpolation=cv2.INTER_AREA) for frame in video], video.fps


def pingpong(images: list[np.ndarray], fps: float, passes: int, path: Path) -> Path:
    """The walk played forward, back, forward ... `passes` times as one video."""
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_video((image for k in range(passes) for image in (images if k % 2 == 0 else images[::-1])), path, fps)
    return path


def poses_process(recording: Path, out: Path, flags: list[str]) -> tuple[dict, float, float, int, float | None,
                                                                          float | None]:
    """`egotrav poses` in a process of its own: its report, wall seconds, peak resident memory (MB) of its
    largest process, exit status (2 when a check failed: the report is still written), the peak of the
    whole process tree's proportional set size (MB, sampled every 0.2 s: the command maps each chunk in a
    child process, so the tree's sum is what the machine must hold) and the CPU seconds of the whole tree
    (user and system: steadier than wall seconds on a VM whose speed drifts, though not immune). A finished
    run's measurement (in out/measured.json) is read back instead of being run again."""
    measured = out / "measured.json"
    if measured.is_file() and (out / "poses.json").is_file():
        seconds, peak, code, *rest = json.loads(measured.read_text())
        tree, cpu = (rest + [None, None])[:2]
        return json.loads((out / "poses.json").read_text()), seconds, peak, code, tree, cpu
    command = [sys.executable, "-m", "egotrav.cli", "poses", str(recording), "--out", str(out), *flags]
    started = time.perf_counter()
    with open(out.parent / f"{out.name}.log", "w") as log:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
        with PeakMemory(process.pid, every_s=0.2, pss=True) as tree:
            _, status, usage = os.wait4(process.pid, 0)
    tree_peak = round(tree.peak / 2**20)
    seconds = time.perf_counter() - started
    code = os.waitstatus_to_exitcode(status)
    if not (out / "poses.json").is_file():
        raise SystemExit(f"poses failed on {recording} (exit {code}): see {out.parent / (out.name + '.log')}")
    cpu = usage.ru_utime + usage.ru_stime  # wait4's usage holds the children it waited for: every chunk's
    measured.write_text(json.dumps([seconds, usage.ru_maxrss / 1024, code, tree_peak, cpu]))
    return json.loads((out / "poses.json").read_text()), seconds, usage.ru_maxrss / 1024, code, tree_peak, cpu


def chunk_tracks(out: Path, report: dict) -> list[tuple[str, Trajectory]]:
    """Each chunk's own trajectory (the whole clip's when it is one chunk)."""
    folders = [c["folder"] for c in report.get("chunks", [])] or ["."]
    return [(folder, read_tum(out / folder / "trajectory.tum")) for folder in folders]


def hour_estimate(report: dict, duration: float, chunk_seconds: float, overlap: float) -> dict:
    """Wall seconds an hour of walking would take on 1, 4 and 16 machines, from this run's own times (in
    run_poses, without the process's start): keyframe selection runs once over the whole recording (its
    measured seconds per second of video), chunk 0 alone (it estimates the camera the others hold fixed),
    then the other chunks spread over the machines, each taking the measured mean chunk time per second of
    span; the merge scales with the number of chunks. A clip of one chunk gives its time per second as a
    chunk's, in chunks of `chunk_seconds`."""
    selection = report["seconds_by_step"].get("keyframes", 0.0)
    chunks = report.get("chunks") or [{"span_s": [0.0, duration], "seconds": report["seconds"] - selection}]
    per_span_second = np.mean([c["seconds"] / max(c["span_s"][1] - c["span_s"][0], 1e-9) for c in chunks])
    chunk_time = per_span_second * chunk_seconds
    count = len(chunk_spans(np.array([0.0, 3600.0]), chunk_seconds, overlap))
    merge = max(report["seconds"] - selection - sum(c["seconds"] for c in chunks), 0.0) / len(chunks) * count
    return {f"{m} machine{'s' if m > 1 else ''}": round(selection / duration * 3600 + merge
                                                        + chunk_time * (1 + math.ceil((count - 1) / m)))
            for m in MACHINES}


def long_row(recording: Path, out: Path, flags: list[str], duration: float,
             chunk_seconds: float, overlap: float) -> tuple[dict, dict, Trajectory]:
    report, seconds, peak, code, tree, cpu = poses_process(recording, out, flags)
    keyframes = report["total_keyframes"]
    merged = read_tum(out / "trajectory.tum")
    row = {"keyframes": keyframes, "registered": report["registered_keyframes"],
           "chunks": len(report.get("chunks", [])) or 1,
           "seconds": round(seconds, 1), "seconds_per_keyframe": round(seconds / keyframes, 3),
           "cpu_seconds_per_keyframe": None if cpu is None else round(cpu / keyframes, 3),
           "seconds_per_keyframe_by_phase": {step: round(value / keyframes, 3)
                                             for step, value in report["seconds_by_step"].items()},
           "peak_memory_mb": round(peak), "peak_memory_all_processes_mb": tree, "path_m": round(report["path_length_m"], 2), "exit_status": code,
           "failed_checks": report["failed_checks"], "process_start_and_exit_s": round(seconds - report["seconds"], 1),
           "hour_of_walking_wall_s": hour_estimate(report, duration, chunk_seconds, overlap)}
    if report.get("junctions"):
        row["worst_junction_residual_pct"] = round(100 * max(j["residual_fraction"] for j in report["junctions"]), 3)
        row["worst_junction_scale_ratio_off_pct"] = round(100 * max(abs(j["scale_ratio"] - 1)
                                                                    for j in report["junctions"]), 2)
    return row, report, merged


def chunk_pass_gaps(out: Path, report: dict, fps: float, frames: int) -> dict:
    """Each chunk's own error where the clip is its truth: the distance between its passes' cameras at the
    same frame of the walk, % of a pass's path (see mapping_options.pass_gap_pct; None for a chunk of one
    pass)."""
    gaps = {}
    for folder, track in chunk_tracks(out, report):
        gap = pass_gap_pct(np.round(track.timestamps * fps).astype(int), track.positions, frames)
        gaps[folder] = None if gap is None else round(gap, 3)
    return gaps


def pingpong_drift(merged: Trajectory, fps: float, frames: int) -> float:
    """Metres between the last keyframe and the first pass's keyframe showing the same frame of the walk
    (the same place): what the chained chunks drifted over the clip."""
    index = np.round(merged.timestamps * fps).astype(int)
    source = walk_frame(index, frames)
    first = np.nonzero(index < frames)[0]
    match = first[np.argmin(np.abs(source[first] - source[-1]))]
    return float(np.linalg.norm(merged.positions[-1] - merged.positions[match]))


def long_walks(rows: list[str], out: Path, chunk_seconds: float, loop_minutes: float, loop_start: float = 0.0,
               loop_lens: str = "given", overlap: float | None = None) -> dict:
    """The issue-20 rows, each written to out/<row>.json when done."""
    out.mkdir(parents=True, exist_ok=True)
    overlap = PosesConfig().chunk_overlap_seconds if overlap is None else overlap
    tag = f"c{chunk_seconds:g}o{overlap:g}"
    profile = out / f"chunk{tag}.yaml"
    profile.write_text(f"name: chunk{tag}\nposes:\n  chunk_seconds: {chunk_seconds}\n"
                       f"  chunk_overlap_seconds: {overlap}\n")
    results, images = {}, None
    for name in rows:
        target = out / f"{name}.json"
        if name in PINGPONG:
            if images is None:
                images, fps = walk_frames()
            passes = PINGPONG[name]
            clip = pingpong(images, fps, passes, out / "clips" / f"walk_640x360_{name}.mp4")
            row, report, merged = long_row(clip, out / f"{name}_{tag}",
                                           ["--height", "1.67", "--profile", str(profile)],
                                           passes * len(images) / fps, chunk_seconds, overlap)
            row["per_chunk_pass_gap_pct"] = chunk_pass_gaps(out / f"{name}_{tag}", report, fps, len(images))
            saved = out / "1x.json"
            one = results.get("1x") or (json.loads(saved.read_text()) if saved.is_file() else None)
            if one is not None:
                row["path_vs_n_times_1x_pct"] = round(100 * (row["path_m"] / (passes * one["path_m"]) - 1), 2)
            if passes > 1:
                drift = pingpong_drift(merged, fps, len(images))
                row.update(drift_entries(drift, row["path_m"]))
        elif name == "loop":
            from egotrav.synthetic import CityBlockLoop

            walk = CityBlockLoop(duration=60 * loop_minutes, start=loop_start)
            piece = f"loop_{loop_minutes:g}min" + (f"_from_{loop_start:g}s" if loop_start else "")
            folder = out / piece
            lens = ["--calib", str(folder / "camera.yaml")] if loop_lens == "given" else []
            piece += "_lens_estimated" if loop_lens == "estimated" else ""
            if not (folder / "walk.mp4").is_file():
                started = time.perf_counter()
                walk.write(folder, video=True)
                render = time.perf_counter() - started
            else:
                render = None
            row, report, merged = long_row(folder / "walk.mp4", out / f"{piece}_{tag}",
                                           ["--height", f"{walk.camera_height}", "--profile", str(profile), *lens],
                                           walk.duration, chunk_seconds, overlap)
            row["render_seconds_per_frame"] = None if render is None else round(render / len(walk.frame_times), 4)
            row["per_chunk_vs_truth"] = {}
            # The video's clock starts at 0, the walk's at its start.
            for folder_name, track in chunk_tracks(out / f"{piece}_{tag}", report):
                truth = Trajectory(track.timestamps, walk.poses(track.timestamps + walk.start))
                row["per_chunk_vs_truth"][folder_name] = ate_and_scale(track, truth)
            errors = [v["ate_pct_of_path"] for v in row["per_chunk_vs_truth"].values()]
            scales = [abs(v["scale_error_pct"]) for v in row["per_chunk_vs_truth"].values()]
            row["worst_chunk_ate_pct_of_path"], row["worst_chunk_scale_error_pct"] = max(errors), max(scales)
            # End-to-end: the merged trajectory aligned rigidly on its first chunk's keyframes, its error at the end.
            first = merged.timestamps <= merged.timestamps[0] + chunk_seconds / 2
            truth = walk.poses(merged.timestamps + walk.start)[:, :3, 3]
            row["truth_path_m"] = round(float(np.sum(np.linalg.norm(np.diff(truth, axis=0), axis=1))), 2)
            aligned = rigid_fit(merged.positions[first], truth[first])
            drift = float(np.linalg.norm(aligned(merged.positions[-1:])[0] - truth[-1]))
            row.update(drift_entries(drift, row["path_m"]))
        else:
            raise SystemExit(f"unknown row {name!r}: choose from {', '.join([*PINGPONG, 'loop'])}")
        results[name] = row
        target.write_text(json.dumps(row, indent=2) + "\n")
        print(name, json.dumps(row), flush=True)
    return results


def drift_entries(drift: float, path: float) -> dict:
    return {"end_to_end_drift_m": round(drift, 3), "end_to_end_drift_pct_of_path": round(100 * drift / path, 2)}


def rigid_fit(source: np.ndarray, target: np.ndarray):
    """The rotation and shift taking `source` points onto `target` (least squares), as a function of points."""
    mean_s, mean_t = source.mean(0), target.mean(0)
    u, _, vt = np.linalg.svd((target - mean_t).T @ (source - mean_s))
    rotation = u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt
    return lambda points: (points - mean_s) @ rotation.T + mean_t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/benchmarks/poses"))
    parser.add_argument("--skip-growth", action="store_true", help="Leave out the keyframe-count runs.")
    parser.add_argument("--long", help="Only these long-walk rows, comma-separated: 1x, 4x, 8x, 16x, loop "
                        "(the others are then skipped); 'all' for every one.")
    parser.add_argument("--quick", action="store_true", help="Only the long-walk rows 1x and 4x.")
    parser.add_argument("--chunk-seconds", type=float, default=20.0, help="poses.chunk_seconds forced by a profile.")
    parser.add_argument("--overlap-seconds", type=float, help="poses.chunk_overlap_seconds forced by the "
                        "profile (default: the config's).")
    parser.add_argument("--loop-minutes", type=float, default=10.0, help="Length of the synthetic loop.")
    parser.add_argument("--loop-start", type=float, default=0.0, help="Seconds into the loop its piece starts "
                        "(70: the first corner comes 16 s in).")
    parser.add_argument("--loop-lens", choices=["given", "estimated"], default="given",
                        help="The loop's lens: its camera.yaml given with --calib, or estimated by COLMAP.")
    args = parser.parse_args()
    results = {"machine": f"{platform.machine()}, {os.cpu_count()} cores"}
    if args.quick or args.long:
        rows = ["1x", "4x"] if args.quick else [*PINGPONG, "loop"] if args.long == "all" else args.long.split(",")
        results["long walks"] = long_walks(rows, args.out / "long", args.chunk_seconds, args.loop_minutes,
                                           args.loop_start, args.loop_lens, args.overlap_seconds)
        print(json.dumps(results, indent=2))
        return
    results["kitti06"] = kitti("kitti06", args.out / "kitti06")
    results["kitti_turn"] = kitti("kitti_turn", args.out / "kitti_turn")
    imu_run, results["gopro_max_walk"] = gopro(args.out / "gopro")
    results["walk without telemetry"] = no_telemetry(args.out / "no_telemetry", imu_run)
    if not args.skip_growth:
        results["growth"] = growth(args.out / "growth", imu_run["camera_height_m"])
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
