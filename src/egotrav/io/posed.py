"""A recording with its poses, opened once for every stage that reads one (footsteps, annotate, map, the
demo, a campaign): the only module that opens calibration, trajectory and telemetry files for them.

A recording comes with its poses in one of two ways: an `egotrav poses` folder (its trajectory, camera and
measured height, gravity-aligned when it was made, so its alignment is trusted as written), or a trajectory
and a calibration file. Either way the result holds the frames and their clock, the camera checked
against the frames, the trajectory with the world's up, the camera height and where it came from, and the
scene's points and depth images if there are any.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from egotrav.camera import CameraModel, check_image_size
from egotrav.errors import InputError
from egotrav.io.calibration import read_calibration
from egotrav.io.gopro import gravity_of, image_axes_telemetry
from egotrav.io.points import read_points
from egotrav.io.poses_report import PosesReport
from egotrav.io.recording import FrameSource, Recording
from egotrav.io.trajectory import Trajectory, read_kitti, read_trajectory, up_from_gravity

#: A given camera height further than this (a fraction) from the one the poses measured moves every
#: footstep off the walked path.
HEIGHT_TOLERANCE = 0.25


@dataclass(frozen=True)
class PoseChunk:
    """One chunk of a recording mapped in chunks: its own trajectory, camera and points, each in its own
    world, and its camera height as a multiple of the whole recording's."""

    track: Trajectory
    camera: CameraModel
    height_ratio: float
    points: np.ndarray | None = None


@dataclass(frozen=True)
class PosedRecording:
    """A recording's frames with the poses that go with them (see the module's docstring). `height` is None
    when neither the user nor a poses folder gave one; `chunks` is empty unless the poses were mapped in
    chunks, `chunk_overlap_seconds` then their overlap."""

    recording: Recording
    source: FrameSource
    track: Trajectory
    camera: CameraModel
    height: float | None
    height_source: str
    up_source: str
    points: np.ndarray | None = None
    chunks: tuple[PoseChunk, ...] = field(default=())
    chunk_overlap_seconds: float | None = None

    @property
    def depth(self) -> Path | None:
        """The folder of depth images aligned with the frames, if any."""
        return self.recording.depth

    @property
    def up(self) -> str:
        """The world's up in words: the vector and where it came from."""
        return f"{np.round(self.track.up, 4).tolist()} from {self.up_source}"

    @classmethod
    def open(
        cls,
        recording: Recording | None = None,
        poses: Path | None = None,
        *,
        height: float | None = None,
        up=None,
        accept_failed_checks: bool = False,
        points: Path | None = None,
        depth: Path | None = None,
    ) -> PosedRecording:
        """The recording with its poses: from the `egotrav poses` folder `poses` (with the frames of
        `recording` when given, else the ones it was made from), or from the trajectory and calibration
        `recording` names. `height` is the camera height given by the user (refused when far from the one a
        poses folder measured, unless `accept_failed_checks`), `up` the world's up if the user knows it;
        `points` and `depth` the scene's points (a poses folder's points.ply when not given) and depth images."""
        if height is not None and not (np.isfinite(height) and height > 0):
            raise InputError(f"a camera height must be a finite number greater than 0 (metres), not {height}", "height")
        up = None if up is None else np.asarray(up, float) / np.linalg.norm(up)
        if poses is not None:
            if recording is not None and (recording.trajectory is not None or recording.calibration is not None):
                raise InputError("give a poses folder, or a trajectory with a calibration, not both")
            return _from_poses_folder(Path(poses), recording, height, up, accept_failed_checks, points, depth)
        if recording is None:
            raise InputError("no recording given: a video, image folder or bag, or a poses folder from egotrav poses")
        scene = {k: v for k, v in (("points", points), ("depth", depth)) if v is not None}
        return _from_files(recording.model_copy(update=scene), height, up)


def checked_height(given: float | None, measured: float | None, accept_failed_checks: bool) -> float | None:
    """The given camera height, else the measured one; a given height far from the measured one (see
    HEIGHT_TOLERANCE) is one sentence unless the user accepts it."""
    if given is None or measured is None:
        return measured if given is None else given
    off = abs(given / measured - 1)
    if off > HEIGHT_TOLERANCE and not accept_failed_checks:
        raise InputError(
            f"a camera height of {given:g} m is {off:.1%} off the {measured:.2f} m the poses measured, "
            "which moves every footstep off the walked path: leave it out to use theirs, or accept the "
            "failed check to use yours"
        )
    return given


def _from_poses_folder(
    folder: Path,
    given: Recording | None,
    height: float | None,
    up: np.ndarray | None,
    accept_failed_checks: bool,
    points: Path | None,
    depth: Path | None,
) -> PosedRecording:
    """A poses folder's trajectory is gravity-aligned (z up) when it is written: that is trusted, not derived
    again from the recording's telemetry."""
    result = PosesReport.read(folder)
    result.require_passed(accept_failed_checks)
    recording = result.applied_to(given)
    scene = {k: v for k, v in (("points", points), ("depth", depth)) if v is not None}
    recording = recording.model_copy(update=scene)
    source, track, camera = _opened(recording, up)
    measured = result.footsteps_height
    chosen = checked_height(height, measured, accept_failed_checks)
    height_source = f"measured by egotrav poses in {folder}" if height is None else "given"
    scene_points = _points(recording)
    chunks: tuple[PoseChunk, ...] = ()
    if result.chunks:
        if recording.points is not None and Path(recording.points) != folder / "points.ply":
            raise InputError(
                f"{folder} was mapped in chunks, each with its own world and points.ply: the points "
                f"{recording.points} cannot say which chunk they belong to"
            )
        chunks = tuple(
            _chunk(chunk, result.footsteps_height, source, up, scene_points is not None)
            for chunk in result.chunk_results()
        )
    up_source = "the given up" if up is not None else "the poses' gravity alignment"
    return PosedRecording(
        recording,
        source,
        track,
        camera,
        chosen,
        height_source,
        up_source,
        scene_points,
        chunks,
        result.chunk_overlap_seconds,
    )


def _chunk(chunk, whole_height: float, source, up: np.ndarray | None, with_points: bool) -> PoseChunk:
    track = read_trajectory(chunk.trajectory, "tum", None, up)
    camera = check_image_size(
        read_calibration(chunk.calibration).camera, source.width, source.height, str(chunk.calibration)
    )
    points = read_points(chunk.folder / "points.ply") if with_points else None
    return PoseChunk(track, camera, chunk.footsteps_height / whole_height, points)


def _from_files(recording: Recording, height: float | None, up: np.ndarray | None) -> PosedRecording:
    """Without `up`, the world's up comes from a GoPro video's gravity when it has telemetry, else from the
    trajectory format's convention."""
    source, track, camera = _opened(recording, up)
    up_source = "the given up" if up is not None else f"the {recording.trajectory_format} convention"
    telemetry = image_axes_telemetry(source) if up is None else None
    if telemetry is not None:
        gravity_up, spread = up_from_gravity(track, *gravity_of(telemetry))
        track = Trajectory(track.timestamps, track.poses, gravity_up, track.source)
        up_source = f"GoPro gravity (spread {spread:.1f} deg)"
    return PosedRecording(
        recording,
        source,
        track,
        camera,
        height,
        "given" if height is not None else "none",
        up_source,
        _points(recording),
    )


def _opened(recording: Recording, up: np.ndarray | None):
    """Frames, the camera's trajectory and its model, checked against each other: (source, track, camera).

    ORB-SLAM3 inertial trajectories track the IMU and KITTI's track camera 0, so for those two formats the
    calibration's body-to-camera offset is applied; a TUM trajectory is taken to be the camera's own."""
    if recording.trajectory is None or recording.calibration is None:
        raise InputError(
            "the recording's poses are missing: give a poses folder from egotrav poses, or a "
            "trajectory with a calibration",
            "calibration" if recording.calibration is None else "trajectory",
        )
    calibration = read_calibration(recording.calibration, recording.calibration_format, recording.camera)
    track = read_trajectory(recording.trajectory, recording.trajectory_format, recording.times, up)
    if recording.trajectory_format in ("orbslam3", "kitti"):
        track = track.with_body_from_camera(calibration.body_from_camera)
    if len(track.timestamps) < 2:
        raise InputError(
            f"{recording.trajectory} holds one pose: footsteps are the camera's later positions, so "
            "the trajectory needs at least two"
        )
    source = recording.frames()
    times = source.timestamps()
    if not track.covers(times).any():
        raise InputError(
            f"the trajectory ({track.timestamps[0]:.3f} to {track.timestamps[-1]:.3f} s) covers none of "
            f"the {len(times)} frames ({times[0]:.3f} to {times[-1]:.3f} s): check that both use the "
            "same clock"
        )
    camera = check_image_size(calibration.camera, source.width, source.height, str(recording.calibration))
    return source, track, camera


def _points(recording: Recording) -> np.ndarray | None:
    if recording.points is None:
        return None
    points = read_points(recording.points)
    if len(points) == 0:
        raise InputError(
            f"{recording.points} holds no finite point, so it cannot say which footsteps are hidden: "
            "give a point cloud with points, or move it away to annotate without one"
        )
    return points


@dataclass(frozen=True)
class RGBDPoses:
    """What a map reads besides its RGB-D frames: the depth camera, and one pose per frame (in name order) from
    a trajectory file, or None where the recording names none."""

    camera: CameraModel
    poses: list[np.ndarray] | None

    @classmethod
    def open(cls, rgbd: Recording, frames: int) -> RGBDPoses:
        """`frames`: how many RGB-D frames the folder holds (poses pair with them by order, so KITTI's
        poses.txt needs no times.txt here); a trajectory that is a folder is an `egotrav poses` folder."""
        if rgbd.calibration is None:
            raise InputError("the depth camera's intrinsics are missing: a calibration file is needed", "calibration")
        camera = read_calibration(rgbd.calibration, rgbd.calibration_format, rgbd.camera).camera
        if rgbd.trajectory is None:
            return cls(camera, None)
        path, fmt = Path(rgbd.trajectory), rgbd.trajectory_format
        if path.is_dir():
            path, fmt = path / "trajectory.tum", "tum"
        trajectory = read_kitti(path, None) if fmt == "kitti" else read_trajectory(path, fmt)
        poses = list(trajectory.poses)
        if len(poses) != frames:
            raise InputError(
                f"{path} holds {len(poses)} poses but there are {frames} RGB-D frames; "
                "give one pose per frame, in the frames' name order"
            )
        return cls(camera, poses)
