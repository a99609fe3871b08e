"""`egotrav poses`: a metric, gravity-aligned keyframe trajectory and a camera model from a raw recording.

Keyframes -> COLMAP -> up (from --up, the recording's gravity, or the camera track) -> the ground plane
within a few degrees of that up -> every available metric scale side by side -> the chosen one -> files,
and self-checks (poses.json's `checks`) that say when the result should not be trusted.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egotrav.camera import CameraModel, check_image_size
from egotrav.config import PosesConfig, dump_config
from egotrav.errors import InputError
from egotrav.files import write_json
from egotrav.geometry import fit_ground_plane, gps_to_local, make_pose, rotation_between
from egotrav.io.calibration import Calibration, read_calibration, write_orbslam3
from egotrav.io.gopro import GpsTrack, gravity_of, image_axes_telemetry
from egotrav.io.imu import ImuSamples, gravity_from_accelerometer
from egotrav.io.points import write_ply
from egotrav.io.poses_report import REPORT, Check, PosesReport, evaluate_checks, failed_sentence
from egotrav.io.recording import Recording
from egotrav.io.rosbag import IMAGE_TYPES, header_frame, is_bag, read_bag_imu, static_transform
from egotrav.io.trajectory import Trajectory, read_tum, up_from_gravity, write_tum
from egotrav.logs import Progress
from egotrav.poses.keyframes import keyframe_rate, select_keyframes
from egotrav.poses.scale import (
    camera_from_imu,
    height_excursion,
    height_spread,
    rotation_residual_deg,
    scale_from_gps,
    scale_from_height,
    scale_from_imu,
    similarity,
    track_slope_deg,
    track_up,
    turn_pairs,
)
from egotrav.poses.sfm import reconstruct
from egotrav.processes import in_own_process

SCALE_SOURCES = ("auto", "height", "imu", "gps")
BACKENDS = ("local", "ray")


@dataclass(frozen=True)
class Motion:
    """A recording's inertial data in the camera's axes: what gives gravity and metric scale."""

    imu: ImuSamples
    gravity_t: np.ndarray
    gravity: np.ndarray  # unit vectors pointing down, camera axes
    source: str  # where gravity comes from, in words
    gps: GpsTrack | None = None
    rotation_residual_deg: float | None = None  # what the gyroscope leaves unexplained of the video's turning


@dataclass(frozen=True)
class Clip:
    """What every chunk of a recording is mapped with, read once from the whole recording."""

    recording: Recording
    width: int
    height: int
    fps: float
    camera: CameraModel | None  # from --calib, held fixed; None: estimated
    gopro: Motion | None
    imu_unused: str | None  # why a telemetry track is not used
    up: np.ndarray | None  # --up
    camera_height: float | None  # --height
    scale: str


def run_poses(
    recording: Recording,
    out: Path,
    config: PosesConfig,
    *,
    calib: Path | None = None,
    calib_format: str | None = None,
    camera_index: int = 0,
    height: float | None = None,
    scale: str = "auto",
    up: np.ndarray | None = None,
    backend: str = "local",
    ray_address: str | None = None,
) -> PosesReport:
    """Poses of `recording` into `out`; returns the report also written as poses.json (with its checks).

    Keyframes are chosen once for the whole recording; one no longer than `chunk_seconds` is mapped as one
    clip, a longer one in overlapping chunks (see map_chunks), in this process or (`backend` "ray") as Ray
    tasks on a local Ray or the cluster at `ray_address`."""
    started = time.perf_counter()
    if backend not in BACKENDS:
        raise InputError(f"--backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    if scale not in SCALE_SOURCES:
        raise InputError(f"--scale must be one of {', '.join(SCALE_SOURCES)}, not {scale!r}")
    if height is not None and not (math.isfinite(height) and height > 0):
        raise InputError(f"--height must be the camera's height above the ground in metres, above 0 (got {height})")
    if recording.imu_topic is not None and not is_bag(recording.path):
        raise InputError(f"--imu-topic reads a ROS bag's IMU, but {recording.path} is not a bag")
    frames = recording.frames()
    camera = None
    if calib is not None:
        camera = check_image_size(
            read_calibration(calib, calib_format, camera_index).camera, frames.width, frames.height, str(calib)
        )
    frame_times = frames.timestamps()
    if len(frame_times) < config.min_model_size:
        raise InputError(
            f"{recording.path} has {len(frame_times)} frame(s); a reconstruction needs at least "
            f"{config.min_model_size} (min_model_size) seen from different places"
        )
    rate = keyframe_rate(frame_times, config.keyframes_per_second, config.min_keyframes)
    gopro, imu_unused = _gopro_motion(frames)
    # Refuse before any work when no scale source can come out of it.
    possible = {
        "height": height is not None,
        "imu": gopro is not None or recording.imu_topic is not None,
        "gps": gopro is not None and gopro.gps is not None and gopro.gps.fix >= 2,
    }
    _choose(scale, {source: 1.0 for source, available in possible.items() if available})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with Progress("poses") as progress:
        progress.phase("keyframes", len(frame_times))
        keyframes = select_keyframes(frames, out / "keyframes", rate, config.min_parallax_px, progress)
    fps = getattr(frames, "fps", None) or 1.0 / float(np.median(np.diff(frame_times)))
    clip = Clip(recording, frames.width, frames.height, fps, camera, gopro, imu_unused, up, height, scale)
    spans = chunk_spans(frame_times, config.chunk_seconds, config.chunk_overlap_seconds)
    if len(spans) == 1:
        return map_clip(clip, keyframes, rate, out / "keyframes", out, config, progress.seconds, started)
    return map_chunks(clip, keyframes, rate, spans, out, config, progress.seconds, started, backend, ray_address)


def chunk_spans(times: np.ndarray, chunk_seconds: float, overlap_seconds: float) -> list[tuple[float, float]]:
    """The time spans of a recording's chunks: `chunk_seconds` long, each starting `chunk_seconds -
    overlap_seconds` after the one before; the last one runs to the end and is at least a chunk long (it then
    overlaps the one before by more) and at most a chunk plus half a step. No short chunk is mapped: the 4x
    walk's 12 s tail of 20 s chunks failed every incremental mapping, and the 8x walk's 14 s tail (20 s chunks
    overlapping 6 s) was mapped 17 % long, its checks passing, and only its junction refused it. A recording
    up to half a step longer than a chunk is one span."""
    start, end = float(times[0]), float(times[-1])
    step = chunk_seconds - overlap_seconds
    count = max(1, math.floor((end - start - overlap_seconds) / step + 0.5))
    if count == 1:
        return [(start, end)]
    return [(start + k * step, start + k * step + chunk_seconds) for k in range(count - 1)] + [
        (min(start + (count - 1) * step, end - chunk_seconds), end)
    ]


def map_clip(
    clip: Clip,
    keyframes: list,
    rate: float,
    images: Path,
    out: Path,
    config: PosesConfig,
    seconds_before: dict,
    started: float,
    stage: str = "poses",
    earlier: Path | None = None,
) -> PosesReport:
    """One clip's (or chunk's) keyframes in `images` -> COLMAP -> up -> ground -> scale -> files and checks in
    `out`; returns the report written as out/poses.json. `earlier`: the COLMAP database of the chunk before,
    finished, whose features and matched pairs are copied (see sfm.reconstruct)."""
    out.mkdir(parents=True, exist_ok=True)
    sfm, track, keyframes, seconds = _reconstructed(clip, keyframes, rate, images, out, config, stage, earlier)
    motion = _with_rotation_check(clip.gopro, track) if clip.gopro is not None else _bag_motion(clip.recording, track)
    gravity, up_vector, plane = _levelled(clip, sfm, track, motion, config)
    metric = _metric(clip, sfm, track, motion, up_vector, plane)
    write_tum(out / "trajectory.tum", metric.trajectory)
    write_orbslam3(out / "camera.yaml", Calibration(sfm.camera), fps=clip.fps)
    write_ply(out / "points.ply", metric.points, sfm.colors)
    checks = evaluate_checks(_measured(clip, sfm, track, motion, gravity, plane, metric, keyframes, config), config)
    report = {
        "recording": clip.recording.clock().model_dump(mode="json", exclude_defaults=True),
        **gravity,
        **_clip_numbers(clip, sfm, motion, plane, metric, rate, config),
        "checks": checks,
        "seconds": time.perf_counter() - started,
        "seconds_by_step": {step: round(value, 2) for step, value in {**seconds_before, **seconds}.items()},
    }
    if sfm.registered < sfm.total:
        report["warning"] = (
            f"only {sfm.registered} of {sfm.total} keyframes registered: the largest model is kept "
            "and the trajectory covers its part of the clip"
        )
    written = _write_report(report, out, config)
    from egotrav.viz import plot_trajectory

    gps = None if motion is None else motion.gps
    plot_trajectory(metric.trajectory, _gps_in_world(gps, metric.trajectory), out / "trajectory.png")
    return written


def _reconstructed(
    clip: Clip,
    keyframes: list,
    rate: float,
    images: Path,
    out: Path,
    config: PosesConfig,
    stage: str,
    earlier: Path | None,
):
    """COLMAP's reconstruction of the keyframes (chosen again, denser, when the first attempt is not
    acceptable), its camera track, the keyframes it ended with, and the seconds of each step."""

    def as_trajectory(result) -> Trajectory:
        stamp = {k.name: k.timestamp for k in keyframes}
        return Trajectory(np.array([stamp[name] for name in result.names]), result.world_from_camera, source="COLMAP")

    def badness(result) -> float:
        """How far a reconstruction is from acceptable, in units of its checks' limits (at most 1: fine)."""
        return _badness(result, as_trajectory(result), clip.up, clip.gopro, keyframes, config)

    def denser() -> tuple[Path, list[str]]:
        """The clip's keyframes chosen again at retry_keyframe_factor times the rate, between its first and
        last keyframe: what the mapping then goes on with."""
        nonlocal keyframes
        span = _Span(clip.recording.frames(), keyframes[0].timestamp, keyframes[-1].timestamp)
        keyframes = select_keyframes(
            span, out / "keyframes_denser", rate * config.retry_keyframe_factor, config.min_parallax_px
        )
        return out / "keyframes_denser", [k.name for k in keyframes]

    retry = config.retry_keyframe_factor > 1 and rate < clip.fps * (1 - 1e-6)  # not every frame a keyframe yet
    with Progress(stage) as progress:
        sfm = reconstruct(
            images,
            [k.name for k in keyframes],
            out / "colmap",
            config,
            clip.width,
            clip.height,
            clip.camera,
            badness,
            progress,
            denser if retry else None,
            earlier,
        )
    return sfm, as_trajectory(sfm), keyframes, progress.seconds


def _levelled(clip: Clip, sfm, track: Trajectory, motion: Motion | None, config: PosesConfig):
    """Up (the given one, gravity's, or the camera track's refined by the ground), and the ground plane within
    max_ground_tilt_deg of it: (poses.json's gravity entries, up, plane)."""
    cameras = track.positions
    gravity: dict = {"gravity_spread_deg": None}
    if clip.up is not None:
        up_vector, gravity["gravity_source"] = np.asarray(clip.up, float) / np.linalg.norm(clip.up), "--up"
    elif motion is not None:
        up_vector, gravity["gravity_spread_deg"] = up_from_gravity(track, motion.gravity_t, motion.gravity)
        gravity["gravity_source"] = motion.source
    else:
        up_vector = track_up(track.timestamps, track.poses, config.track_up_prior_weight, config.track_up_span_s)
        gravity["gravity_source"] = "the camera track (level motion, the images' up), refined by the ground plane"
    try:
        plane = fit_ground_plane(
            sfm.points[sfm.ground_candidate],
            cameras,
            up_vector,
            config.ground_inlier_fraction,
            config.max_ground_tilt_deg,
        )
    except InputError as error:
        raise InputError(
            f"{error} within {config.max_ground_tilt_deg} degrees of the up direction ({gravity['gravity_source']})"
        ) from None
    gravity["gravity_vs_ground_deg"] = float(np.degrees(np.arccos(np.clip(plane.normal @ up_vector, -1, 1))))
    if clip.up is None and motion is None:
        up_vector = plane.normal  # the track gave the direction; the ground's many points make it precise
    return gravity, up_vector, plane


@dataclass(frozen=True)
class _Metric:
    """A reconstruction in a z-up metric world whose origin is the ground under the first keyframe."""

    estimates: dict[str, float]  # metres per COLMAP unit, by scale source
    chosen: str  # the scale source used
    heights: np.ndarray  # each camera's height above the ground, COLMAP units
    camera_height: float  # metres, median
    trajectory: Trajectory
    points: np.ndarray

    @property
    def factor(self) -> float:
        return self.estimates[self.chosen]

    @property
    def path_length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.trajectory.positions, axis=0), axis=1)))


def _metric(clip: Clip, sfm, track: Trajectory, motion: Motion | None, up_vector: np.ndarray, plane) -> _Metric:
    """Every available metric scale side by side, and the reconstruction levelled and scaled by the chosen one."""
    cameras = track.positions
    to_up = rotation_between(up_vector, [0.0, 0.0, 1.0])
    origin = to_up @ cameras[0] - np.array([0.0, 0.0, plane.height(cameras[:1])[0]])
    rotations = np.einsum("ij,njk->nik", to_up, track.poses[:, :3, :3])
    positions = cameras @ to_up.T - origin
    estimates = {}
    if clip.camera_height is not None:
        estimates["height"] = scale_from_height(clip.camera_height, plane, cameras)
    if motion is not None:
        estimates["imu"] = scale_from_imu(track.timestamps, make_pose(rotations, positions), motion.imu).scale
        if motion.gps is not None and motion.gps.fix >= 2:
            gps = motion.gps
            estimates["gps"] = scale_from_gps(track.timestamps, positions, gps.t, gps.lat, gps.lon)
    chosen = _choose(clip.scale, estimates)
    factor = estimates[chosen]
    heights = plane.height(cameras)
    trajectory = Trajectory(
        track.timestamps, make_pose(rotations, factor * positions), np.array([0.0, 0.0, 1.0]), "egotrav poses"
    )
    return _Metric(
        estimates,
        chosen,
        heights,
        factor * float(np.median(heights)),
        trajectory,
        factor * (sfm.points @ to_up.T - origin),
    )


def _footsteps_height(clip: Clip, metric: _Metric) -> float:
    """The camera height footsteps use: the given one when it set the scale, else the measured one."""
    given = clip.camera_height
    return given if metric.chosen == "height" and given is not None else metric.camera_height


def _measured(
    clip: Clip,
    sfm,
    track: Trajectory,
    motion: Motion | None,
    gravity: dict,
    plane,
    metric: _Metric,
    keyframes: list,
    config: PosesConfig,
) -> dict:
    """The numbers the self-checks judge (see evaluate_checks)."""
    values = list(metric.estimates.values())
    return {
        "registered_fraction": sfm.registered / sfm.total,
        "reprojection_error": sfm.reprojection_error,
        "gravity_spread": gravity["gravity_spread_deg"],
        "ground_vs_up": gravity["gravity_vs_ground_deg"],
        "camera_height": _footsteps_height(clip, metric),
        "scale_sources": max(values) / min(values) - 1 if len(values) > 1 else None,
        "track_level": track_slope_deg(track.positions, metric.heights),
        "ground_support": plane.inliers / max(1, int(sfm.ground_candidate.sum())),
        "step_consistency": _step_consistency(sfm.names, track.positions, keyframes),
        "height_along_track": height_spread(
            track.positions, sfm.points[sfm.ground_candidate], plane, config.height_windows
        ),
        "height_excursion": height_excursion(track.timestamps, metric.heights, config.height_excursion_window_s),
        "camera_estimate": None if sfm.refinement is None else sfm.refinement.focal_change,
        "refinement_gain": None if sfm.refinement is None else sfm.refinement.error_gain,
        "imu_vs_video": None if motion is None else motion.rotation_residual_deg,
    }


def _clip_numbers(
    clip: Clip, sfm, motion: Motion | None, plane, metric: _Metric, rate: float, config: PosesConfig
) -> dict:
    """poses.json's entries for scale, height, path, mapping and camera of one mapped clip."""
    values, factor, path_length = list(metric.estimates.values()), metric.factor, metric.path_length
    refined = (
        {}
        if sfm.refinement is None
        else {"focal_change": sfm.refinement.focal_change, "refinement_gain": sfm.refinement.error_gain}
    )
    return {
        "scale_source": metric.chosen,
        "scale_m_per_unit": factor,
        "scale_estimates_m_per_unit": metric.estimates,
        "path_length_m_by_source": {name: path_length * value / factor for name, value in metric.estimates.items()},
        "scale_sources_consistent": bool(max(values) / min(values) - 1 <= config.scale_tolerance),
        "camera_height_m": metric.camera_height,
        "camera_height_given_m": clip.camera_height,
        "camera_height_for_footsteps_m": _footsteps_height(clip, metric),
        "path_length_m": path_length,
        "gps_path_length_m": _gps_length(None if motion is None else motion.gps, metric.trajectory.timestamps),
        "reprojection_error_px": sfm.reprojection_error,
        "mapper": sfm.mapper,
        "mapper_reason": sfm.mapper_reason,
        "mapping_attempts": sfm.attempts,
        "matched_pairs_copied": sfm.copied_pairs,
        "keyframe_retry": None
        if sfm.keyframe_retry is None
        else {"reason": sfm.keyframe_retry, "keyframes_per_second": rate * config.retry_keyframe_factor},
        "keyframes_per_second": rate,
        "registered_keyframes": sfm.registered,
        "total_keyframes": sfm.total,
        "imu": "unused: " + clip.imu_unused if clip.imu_unused else ("none" if motion is None else motion.source),
        "camera": {
            "model": sfm.camera.model,
            "fx": sfm.camera.fx,
            "fy": sfm.camera.fy,
            "cx": sfm.camera.cx,
            "cy": sfm.camera.cy,
            "distortion": list(sfm.camera.distortion),
            "estimated": clip.camera is None,
            **refined,
        },
        "points": int(len(metric.points)),
        "ground_inliers": plane.inliers,
        "ground_candidates": int(sfm.ground_candidate.sum()),
    }


def _write_report(report: dict, out: Path, config: PosesConfig) -> PosesReport:
    """poses.json (with the sentence naming the failed checks) and the config beside it."""
    report["failed_checks"] = failed_sentence(
        report["checks"], out, "results written; footsteps and annotate refuse them unless given --accept-failed-checks"
    )
    written = PosesReport.model_validate(report)
    written.write(out)
    dump_config(config, out / "poses.config.yaml")
    return written


def map_chunks(
    clip: Clip,
    keyframes: list,
    rate: float,
    spans: list[tuple[float, float]],
    out: Path,
    config: PosesConfig,
    seconds_before: dict,
    started: float,
    backend: str = "local",
    ray_address: str | None = None,
) -> PosesReport:
    """A long recording chunk by chunk: each span's keyframes mapped on their own into chunks/NNN/ (a poses
    folder of its own: COLMAP database, scale sources, checks), so memory is that of one chunk; then one
    trajectory.tum with each chunk chained onto the one before by the similarity (Umeyama) fitted on the
    keyframes both registered, each keyframe taken from the chunk whose share of the recording holds it (the
    overlaps split in the middle). poses.json lists the chunks, their checks and each junction's residual.
    `backend` "ray" maps the chunks as Ray tasks (see _ray_chunks)."""
    reports = _mapped_chunks(clip, keyframes, rate, spans, out, config, backend, ray_address)
    tracks = [read_tum(out / _chunk_folder(index) / "trajectory.tum") for index in range(len(spans))]
    chain, junctions = chain_chunks(tracks)
    merged = _merged(tracks, chain, spans, out)
    seconds = dict(seconds_before)
    for r in reports:
        for step, value in r.seconds_by_step.items():
            seconds[step] = seconds.get(step, 0.0) + value
    sources = sorted({r.scale_source for r in reports})
    heights = [r.camera_height_m for r in reports]
    chosen = sources[0] if len(sources) == 1 else "+".join(sources)
    report = {
        "recording": reports[0].recording,
        "chunk_seconds": config.chunk_seconds,
        "chunk_overlap_seconds": config.chunk_overlap_seconds,
        "chunks": [_chunk_entry(index, span, r) for index, (span, r) in enumerate(zip(spans, reports, strict=True))],
        "junctions": junctions,
        "scale_source": chosen,
        "camera_height_m": float(np.median(heights)),
        "camera_height_given_m": clip.camera_height,
        "camera_height_for_footsteps_m": clip.camera_height if chosen == "height" else float(np.median(heights)),
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(merged.positions, axis=0), axis=1))),
        "path_length_m_by_source": {},
        "gravity_source": reports[0].gravity_source,
        "reprojection_error_px": max(r.reprojection_error_px for r in reports if r.reprojection_error_px is not None),
        "mapper": "+".join(sorted({r.mapper for r in reports})),
        "keyframes_per_second": rate,
        "registered_keyframes": len(merged.timestamps),
        "total_keyframes": len(keyframes),
        "imu": reports[0].imu,
        "camera_source": "--calib" if clip.camera is not None else "estimated in chunk 000, held fixed in the others",
        "checks": _chunks_checks(reports, junctions, chain, config),
        "seconds": time.perf_counter() - started,
        "seconds_by_step": {step: round(value, 2) for step, value in seconds.items()},
    }
    written = _write_report(report, out, config)
    from egotrav.viz import plot_trajectory

    gps = None if clip.gopro is None else clip.gopro.gps
    plot_trajectory(merged, _gps_in_world(gps, merged), out / "trajectory.png")
    return written


def _mapped_chunks(
    clip: Clip,
    keyframes: list,
    rate: float,
    spans: list[tuple[float, float]],
    out: Path,
    config: PosesConfig,
    backend: str,
    ray_address: str | None,
) -> list[PosesReport]:
    """Each span's report, mapped in this process or as Ray tasks; without a calibration the lens is estimated
    on the first chunk, then held fixed (estimated in each, three 6 s chunks of the bundled walk's copy gave
    focal lengths of 284, 287 and 300 px; the whole clip: 287)."""
    chunk_keyframes = [[k for k in keyframes if start <= k.timestamp <= end] for start, end in spans]

    def job(index: int, chunk_clip: Clip) -> ChunkJob:
        return chunk_clip, chunk_keyframes[index], rate, out, index, len(spans), config

    reports, first = [], 0
    if clip.camera is None:
        reports.append(_chunk_apart(0, job(0, clip)))
        clip = dataclasses.replace(clip, camera=read_calibration(out / _chunk_folder(0) / "camera.yaml").camera)
        first = 1
    indices = range(first, len(spans))
    if backend == "ray":
        return reports + _ray_chunks([job(index, clip) for index in indices], ray_address)
    return reports + [_chunk_apart(index, job(index, clip)) for index in indices]


def _chunk_apart(index: int, job: ChunkJob) -> PosesReport:
    """map_chunk in a process of its own (see egotrav.processes: COLMAP keeps memory a process gave it)."""
    return in_own_process(
        f"mapping chunk {index:03d}", map_chunk, *job, hint="a shorter poses.chunk_seconds needs less memory"
    )


def _merged(tracks: list[Trajectory], chain: list, spans: list[tuple[float, float]], out: Path) -> Trajectory:
    """The chunks' trajectories chained into one (each keyframe from one chunk: the overlaps split in the
    middle), written with the chunks' points in its world and the first chunk's camera."""
    bounds = [-math.inf] + [(spans[k][0] + spans[k - 1][1]) / 2 for k in range(1, len(spans))] + [math.inf]
    parts = []
    for track, (scale, rotation, shift), low, high in zip(tracks, chain, bounds[:-1], bounds[1:], strict=True):
        own = (track.timestamps >= low) & (track.timestamps < high)
        poses = track.poses[own].copy()
        poses[:, :3, :3] = rotation @ poses[:, :3, :3]
        poses[:, :3, 3] = scale * poses[:, :3, 3] @ rotation.T + shift
        parts.append((track.timestamps[own], poses))
    merged = Trajectory(
        np.concatenate([t for t, _ in parts]),
        np.concatenate([p for _, p in parts]),
        np.array([0.0, 0.0, 1.0]),
        "egotrav poses (chunks)",
    )
    write_tum(out / "trajectory.tum", merged)
    # The chunks' points (write_ply's own ASCII rows under its 10 header lines) in the merged world, to look at.
    clouds = [
        np.loadtxt(out / _chunk_folder(index) / "points.ply", skiprows=10, ndmin=2).reshape(-1, 6)
        for index in range(len(spans))
    ]
    write_ply(
        out / "points.ply",
        np.concatenate([s * c[:, :3] @ r.T + t for c, (s, r, t) in zip(clouds, chain, strict=True)]),
        np.concatenate([c[:, 3:] for c in clouds]).astype(np.uint8),
    )
    shutil.copyfile(out / _chunk_folder(0) / "camera.yaml", out / "camera.yaml")
    return merged


def _chunk_entry(index: int, span: tuple[float, float], r: PosesReport) -> dict:
    """A chunk's entry in the chunked recording's poses.json."""
    return {
        "folder": _chunk_folder(index),
        "span_s": [round(span[0], 6), round(span[1], 6)],
        "keyframes": r.total_keyframes,
        "registered_keyframes": r.registered_keyframes,
        "mapper": r.mapper,
        "keyframe_retry": r.keyframe_retry,
        "matched_pairs_copied": r.matched_pairs_copied,
        "scale_source": r.scale_source,
        "scale_m_per_unit": r.scale_m_per_unit,
        "camera_height_m": r.camera_height_m,
        "path_length_m": r.path_length_m,
        "seconds": r.seconds,
        "failed_checks": r.failed_checks,
        "checks": {name: check.model_dump() for name, check in r.checks.items()},
    }


def _chunks_checks(
    reports: list[PosesReport], junctions: list[dict], chain: list, config: PosesConfig
) -> dict[str, Check]:
    """Every chunk's checks, each junction's residual, and the scales' agreement along the track."""
    checks = {f"chunk {index:03d} {name}": check for index, r in enumerate(reports) for name, check in r.checks.items()}
    for junction in junctions:
        value = junction["residual_fraction"]
        checks["junction " + "-".join(f"{k:03d}" for k in junction["chunks"])] = Check(
            value=round(value, 4),
            limit=f"<= {config.max_junction_residual} of the shared path",
            passed=bool(value <= config.max_junction_residual),
        )
    checks["scale_along_track"] = scale_along_track(chain, config.scale_tolerance)
    return checks


def chain_chunks(tracks: list[Trajectory]) -> tuple[list[tuple[float, np.ndarray, np.ndarray]], list[dict]]:
    """Each chunk's similarity (scale, rotation, shift) onto the first chunk's world, chained junction by
    junction, and the junctions' entries for poses.json (see _junction)."""
    chain, junctions = [(1.0, np.eye(3), np.zeros(3))], []
    for index in range(1, len(tracks)):
        (scale, rotation, shift), junction = _junction(tracks[index - 1], tracks[index], index)
        s0, r0, t0 = chain[-1]
        chain.append((s0 * scale, r0 @ rotation, s0 * r0 @ shift + t0))
        junctions.append(junction)
    return chain, junctions


def scale_along_track(chain: list[tuple[float, np.ndarray, np.ndarray]], tolerance: float) -> Check:
    """Each chunk is metric by its own scale source; chained through the shared keyframes, their scales
    should agree: a chunk whose scale is off stands out against the others (largest over smallest, less 1)."""
    scales = [scale for scale, _, _ in chain]
    spread = max(scales) / min(scales) - 1
    return Check(value=round(spread, 4), limit=f"<= {tolerance}", passed=bool(spread <= tolerance))


#: map_chunk's arguments for one chunk (a Ray task's too).
ChunkJob = tuple[Clip, list, float, Path, int, int, PosesConfig]


def map_chunk(
    clip: Clip, keyframes: list, rate: float, out: Path, index: int, count: int, config: PosesConfig
) -> PosesReport:
    """One chunk's report: read back when its folder holds a finished mapping of the same keyframes with the
    same settings (a resumed run never maps a chunk twice), else mapped into chunks/NNN/ by map_clip."""
    folder = out / _chunk_folder(index)
    settings = json.loads(
        json.dumps(
            {  # as read back: tuples become lists
                "keyframes": [k.name for k in keyframes],
                "config": config.model_dump(mode="json"),
                "camera": None if clip.camera is None else dataclasses.asdict(clip.camera),
                "up": None if clip.up is None else [float(v) for v in clip.up],
                "height": clip.camera_height,
                "scale": clip.scale,
                "recording": str(clip.recording.path.resolve()),
            }
        )
    )
    done = folder / "chunk.json"
    if done.is_file() and (folder / REPORT).is_file() and json.loads(done.read_text()) == settings:
        return PosesReport.read(folder)
    done.unlink(missing_ok=True)
    before = out / _chunk_folder(index - 1)
    earlier = before / "colmap" / "database.db"  # used once that chunk finished (in order, or resumed)
    try:
        report = map_clip(
            clip,
            keyframes,
            rate,
            out / "keyframes",
            folder,
            config,
            {},
            time.perf_counter(),
            f"poses chunk {index + 1} of {count}",
            earlier if index > 0 and (before / "chunk.json").is_file() and earlier.is_file() else None,
        )
    except InputError as error:
        span = f"{keyframes[0].timestamp:.1f} to {keyframes[-1].timestamp:.1f} s" if keyframes else "no keyframes"
        raise InputError(f"chunk {index:03d} ({span}): {error}") from None
    write_json(done, settings)  # last: a chunk killed while mapping is mapped again
    return report


def _ray_chunks(jobs: list[ChunkJob], address: str | None) -> list[PosesReport]:
    """The chunks mapped as Ray tasks, one CPU each, on a local Ray or the cluster at `address` (whose
    machines must all see the poses folder); a chunk's bad input is still one sentence."""
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_calls=1)(map_chunk)  # a fresh worker per chunk: see egotrav.processes
        pending = [task.remote(*job) for job in jobs]
        reports = []
        for result in pending:
            try:
                reports.append(ray.get(result))
            except ray.exceptions.RayTaskError as error:
                if isinstance(error.cause, InputError):
                    raise InputError(str(error.cause)) from None
                raise
        return reports
    finally:
        if started_here:
            ray.shutdown()


class _Span:
    """A recording's frames from `start` to `end` seconds, as select_keyframes reads them."""

    def __init__(self, frames, start: float, end: float):
        self.frames, self.start, self.end, self.path = frames, start, end, frames.path

    def timestamps(self) -> np.ndarray:
        times = self.frames.timestamps()
        return times[(times >= self.start - 1e-6) & (times <= self.end + 1e-6)]

    def __iter__(self):
        for frame in self.frames:
            if frame.timestamp > self.end + 1e-6:
                break
            if frame.timestamp >= self.start - 1e-6:
                yield frame


def _chunk_folder(index: int) -> str:
    return f"chunks/{index:03d}"


def _junction(previous: Trajectory, current: Trajectory, index: int) -> tuple[tuple, dict]:
    """The similarity taking chunk `index`'s world onto the previous chunk's, fitted on the keyframes both
    registered, and the junction's entry for poses.json (RMS residual in metres and as a fraction of the path
    the shared keyframes span, and the scale ratio: how far the two chunks' metric scales disagree)."""
    _, here, there = np.intersect1d(previous.timestamps, current.timestamps, return_indices=True)
    if len(here) < 3:
        raise InputError(
            f"chunks {index - 1:03d} and {index:03d} share {len(here)} registered keyframes, and "
            "chaining them needs at least 3: give a longer poses.chunk_overlap_seconds"
        )
    target, source = previous.positions[here], current.positions[there]
    scale, rotation, shift = similarity(source, target)
    residual = float(np.sqrt(np.mean(np.sum((scale * source @ rotation.T + shift - target) ** 2, axis=1))))
    span = float(np.sum(np.linalg.norm(np.diff(target, axis=0), axis=1)))
    return (scale, rotation, shift), {
        "chunks": [index - 1, index],
        "shared_keyframes": int(len(here)),
        "residual_m": residual,
        "residual_fraction": residual / max(span, 1e-12),
        "scale_ratio": scale,
    }


def _badness(
    result, track: Trajectory, up: np.ndarray | None, gravity: Motion | None, keyframes, config: PosesConfig
) -> float:
    """What the checks that judge a reconstruction's shape would say of it, in units of their limits: the
    gravity spread (with gravity data), and against the ground found within max_ground_tilt_deg of up (the
    given one, gravity's, or the track's) the cameras' slope, the ground's support, the step consistency and
    the height excursion.
    Above 1, mapping tries another seed or the other mapper."""
    cameras = track.positions
    scores = [0.0]
    if up is None and gravity is not None:
        up, spread = up_from_gravity(track, gravity.gravity_t, gravity.gravity)
        scores.append(spread / config.max_gravity_spread_deg)
    try:
        if up is None:
            up = track_up(track.timestamps, track.poses, config.track_up_prior_weight, config.track_up_span_s)
        plane = fit_ground_plane(
            result.points[result.ground_candidate],
            cameras,
            up,
            config.ground_inlier_fraction,
            config.max_ground_tilt_deg,
        )
    except InputError:
        return math.inf
    support = plane.inliers / max(1, int(result.ground_candidate.sum()))
    steps = _step_consistency(result.names, cameras, keyframes)
    heights = plane.height(cameras)
    excursion = height_excursion(track.timestamps, heights, config.height_excursion_window_s)
    scores += [
        track_slope_deg(cameras, heights) / config.max_track_slope_deg,
        config.min_ground_support / max(support, 1e-9),
        (steps or 0.0) / config.max_step_ratio,
        (excursion or 0.0) / config.max_height_excursion,
    ]
    return max(scores)


def _step_consistency(names: list[str], cameras: np.ndarray, keyframes) -> float | None:
    """The largest step between consecutive keyframes, per pixel of optical flow between them, against the
    median step per pixel: a step the images do not show (a broken reconstruction) stands out by far."""
    flow = {k.name: k.flow_px for k in keyframes}
    order = {k.name: i for i, k in enumerate(keyframes)}
    ratios = [
        float(np.linalg.norm(cameras[i + 1] - cameras[i])) / flow[b]
        for i, (a, b) in enumerate(zip(names[:-1], names[1:], strict=False))
        if order[b] == order[a] + 1 and flow[b] and flow[b] > 0
    ]
    if len(ratios) < 3:
        return None
    return float(max(ratios) / np.median(ratios))


def _gopro_motion(frames) -> tuple[Motion | None, str | None]:
    """A GoPro video's IMU, gravity and GPS in its stabilised image's axes, or None; with the reason when the
    video has a telemetry track that cannot be used (the poses then go on without it)."""
    try:
        telemetry = image_axes_telemetry(frames)
    except InputError as error:
        return None, str(error)
    if telemetry is None:
        return None, None
    source = "GoPro gravity vector (GRAV)" if len(telemetry.gravity) else "GoPro accelerometer (averaged)"
    return Motion(telemetry.imu, *gravity_of(telemetry), source, telemetry.gps), None


def _with_rotation_check(motion: Motion, track: Trajectory) -> Motion:
    """A camera's own IMU (in its image's axes) with how much of the video's turning its gyroscope leaves
    unexplained: a wrong axis order or a clock offset shows up here."""
    residual = rotation_residual_deg(*turn_pairs(track.timestamps, track.poses, motion.imu), np.eye(3))
    return dataclasses.replace(motion, rotation_residual_deg=residual)


def _bag_motion(recording: Recording, track: Trajectory) -> Motion | None:
    """A bag's IMU topic in the camera's axes: turned by the bag's /tf_static from the IMU's frame to the
    images' (ROS images are in their optical frame), else by the rotation its gyroscope shares with the video."""
    if recording.imu_topic is None or recording.image_topic is None:  # a bag's frames need an image topic
        return None
    raw = read_bag_imu(recording.path, recording.imu_topic)
    camera_frame = header_frame(recording.path, recording.image_topic, IMAGE_TYPES)
    imu_frame = header_frame(recording.path, recording.imu_topic, ("sensor_msgs/msg/Imu",))
    transform = static_transform(recording.path, camera_frame, imu_frame)
    if transform is not None:
        rotation, axes = transform[:3, :3], f"/tf_static {imu_frame} -> {camera_frame}"
        residual = rotation_residual_deg(*turn_pairs(track.timestamps, track.poses, raw), rotation)
    else:
        (rotation, residual), axes = camera_from_imu(track.timestamps, track.poses, raw), "from its gyroscope"
    imu = ImuSamples(raw.t, raw.accel @ rotation.T, raw.gyro @ rotation.T)
    gravity_t, gravity = gravity_from_accelerometer(imu)
    return Motion(
        imu,
        gravity_t,
        gravity,
        f"{recording.imu_topic} accelerometer (averaged; axes {axes})",
        rotation_residual_deg=residual,
    )


def _choose(requested: str, estimates: dict) -> str:
    if requested != "auto":
        if requested not in estimates:
            needs = {
                "height": "--height H",
                "imu": "IMU data (a GoPro video, or a bag with --imu-topic)",
                "gps": "a video with a GPS fix",
            }
            raise InputError(f"--scale {requested} needs {needs[requested]}")
        return requested
    for source in ("imu", "gps", "height"):
        if source in estimates:
            return source
    raise InputError(
        "no metric scale available: pass --height H (the camera's height above the ground; in a campaign, "
        "height: H for the recording in a YAML plan) or use a recording with IMU or GPS data"
    )


def _gps_length(gps: GpsTrack | None, times: np.ndarray) -> float | None:
    if gps is None or gps.fix < 2:
        return None
    inside = (gps.t >= times[0]) & (gps.t <= times[-1])
    local = gps_to_local(gps.lat[inside], gps.lon[inside])
    return float(np.sum(np.linalg.norm(np.diff(local, axis=0), axis=1)))


def _gps_in_world(gps: GpsTrack | None, trajectory: Trajectory) -> np.ndarray | None:
    """The GPS track moved into the trajectory's frame by a rigid 2D fit, for the top-view picture."""
    if gps is None or gps.fix < 2:
        return None
    local = gps_to_local(gps.lat, gps.lon)
    at_keyframes = np.column_stack([np.interp(trajectory.timestamps, gps.t, local[:, i]) for i in range(2)])
    _, rotation, shift = similarity(trajectory.positions[:, :2], at_keyframes)
    return (local - shift) @ rotation  # the inverse rotation, applied to rows
