"""`egotrav poses`: a metric, gravity-aligned keyframe trajectory and a camera model from a raw recording.

Keyframes -> COLMAP -> up (from --up, the recording's gravity, or the camera track) -> the ground plane
within a few degrees of that up -> every available metric scale side by side -> the chosen one -> files,
and self-checks (poses.json's `checks`) that say when the result should not be trusted.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egotrav.camera import check_image_size
from egotrav.config import PosesConfig, dump_config
from egotrav.errors import InputError
from egotrav.files import write_json
from egotrav.geometry import fit_ground_plane, gps_to_local, make_pose, rotation_between
from egotrav.io.calibration import Calibration, read_calibration, write_orbslam3
from egotrav.io.gopro import GpsTrack, gravity_of, image_axes_telemetry
from egotrav.io.imu import ImuSamples, gravity_from_accelerometer
from egotrav.io.points import write_ply
from egotrav.io.recording import Recording
from egotrav.io.rosbag import IMAGE_TYPES, header_frame, is_bag, read_bag_imu, static_transform
from egotrav.io.trajectory import Trajectory, up_from_gravity, write_tum
from egotrav.logs import Progress
from egotrav.poses.keyframes import keyframe_rate, select_keyframes
from egotrav.poses.result import REPORT, evaluate_checks, failed_sentence
from egotrav.poses.scale import (camera_from_imu, rotation_residual_deg, scale_from_gps,
                                 scale_from_height, scale_from_imu, similarity_2d, track_slope_deg, track_up,
                                 turn_pairs)
from egotrav.poses.sfm import reconstruct

SCALE_SOURCES = ("auto", "height", "imu", "gps")


@dataclass(frozen=True)
class Motion:
    """A recording's inertial data in the camera's axes: what gives gravity and metric scale."""

    imu: ImuSamples
    gravity_t: np.ndarray
    gravity: np.ndarray  # unit vectors pointing down, camera axes
    source: str  # where gravity comes from, in words
    gps: GpsTrack | None = None
    rotation_residual_deg: float | None = None  # what the gyroscope leaves unexplained of the video's turning


def run_poses(recording: Recording, out: Path, config: PosesConfig, *, calib: Path | None = None,
              calib_format: str | None = None, camera_index: int = 0, height: float | None = None,
              scale: str = "auto", up: np.ndarray | None = None) -> dict:
    """Poses of `recording` into `out`; returns the report also written as poses.json (with its checks)."""
    started = time.perf_counter()
    if scale not in SCALE_SOURCES:
        raise InputError(f"--scale must be one of {', '.join(SCALE_SOURCES)}, not {scale!r}")
    if height is not None and not (math.isfinite(height) and height > 0):
        raise InputError(f"--height must be the camera's height above the ground in metres, above 0 (got {height})")
    if recording.imu_topic is not None and not is_bag(recording.path):
        raise InputError(f"--imu-topic reads a ROS bag's IMU, but {recording.path} is not a bag")
    frames = recording.frames()
    camera = None
    if calib is not None:
        camera = check_image_size(read_calibration(calib, calib_format, camera_index).camera, frames.width,
                                  frames.height, str(calib))
    frame_times = frames.timestamps()
    if len(frame_times) < config.min_model_size:
        raise InputError(f"{recording.path} has {len(frame_times)} frame(s); a reconstruction needs at least "
                         f"{config.min_model_size} (min_model_size) seen from different places")
    rate = keyframe_rate(frame_times, config.keyframes_per_second, config.min_keyframes)
    gopro, imu_unused = _gopro_motion(frames)
    # Refuse before any work when no scale source can come out of it.
    possible = {"height": height is not None, "imu": gopro is not None or recording.imu_topic is not None,
                "gps": gopro is not None and gopro.gps is not None and gopro.gps.fix >= 2}
    _choose(scale, {source: 1.0 for source, available in possible.items() if available})
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with Progress("poses") as progress:
        progress.phase("keyframes", len(frame_times))
        keyframes = select_keyframes(frames, out / "keyframes", rate, config.min_parallax_px, progress)
        stamp = {k.name: k.timestamp for k in keyframes}

        def as_trajectory(result) -> Trajectory:
            return Trajectory(np.array([stamp[name] for name in result.names]), result.world_from_camera, source="COLMAP")

        def badness(result) -> float:
            """How far a reconstruction is from acceptable, in units of its checks' limits (at most 1: fine)."""
            return _badness(result, as_trajectory(result), up, gopro, keyframes, config)

        sfm = reconstruct(out / "keyframes", [k.name for k in keyframes], out / "colmap", config, frames.width,
                          frames.height, camera, badness, progress)
    track = as_trajectory(sfm)
    cameras = track.positions
    motion = _with_rotation_check(gopro, track) if gopro is not None else _bag_motion(recording, track)

    report: dict = {"recording": recording.clock().model_dump(mode="json", exclude_defaults=True), "gravity_spread_deg": None}
    if up is not None:
        up_vector, report["gravity_source"] = np.asarray(up, float) / np.linalg.norm(up), "--up"
    elif motion is not None:
        up_vector, report["gravity_spread_deg"] = up_from_gravity(track, motion.gravity_t, motion.gravity)
        report["gravity_source"] = motion.source
    else:
        up_vector = track_up(track.timestamps, track.poses, config.track_up_prior_weight, config.track_up_span_s)
        report["gravity_source"] = "the camera track (level motion, the images' up), refined by the ground plane"
    try:
        plane = fit_ground_plane(sfm.points[sfm.ground_candidate], cameras, up_vector, config.ground_inlier_fraction,
                                 config.max_ground_tilt_deg)
    except InputError as error:
        raise InputError(f"{error} within {config.max_ground_tilt_deg} degrees of the up direction "
                         f"({report['gravity_source']})") from None
    report["gravity_vs_ground_deg"] = float(np.degrees(np.arccos(np.clip(plane.normal @ up_vector, -1, 1))))
    if up is None and motion is None:
        up_vector = plane.normal  # the track gave the direction; the ground's many points make it precise

    # A z-up world whose origin is the ground under the first keyframe; still in COLMAP's units.
    to_up = rotation_between(up_vector, [0.0, 0.0, 1.0])
    origin = to_up @ cameras[0] - np.array([0.0, 0.0, plane.height(cameras[:1])[0]])
    rotations = np.einsum("ij,njk->nik", to_up, track.poses[:, :3, :3])
    positions = cameras @ to_up.T - origin

    estimates = {}
    if height is not None:
        estimates["height"] = scale_from_height(height, plane, cameras)
    if motion is not None:
        estimates["imu"] = scale_from_imu(track.timestamps, make_pose(rotations, positions), motion.imu).scale
        if motion.gps is not None and motion.gps.fix >= 2:
            gps = motion.gps
            estimates["gps"] = scale_from_gps(track.timestamps, positions, gps.t, gps.lat, gps.lon)
    chosen = _choose(scale, estimates)
    factor = estimates[chosen]
    values = list(estimates.values())
    heights = plane.height(cameras)
    camera_height = factor * float(np.median(heights))
    metric = make_pose(rotations, factor * positions)
    points = factor * (sfm.points @ to_up.T - origin)
    trajectory = Trajectory(track.timestamps, metric, np.array([0.0, 0.0, 1.0]), "egotrav poses")
    gps = None if motion is None else motion.gps

    fps = getattr(frames, "fps", None) or 1.0 / float(np.median(np.diff(frame_times)))
    write_tum(out / "trajectory.tum", trajectory)
    write_orbslam3(out / "camera.yaml", Calibration(sfm.camera), fps=fps)
    write_ply(out / "points.ply", points, sfm.colors)
    path_length = float(np.sum(np.linalg.norm(np.diff(metric[:, :3, 3], axis=0), axis=1)))
    measured = {
        "registered_fraction": sfm.registered / sfm.total, "reprojection_error": sfm.reprojection_error,
        "gravity_spread": report["gravity_spread_deg"], "ground_vs_up": report["gravity_vs_ground_deg"],
        "camera_height": height if chosen == "height" else camera_height,
        "scale_sources": max(values) / min(values) - 1 if len(values) > 1 else None,
        "track_level": track_slope_deg(cameras, heights),
        "ground_support": plane.inliers / max(1, int(sfm.ground_candidate.sum())),
        "step_consistency": _step_consistency(sfm.names, cameras, keyframes),
        "camera_estimate": None if sfm.refinement is None else sfm.refinement.focal_change,
        "refinement_gain": None if sfm.refinement is None else sfm.refinement.error_gain,
        "imu_vs_video": None if motion is None else motion.rotation_residual_deg,
    }
    checks = evaluate_checks(measured, config)
    report.update({
        "scale_source": chosen,
        "scale_m_per_unit": factor,
        "scale_estimates_m_per_unit": estimates,
        "path_length_m_by_source": {name: path_length * value / factor for name, value in estimates.items()},
        "scale_sources_consistent": bool(max(values) / min(values) - 1 <= config.scale_tolerance),
        "camera_height_m": camera_height,
        "camera_height_given_m": height,
        "camera_height_for_footsteps_m": height if chosen == "height" else camera_height,
        "path_length_m": path_length,
        "gps_path_length_m": _gps_length(gps, trajectory.timestamps),
        "reprojection_error_px": sfm.reprojection_error,
        "mapper": sfm.mapper,
        "mapper_reason": sfm.mapper_reason,
        "mapping_attempts": sfm.attempts,
        "keyframes_per_second": rate,
        "registered_keyframes": sfm.registered,
        "total_keyframes": sfm.total,
        "imu": "unused: " + imu_unused if imu_unused else ("none" if motion is None else motion.source),
        "camera": {"model": sfm.camera.model, "fx": sfm.camera.fx, "fy": sfm.camera.fy, "cx": sfm.camera.cx,
                   "cy": sfm.camera.cy, "distortion": list(sfm.camera.distortion), "estimated": camera is None,
                   **({} if sfm.refinement is None else {"focal_change": sfm.refinement.focal_change,
                                                         "refinement_gain": sfm.refinement.error_gain})},
        "points": int(len(points)),
        "ground_inliers": plane.inliers,
        "ground_candidates": int(sfm.ground_candidate.sum()),
        "checks": {name: check.model_dump() for name, check in checks.items()},
        "seconds": time.perf_counter() - started,
        "seconds_by_step": {step: round(seconds, 2) for step, seconds in progress.seconds.items()},
    })
    if sfm.registered < sfm.total:
        report["warning"] = (f"only {sfm.registered} of {sfm.total} keyframes registered: the largest model is kept "
                             "and the trajectory covers its part of the clip")
    report["failed_checks"] = failed_sentence(checks, out, "results written; footsteps and annotate refuse them "
                                                           "unless given --accept-failed-checks")
    write_json(out / REPORT, report)
    dump_config(config, out / "poses.config.yaml")
    from egotrav.viz import plot_trajectory

    plot_trajectory(trajectory, _gps_in_world(gps, trajectory), out / "trajectory.png")
    return report


def _badness(result, track: Trajectory, up: np.ndarray | None, gravity: Motion | None, keyframes,
             config: PosesConfig) -> float:
    """What the checks that judge a reconstruction's shape would say of it, in units of their limits: the
    gravity spread (with gravity data), and against the ground found within max_ground_tilt_deg of up (the
    given one, gravity's, or the track's) the cameras' slope, the ground's support and the step consistency.
    Above 1, mapping tries another seed or the other mapper."""
    cameras = track.positions
    scores = [0.0]
    if up is None and gravity is not None:
        up, spread = up_from_gravity(track, gravity.gravity_t, gravity.gravity)
        scores.append(spread / config.max_gravity_spread_deg)
    try:
        if up is None:
            up = track_up(track.timestamps, track.poses, config.track_up_prior_weight, config.track_up_span_s)
        plane = fit_ground_plane(result.points[result.ground_candidate], cameras, up, config.ground_inlier_fraction,
                                 config.max_ground_tilt_deg)
    except InputError:
        return math.inf
    support = plane.inliers / max(1, int(result.ground_candidate.sum()))
    steps = _step_consistency(result.names, cameras, keyframes)
    scores += [track_slope_deg(cameras, plane.height(cameras)) / config.max_track_slope_deg,
               config.min_ground_support / max(support, 1e-9), (steps or 0.0) / config.max_step_ratio]
    return max(scores)


def _step_consistency(names: list[str], cameras: np.ndarray, keyframes) -> float | None:
    """The largest step between consecutive keyframes, per pixel of optical flow between them, against the
    median step per pixel: a step the images do not show (a broken reconstruction) stands out by far."""
    flow = {k.name: k.flow_px for k in keyframes}
    order = {k.name: i for i, k in enumerate(keyframes)}
    ratios = [float(np.linalg.norm(cameras[i + 1] - cameras[i])) / flow[b]
              for i, (a, b) in enumerate(zip(names[:-1], names[1:]))
              if order[b] == order[a] + 1 and flow[b] and flow[b] > 0]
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
    if recording.imu_topic is None:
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
    return Motion(imu, gravity_t, gravity, f"{recording.imu_topic} accelerometer (averaged; axes {axes})",
                  rotation_residual_deg=residual)


def _choose(requested: str, estimates: dict) -> str:
    if requested != "auto":
        if requested not in estimates:
            needs = {"height": "--height H", "imu": "IMU data (a GoPro video, or a bag with --imu-topic)",
                     "gps": "a video with a GPS fix"}
            raise InputError(f"--scale {requested} needs {needs[requested]}")
        return requested
    for source in ("imu", "gps", "height"):
        if source in estimates:
            return source
    raise InputError("no metric scale available: pass --height H (the camera's height above the ground) "
                     "or use a recording with IMU or GPS data")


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
    _, rotation, shift = similarity_2d(trajectory.positions[:, :2], at_keyframes)
    return (local - shift) @ rotation  # the inverse rotation, applied to rows
