"""A procedural urban walk with exact ground truth, for tests and docs that need exact answers.

The world is z up; a walker goes along +x on a raised sidewalk between a grass verge (left) and a road
with a crosswalk (right), past a few box obstacles. The camera rides at `camera_height` above the
sidewalk with a head bob and a sway at step frequency, pitched down like a chest mount. Each frame is
ray-cast exactly against the ground plane and axis-aligned boxes, giving RGB, depth, semantic classes and
traversability, and the IMU comes from the analytic motion, so poses and IMU are exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from egotrav.camera import CameraModel
from egotrav.geometry import make_pose
from egotrav.io.imu import ImuSamples, write_imu_csv
from egotrav.io.trajectory import Trajectory, write_tum

CLASSES = ("void", "road", "sidewalk", "crosswalk", "grass", "kerb", "obstacle", "building")
VOID, ROAD, SIDEWALK, CROSSWALK, GRASS, KERB, OBSTACLE, BUILDING = range(len(CLASSES))
#: Ground-truth traversability for a pedestrian robot: sidewalk and crosswalk preferred, nothing else.
TRAVERSABILITY = np.array([0, 0, 1, 1, 0, 0, 0, 0], dtype=np.float32)
#: Base colours (BGR) per class.
COLOURS = np.array([[235, 206, 135], [70, 70, 75], [170, 180, 185], [235, 235, 235], [60, 140, 70],
                    [200, 200, 200], [40, 80, 140], [150, 190, 215]], dtype=np.float32)
SIDEWALK_TOP = 0.12  # metres: the sidewalk and kerb are raised above the road and grass
GRAVITY = 9.81


@dataclass(frozen=True)
class Box:
    low: tuple[float, float, float]
    high: tuple[float, float, float]
    label: int


#: Sidewalk y in [-1, 2], kerb y in [-1.2, -1], road y in [-8.2, -1.2] with a crosswalk at x in [10, 14],
#: grass beyond both, a building at y > 6, a bench and a bollard on the sidewalk, a parked car on the road.
BOXES = (
    Box((-50, -1.0, 0), (200, 2.0, SIDEWALK_TOP), SIDEWALK),
    Box((-50, -1.2, 0), (200, -1.0, SIDEWALK_TOP), KERB),
    Box((-50, 6.0, 0), (200, 12.0, 8.0), BUILDING),
    Box((7.0, 1.3, SIDEWALK_TOP), (7.6, 1.9, 0.6), OBSTACLE),
    Box((15.0, -0.8, SIDEWALK_TOP), (15.3, -0.5, 1.0), OBSTACLE),
    Box((4.0, -4.0, 0), (8.5, -2.2, 1.5), OBSTACLE),
)


@dataclass(frozen=True)
class SyntheticFrame:
    rgb: np.ndarray  # H x W x 3 uint8, BGR
    depth: np.ndarray  # H x W float32 metres (camera z), 0 where nothing is hit (sky)
    semantic: np.ndarray  # H x W uint8 index into CLASSES
    traversability: np.ndarray  # H x W float32 in [0, 1]


@dataclass(frozen=True)
class SyntheticWalk:
    duration: float = 8.0
    fps: float = 10.0
    imu_rate: float = 200.0
    width: int = 320
    height: int = 240
    camera_height: float = 1.36
    speed: float = 1.3
    step_frequency: float = 1.8
    bob: float = 0.02
    sway: float = 0.03
    pitch_deg: float = 25.0
    lateral: float = 0.5  # the walker's y on the sidewalk

    @property
    def camera(self) -> CameraModel:
        focal = 0.6 * self.width
        return CameraModel(focal, focal, self.width / 2 - 0.5, self.height / 2 - 0.5, width=self.width, height=self.height)

    @property
    def frame_times(self) -> np.ndarray:
        return np.arange(round(self.duration * self.fps)) / self.fps

    def position(self, t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * self.step_frequency
        return np.stack([self.speed * t, self.lateral + self.sway * np.sin(w * t / 2),
                         SIDEWALK_TOP + self.camera_height + self.bob * np.sin(w * t)], axis=-1)

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * self.step_frequency
        return np.stack([np.zeros_like(t), -self.sway * (w / 2) ** 2 * np.sin(w * t / 2),
                         -self.bob * w**2 * np.sin(w * t)], axis=-1)

    def rotation(self, t: np.ndarray) -> np.ndarray:
        """Camera-to-world rotations: columns are the camera's right, down and forward axes in the world."""
        w = 2 * np.pi * self.step_frequency
        yaw = 0.03 * np.sin(w * t / 2)
        pitch = np.radians(self.pitch_deg) + 0.01 * np.sin(w * t)
        forward = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)], -1)
        right = np.stack([np.sin(yaw), -np.cos(yaw), np.zeros_like(t)], -1)
        down = np.cross(forward, right)
        return np.stack([right, down, forward], axis=-1)

    def poses(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return make_pose(self.rotation(t), self.position(t))

    def trajectory(self) -> Trajectory:
        times = self.frame_times
        return Trajectory(times, self.poses(times), np.array([0.0, 0.0, 1.0]), "synthetic walk")

    def imu(self) -> ImuSamples:
        """Exact specific force and body angular rate in the camera's axes (OpenCV convention)."""
        t = np.arange(round(self.duration * self.imu_rate)) / self.imu_rate
        rotation = self.rotation(t)
        accel = np.einsum("nji,nj->ni", rotation, self.acceleration(t) + np.array([0.0, 0.0, GRAVITY]))
        h = 1e-5
        step = Rotation.from_matrix(self.rotation(t - h)).inv() * Rotation.from_matrix(self.rotation(t + h))
        return ImuSamples(t, accel, step.as_rotvec() / (2 * h))

    def render(self, t: float) -> SyntheticFrame:
        """Ray-cast one frame at time t."""
        camera = self.camera
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        rays = camera.unproject(np.stack([u.ravel(), v.ravel()], 1))  # camera z = 1, so hit distance = depth
        pose = self.poses(np.array([t]))[0]
        origin, direction = pose[:3, 3], rays @ pose[:3, :3].T
        depth, points, label, normal_axis = _cast(origin, direction)
        rgb = _shade(points, label, normal_axis, direction)
        hit = np.isfinite(depth)
        shape = (self.height, self.width)
        return SyntheticFrame(
            rgb.reshape(*shape, 3),
            np.where(hit, depth, 0).astype(np.float32).reshape(shape),
            label.astype(np.uint8).reshape(shape),
            TRAVERSABILITY[label].reshape(shape),
        )

    def points(self, per_frame: int = 400, seed: int = 0) -> np.ndarray:
        """World points as structure from motion would give them (without its noise): `per_frame` random
        pixels of every frame with something in them (not sky), back-projected at their exact depth."""
        rng = np.random.default_rng(seed)
        camera, clouds = self.camera, []
        for t in self.frame_times:
            depth = self.render(t).depth
            v, u = np.nonzero(depth > 0)
            pick = rng.choice(len(v), size=min(per_frame, len(v)), replace=False)
            rays = camera.unproject(np.stack([u[pick], v[pick]], 1).astype(float)) * depth[v[pick], u[pick], None]
            pose = self.poses(np.array([t]))[0]
            clouds.append(rays @ pose[:3, :3].T + pose[:3, 3])
        return np.concatenate(clouds)

    def write(self, out: str | Path) -> Path:
        """images/, depth/ (uint16 mm), semantic/, traversability/ (uint8 = 255 * value), times.txt,
        trajectory.tum, camera.yaml (ORB-SLAM3 settings) and imu.csv."""
        from egotrav.io.calibration import Calibration, write_orbslam3

        out = Path(out)
        for folder in ("images", "depth", "semantic", "traversability"):
            (out / folder).mkdir(parents=True, exist_ok=True)
        for index, t in enumerate(self.frame_times):
            frame, name = self.render(t), f"{index:06d}.png"
            cv2.imwrite(str(out / "images" / name), frame.rgb)
            cv2.imwrite(str(out / "depth" / name), np.round(frame.depth * 1000).astype(np.uint16))
            cv2.imwrite(str(out / "semantic" / name), frame.semantic)
            cv2.imwrite(str(out / "traversability" / name), np.round(255 * frame.traversability).astype(np.uint8))
        (out / "times.txt").write_text("\n".join(f"{t:.6f}" for t in self.frame_times) + "\n")
        write_tum(out / "trajectory.tum", self.trajectory())
        write_orbslam3(out / "camera.yaml", Calibration(self.camera), fps=self.fps)
        write_imu_csv(out / "imu.csv", self.imu())
        return out


def _cast(origin: np.ndarray, direction: np.ndarray):
    """Nearest hit of each ray with the ground plane z = 0 or a box: distance (inf for sky), hit point
    (the origin for sky), class and the axis of the face's normal (0-2)."""
    count = len(direction)
    best = np.full(count, np.inf)
    label = np.full(count, VOID)
    axis = np.full(count, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        ground = np.where(direction[:, 2] < 0, -origin[2] / direction[:, 2], np.inf)
        best = np.where(ground > 1e-6, ground, np.inf)
        label = np.where(np.isfinite(best), GRASS, VOID)
        for box in BOXES:
            t_low = (np.array(box.low) - origin) / direction
            t_high = (np.array(box.high) - origin) / direction
            near = np.minimum(t_low, t_high)
            t_enter = near.max(axis=1)
            t_exit = np.maximum(t_low, t_high).min(axis=1)
            hit = (t_exit >= t_enter) & (t_enter > 1e-6) & (t_enter < best)
            best = np.where(hit, t_enter, best)
            label = np.where(hit, box.label, label)
            axis = np.where(hit, near.argmax(axis=1), axis)
    points = origin + np.where(np.isfinite(best), best, 0)[:, None] * direction
    x, y = points[:, 0], points[:, 1]
    on_ground = np.isfinite(best) & (label == GRASS)
    road = on_ground & (y > -8.2) & (y < -1.2)
    label = np.where(road, ROAD, label)
    crossing = road & (x > 10) & (x < 14) & (np.floor(y / 0.5) % 2 == 0)
    label = np.where(crossing, CROSSWALK, label)
    # The vertical faces of the raised sidewalk are kerb too.
    label = np.where((label == SIDEWALK) & (axis != 2), KERB, label)
    return best, points, label, axis


def _noise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Deterministic hash noise in [0, 1) per integer cell."""
    return np.modf(np.abs(np.sin(a * 12.9898 + b * 78.233)) * 43758.5453)[0]


def _shade(points: np.ndarray, label: np.ndarray, axis: np.ndarray, direction: np.ndarray) -> np.ndarray:
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    colour = COLOURS[label].copy()
    fine = _noise(np.floor(x / 0.04), np.floor(y / 0.04))
    texture = np.ones(len(label))
    texture = np.where(label == ROAD, 0.85 + 0.3 * fine, texture)
    texture = np.where(label == GRASS, 0.7 + 0.6 * fine, texture)
    tiles = (np.modf(x / 0.5)[0] % 1 < 0.05) | (np.modf(np.abs(y) / 0.5)[0] < 0.05)
    texture = np.where(label == SIDEWALK, np.where(tiles, 0.7, 0.95 + 0.1 * fine), texture)
    windows = (np.modf(x / 2.0)[0] % 1 > 0.6) & (np.modf(z / 2.0)[0] > 0.4)
    texture = np.where((label == BUILDING) & windows, 0.55, texture)
    light = np.array([0.45, 0.75, 0.9])[axis]  # faces lit by a high sun from the left
    elevation = direction[:, 2] / np.linalg.norm(direction, axis=1)
    shade = np.where(label == VOID, 0.8 + 0.2 * np.clip(elevation, 0, 1), light * texture)
    return np.clip(colour * shade[:, None], 0, 255).astype(np.uint8)


#: Ways `inject_failure` breaks a frame's footsteps, as annotation meets them on other people's video.
FAILURES = ("prompt_on_obstacle", "track_shifted", "track_behind_obstacle")


def inject_failure(steps, frame: SyntheticFrame, kind: str, rng: np.random.Generator):
    """A copy of a frame's FrameFootsteps broken on purpose, for checking the label confidence against
    exact truth. `prompt_on_obstacle`: one prompt (and its footstep) moves onto a random non-traversable
    pixel of the lower half of the frame, as a wrong footstep lands on it; `track_shifted`: the whole track
    moves sideways by a quarter of the frame, as a wrong pose or camera height puts it;
    `track_behind_obstacle`: the middle third of the track passes behind an obstacle in view (its pixels
    on the obstacle, its depths a metre beyond it), as when the walker went round it, and the prompts are
    sampled again (a frame without an obstacle in view gets `prompt_on_obstacle`)."""
    from dataclasses import replace

    from egotrav.geometry import farthest_point_sampling

    height, width = frame.semantic.shape
    pixels, prompts, depths = steps.pixels.copy(), steps.prompts.copy(), steps.depths.copy()
    keep = np.ones(len(pixels), bool)
    obstacle = np.argwhere(frame.semantic == OBSTACLE)
    if kind == "track_behind_obstacle" and len(obstacle) and len(pixels) >= 3:
        third = np.arange(len(pixels) // 3, 2 * len(pixels) // 3)
        spots = obstacle[rng.integers(len(obstacle), size=len(third))]
        pixels[third] = spots[:, ::-1].astype(float)
        depths[third] = frame.depth[spots[:, 0], spots[:, 1]] + 1.0
        prompts = pixels[farthest_point_sampling(pixels, len(prompts))]
    elif kind in ("prompt_on_obstacle", "track_behind_obstacle"):
        v, u = np.nonzero(TRAVERSABILITY[frame.semantic] == 0)
        low = v > height // 2
        pick = rng.integers(low.sum())
        moved = np.array([u[low][pick], v[low][pick]], float)
        which = rng.integers(len(prompts))
        pixels[np.argmin(np.linalg.norm(pixels - prompts[which], axis=1))] = moved
        prompts[which] = moved
    elif kind == "track_shifted":
        shift = np.array([width / 4 * rng.choice([-1, 1]), 0.0])
        pixels, prompts = pixels + shift, prompts + shift
        keep = (pixels[:, 0] >= 0) & (pixels[:, 0] < width)
        prompts[:, 0] = np.clip(prompts[:, 0], 0, width - 1)
    else:
        raise ValueError(f"kind must be one of {FAILURES}")
    return replace(steps, pixels=pixels[keep], prompts=prompts, depths=depths[keep], times=steps.times[keep])
