"""The walker's future footsteps in each frame (paper eq. 1-2).

For a frame at time t, every trajectory pose in [t, t + T'] is moved down the world's up direction by
the camera height H (the ground under the camera), transformed into the frame's camera and projected.
Footsteps behind the camera (or nearer than `min_depth`) and outside the image are dropped; of the rest,
`prompts` are chosen by farthest point sampling, because projected footsteps crowd together far away.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.config import FootstepsConfig, dump_config
from egotrav.errors import InputError
from egotrav.geometry import farthest_point_sampling, invert_pose, transform_points
from egotrav.io.lock import exclusive
from egotrav.io.posed import PosedRecording
from egotrav.io.trajectory import Trajectory
from egotrav.logs import tracked
from egotrav.results import StageReport


@dataclass(frozen=True)
class FrameFootsteps:
    """Footsteps visible in one frame, in time order, and the prompts chosen from them."""

    frame: int
    timestamp: float
    pixels: np.ndarray  # K x 2, image pixels (u right, v down)
    depths: np.ndarray  # K, camera-frame z in metres
    times: np.ndarray  # K, trajectory time of each footstep
    prompts: np.ndarray  # P x 2, a subset of pixels
    ground: float = float("nan")  # the local ground: median height (along up) of every footstep ahead
    occluded: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # in view, but behind something

    def to_json(self) -> dict:
        return {
            "frame": self.frame,
            "timestamp": self.timestamp,
            "pixels": np.round(self.pixels, 3).tolist(),
            "depths": np.round(self.depths, 4).tolist(),
            "prompts": np.round(self.prompts, 3).tolist(),
        }

    def without(self, hidden: np.ndarray, prompts: int) -> FrameFootsteps:
        """The same footsteps less the `hidden` ones (a K mask), which move to `occluded`; the prompts are
        sampled again from the rest."""
        pixels = self.pixels[~hidden]
        chosen = pixels[farthest_point_sampling(pixels, prompts)] if len(pixels) else np.zeros((0, 2))
        return replace(
            self,
            pixels=pixels,
            depths=self.depths[~hidden],
            times=self.times[~hidden],
            prompts=chosen,
            occluded=np.concatenate([self.occluded, self.pixels[hidden]]),
        )


def footsteps_in_frame(
    trajectory: Trajectory, camera: CameraModel, frame: int, timestamp: float, config: FootstepsConfig
) -> FrameFootsteps:
    """Project the footsteps of [timestamp, timestamp + horizon] into the camera at `timestamp`.

    `trajectory` is the camera's own (apply any body-to-camera offset before) and must cover `timestamp`.
    """
    _require_height(config)
    up = trajectory.up / np.linalg.norm(trajectory.up)
    world_from_camera = trajectory.interpolate([timestamp])[0]
    ahead = (trajectory.timestamps >= timestamp) & (trajectory.timestamps <= timestamp + config.horizon)
    ground = trajectory.positions[ahead] - config.height * up
    in_camera = transform_points(invert_pose(world_from_camera), ground)
    pixels, in_front = camera.project(in_camera, min_depth=config.min_depth)
    visible = in_front & camera.in_image(pixels)
    pixels = pixels[visible]
    prompts = pixels[farthest_point_sampling(pixels, config.prompts)] if len(pixels) else np.zeros((0, 2))
    return FrameFootsteps(
        frame,
        timestamp,
        pixels,
        in_camera[visible, 2],
        trajectory.timestamps[ahead][visible],
        prompts,
        float(np.median(ground @ up)) if len(ground) else float("nan"),
    )


@dataclass(frozen=True)
class Posed:
    """Poses in one consistent metric frame: the camera's trajectory, the camera model it was made with, the
    footsteps' settings in its units, and the scene's points in its world (or None)."""

    track: Trajectory
    camera: CameraModel
    config: FootstepsConfig
    points: np.ndarray | None = None


class PoseChunks:
    """The poses a frame's labels are made with: one trajectory, or a recording mapped in overlapping chunks
    (each in its own frame). `at(t)` is the first chunk whose poses hold [t, t + horizon] whole, so a label's
    footsteps never mix two chunks; where none does (a stretch a chunk did not register), the one covering t
    that reaches furthest."""

    def __init__(self, chunks: list[Posed]):
        self.chunks = chunks

    def at(self, timestamp: float) -> Posed | None:
        covering = [chunk for chunk in self.chunks if chunk.track.covers(timestamp)]
        for chunk in covering:
            if timestamp + chunk.config.horizon <= chunk.track.timestamps[-1]:
                return chunk
        return max(covering, key=lambda chunk: chunk.track.timestamps[-1], default=None)


def pose_chunks(posed: PosedRecording, config: FootstepsConfig) -> PoseChunks:
    """The recording's poses as chunks: those of a recording mapped in chunks (each chunk's footstep height in
    proportion to its own measured one), else the one trajectory. A horizon longer than the chunks' overlap
    is one sentence."""
    if not posed.chunks:
        return PoseChunks([Posed(posed.track, posed.camera, config, posed.points)])
    height = _require_height(config)
    overlap = posed.chunk_overlap_seconds or 0.0  # a poses folder mapped in chunks records it
    if config.horizon > overlap:
        raise InputError(
            f"the poses were mapped in chunks overlapping by {overlap:g} s, shorter "
            f"than the footsteps' horizon of {config.horizon:g} s, so some frames' footsteps would span "
            "two chunks: map it again with a poses.chunk_overlap_seconds of at least the horizon"
        )
    return PoseChunks(
        [
            Posed(
                chunk.track,
                chunk.camera,
                config.model_copy(update={"height": height * chunk.height_ratio}),
                chunk.points,
            )
            for chunk in posed.chunks
        ]
    )


def for_poses(config: FootstepsConfig, posed: PosedRecording) -> FootstepsConfig:
    """The footsteps' config for these poses: with the camera height they carry (given or measured), else its
    own. Up reaches the footsteps one way, as the poses' trajectory's: an up in the config that is not the
    poses' own is refused (give it when opening the recording)."""
    if config.up is not None:
        up = np.asarray(config.up, float)
        if float(up @ posed.track.up) < (1 - 1e-6) * np.linalg.norm(up) * np.linalg.norm(posed.track.up):
            raise InputError(
                f"the footsteps' up {list(config.up)} is not the poses' up ({posed.up}): give it when "
                "opening the recording with its poses"
            )
    config = config if posed.height is None else config.model_copy(update={"height": posed.height})
    _require_height(config)
    return config


def _require_height(config: FootstepsConfig) -> float:
    if config.height is None:
        raise InputError(
            "the camera height is needed for footsteps: give it in metres (no poses folder measured it)", "height"
        )
    return config.height


def write_footsteps(
    frames,
    trajectory: Trajectory,
    camera: CameraModel,
    config: FootstepsConfig,
    out: str | Path,
    overlays: str | Path | None = None,
    chunks: PoseChunks | None = None,
) -> dict:
    """Footsteps for every frame the trajectory covers, one JSON line per frame, streamed to `out`; with
    `chunks`, each frame's from the chunk that holds its horizon (see PoseChunks).

    Lines are flushed as they are written, so a killed run keeps every frame it finished. Without
    overlays only the frame timestamps are read, never the images. Returns the run's counts.
    """
    chunks = chunks or PoseChunks([Posed(trajectory, camera, config)])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if overlays is not None:
        from egotrav.viz import draw_footsteps

        Path(overlays).mkdir(parents=True, exist_ok=True)
        items = ((f.index, f.timestamp, f.image) for f in frames)
    else:
        items = ((i, float(t), None) for i, t in enumerate(frames.timestamps()))
    counts = {"frames": 0, "with_pose": 0, "skipped_no_pose": 0, "without_visible_footsteps": 0, "footsteps": 0}
    with out.open("w") as stream:
        for index, timestamp, image in tracked(items, "footsteps"):
            counts["frames"] += 1
            posed = chunks.at(timestamp)
            if posed is None:
                counts["skipped_no_pose"] += 1
                continue
            result = footsteps_in_frame(posed.track, posed.camera, index, timestamp, posed.config)
            counts["with_pose"] += 1
            counts["footsteps"] += len(result.pixels)
            counts["without_visible_footsteps"] += int(len(result.pixels) == 0)
            stream.write(json.dumps(result.to_json()) + "\n")
            stream.flush()
            if image is not None and overlays is not None:
                picture = draw_footsteps(image, result, config.horizon)
                cv2.imwrite(str(Path(overlays) / f"frame_{index:06d}.png"), picture)
    return counts


def read_footsteps(path: str | Path) -> list[dict]:
    """The records of a footsteps.jsonl file."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


class FootstepsReport(StageReport):
    """What the footsteps stage did: frames read, those with a pose, those skipped without one, those with no
    footstep in view, footsteps in all, and the world's up in words."""

    frames: int
    with_pose: int
    skipped_no_pose: int
    without_visible_footsteps: int
    footsteps: int
    up: str


def run_footsteps(
    posed: PosedRecording, out: Path, config: FootstepsConfig, overlays: Path | None = None
) -> FootstepsReport:
    """The footsteps stage: footsteps.jsonl (and overlays) for every frame of the recording, and its config;
    the camera height is the one the poses carry, else the config's."""
    config = for_poses(config, posed)
    chunks = pose_chunks(posed, config)
    out = Path(out)
    with exclusive(out.parent, f"footsteps {out.name}", name=f".{out.name}.lock"):
        counts = write_footsteps(posed.source, posed.track, posed.camera, config, out, overlays, chunks)
    dump_config(config, Path(out).with_name(Path(out).stem + ".config.yaml"))
    if counts["footsteps"] == 0:
        raise InputError(
            f"no footstep fell inside the image in any of the {counts['with_pose']} frames with a pose "
            f"(written to {out}): check the camera height, the up direction ({posed.up}) and the "
            "calibration"
        )
    return FootstepsReport(**counts, up=posed.up)
