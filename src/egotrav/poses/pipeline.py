"""`egotrav poses`: a metric, gravity-aligned keyframe trajectory and a camera model from a raw video.

Keyframes -> COLMAP -> up (from --up, the GoPro gravity vector, or the ground plane) -> ground plane ->
every available metric scale side by side -> the chosen one -> files in the output folder.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from egotrav.annotate.footsteps import check_image_size
from egotrav.config import PosesConfig, dump_config
from egotrav.errors import InputError
from egotrav.geometry import gps_to_local, make_pose, rotation_between
from egotrav.io.calibration import Calibration, read_calibration, write_orbslam3
from egotrav.io.gopro import gravity_of, image_axes_telemetry
from egotrav.io.trajectory import Trajectory, up_from_gravity, write_tum
from egotrav.io.video import open_frames
from egotrav.poses.keyframes import select_keyframes
from egotrav.poses.scale import fit_ground_plane, scale_from_gps, scale_from_height, scale_from_imu, similarity_2d
from egotrav.poses.sfm import reconstruct

SCALE_SOURCES = ("auto", "height", "imu", "gps")


def run_poses(source: Path, out: Path, config: PosesConfig, calib: Path | None = None, calib_format: str | None = None,
              camera_index: int = 0, height: float | None = None, scale: str = "auto", up: np.ndarray | None = None,
              times: Path | None = None, fps: float | None = None) -> dict:
    started = time.perf_counter()
    if scale not in SCALE_SOURCES:
        raise InputError(f"--scale must be one of {', '.join(SCALE_SOURCES)}, not {scale!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    frames = open_frames(source, times, fps)
    camera = None
    if calib is not None:
        camera = check_image_size(read_calibration(calib, calib_format, camera_index).camera, frames.width, frames.height, str(calib))
    keyframes = select_keyframes(frames, out / "keyframes", config.keyframes_per_second, config.min_parallax_px)
    stamp = {k.name: k.timestamp for k in keyframes}
    telemetry = image_axes_telemetry(frames)

    def as_trajectory(result) -> Trajectory:
        return Trajectory(np.array([stamp[name] for name in result.names]), result.world_from_camera, source="COLMAP")

    disagreement, gravity = None, None
    if up is None and telemetry is not None:
        gravity = gravity_of(telemetry)

        def disagreement(result) -> float:
            return up_from_gravity(as_trajectory(result), *gravity)[1]

    sfm = reconstruct(out / "keyframes", [k.name for k in keyframes], out / "colmap", config, frames.width,
                      frames.height, camera, disagreement)
    track = as_trajectory(sfm)
    cameras = track.positions

    report: dict = {"gravity_spread_deg": None}
    if up is not None:
        up_vector, report["gravity_source"] = np.asarray(up, float) / np.linalg.norm(up), "--up"
    elif gravity is not None:
        up_vector, report["gravity_spread_deg"] = up_from_gravity(track, *gravity)
        report["gravity_source"] = "GoPro gravity vector (GRAV)" if len(telemetry.gravity) else "accelerometer"
    else:
        up_vector = fit_ground_plane(sfm.points[sfm.ground_candidate], cameras, None, config.ground_inlier_fraction).normal
        report["gravity_source"] = "ground plane under the walk"
    plane = fit_ground_plane(sfm.points[sfm.ground_candidate], cameras, up_vector, config.ground_inlier_fraction)
    report["gravity_vs_ground_deg"] = float(np.degrees(np.arccos(np.clip(plane.normal @ up_vector, -1, 1))))

    # A z-up world whose origin is the ground under the first keyframe; still in COLMAP's units.
    to_up = rotation_between(up_vector, [0.0, 0.0, 1.0])
    origin = to_up @ cameras[0] - np.array([0.0, 0.0, plane.height(cameras[:1])[0]])
    rotations = np.einsum("ij,njk->nik", to_up, track.poses[:, :3, :3])
    positions = cameras @ to_up.T - origin

    estimates = {}
    if height is not None:
        estimates["height"] = scale_from_height(height, plane, cameras)
    if telemetry is not None:
        estimates["imu"] = scale_from_imu(track.timestamps, make_pose(rotations, positions), telemetry.imu).scale
        if telemetry.gps is not None and telemetry.gps.fix >= 2:
            gps = telemetry.gps
            estimates["gps"] = scale_from_gps(track.timestamps, positions, gps.t, gps.lat, gps.lon)
    chosen = _choose(scale, estimates)
    factor = estimates[chosen]
    values = list(estimates.values())
    camera_height = factor * float(np.median(plane.height(cameras)))
    metric = make_pose(rotations, factor * positions)
    points = factor * (sfm.points @ to_up.T - origin)
    trajectory = Trajectory(track.timestamps, metric, np.array([0.0, 0.0, 1.0]), "egotrav poses")

    write_tum(out / "trajectory.tum", trajectory)
    write_orbslam3(out / "camera.yaml", Calibration(sfm.camera), fps=frames.fps)
    write_ply(out / "points.ply", points, sfm.colors)
    path_length = float(np.sum(np.linalg.norm(np.diff(metric[:, :3, 3], axis=0), axis=1)))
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
        "gps_path_length_m": _gps_length(telemetry, trajectory.timestamps),
        "reprojection_error_px": sfm.reprojection_error,
        "mapping_attempts": sfm.attempts,
        "registered_keyframes": sfm.registered,
        "total_keyframes": sfm.total,
        "camera": {"model": sfm.camera.model, "fx": sfm.camera.fx, "fy": sfm.camera.fy, "cx": sfm.camera.cx,
                   "cy": sfm.camera.cy, "distortion": list(sfm.camera.distortion),
                   "estimated": camera is None},
        "points": int(len(points)),
        "ground_inliers": plane.inliers,
        "seconds": time.perf_counter() - started,
    })
    if sfm.registered < sfm.total:
        report["warning"] = (f"only {sfm.registered} of {sfm.total} keyframes registered: the largest model is kept "
                             "and the trajectory covers its part of the clip")
    (out / "poses.json").write_text(json.dumps(report, indent=2) + "\n")
    dump_config(config, out / "poses.config.yaml")
    from egotrav.viz import plot_trajectory

    plot_trajectory(trajectory, _gps_in_world(telemetry, trajectory), out / "trajectory.png")
    return report


def _choose(requested: str, estimates: dict) -> str:
    if requested != "auto":
        if requested not in estimates:
            needs = {"height": "--height H", "imu": "a video with IMU telemetry", "gps": "a video with a GPS fix"}
            raise InputError(f"--scale {requested} needs {needs[requested]}")
        return requested
    for source in ("imu", "gps", "height"):
        if source in estimates:
            return source
    raise InputError("no metric scale available: pass --height H (the camera's height above the ground) "
                     "or use a video with IMU or GPS telemetry")


def _gps_length(telemetry, times: np.ndarray) -> float | None:
    gps = None if telemetry is None else telemetry.gps
    if gps is None or gps.fix < 2:
        return None
    inside = (gps.t >= times[0]) & (gps.t <= times[-1])
    local = gps_to_local(gps.lat[inside], gps.lon[inside])
    return float(np.sum(np.linalg.norm(np.diff(local, axis=0), axis=1)))


def _gps_in_world(telemetry, trajectory: Trajectory) -> np.ndarray | None:
    """The GPS track moved into the trajectory's frame by a rigid 2D fit, for the top-view picture."""
    gps = None if telemetry is None else telemetry.gps
    if gps is None or gps.fix < 2:
        return None
    local = gps_to_local(gps.lat, gps.lon)
    at_keyframes = np.column_stack([np.interp(trajectory.timestamps, gps.t, local[:, i]) for i in range(2)])
    _, rotation, shift = similarity_2d(trajectory.positions[:, :2], at_keyframes)
    return (local - shift) @ rotation  # the inverse rotation, applied to rows


def write_ply(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    """ASCII PLY with x y z and RGB per point, readable by MeshLab, CloudCompare and Open3D."""
    header = ["ply", "format ascii 1.0", f"element vertex {len(points)}", "property float x", "property float y",
              "property float z", "property uchar red", "property uchar green", "property uchar blue", "end_header"]
    body = [f"{x:.5f} {y:.5f} {z:.5f} {r} {g} {b}" for (x, y, z), (r, g, b) in zip(points, colors)]
    Path(path).write_text("\n".join(header + body) + "\n")
