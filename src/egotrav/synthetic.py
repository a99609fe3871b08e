"""A procedural urban walk with exact ground truth, for tests and docs that need exact answers.

The world is z up; a walker goes along +x on a raised sidewalk between a grass verge (left) and a road
with a crosswalk (right), past a few box obstacles. The camera rides at `camera_height` above the
sidewalk with a head bob and a sway at step frequency, pitched down like a chest mount. Each frame is
ray-cast exactly against the ground plane and axis-aligned boxes, giving RGB, depth, semantic classes and
traversability, and the IMU comes from the analytic motion, so poses and IMU are exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.geometry import make_pose, rotations_to_rotvecs
from egotrav.io.imu import ImuSamples, write_imu_csv
from egotrav.io.trajectory import Trajectory, write_tum

CLASSES = ("void", "road", "sidewalk", "crosswalk", "grass", "kerb", "obstacle", "building")
VOID, ROAD, SIDEWALK, CROSSWALK, GRASS, KERB, OBSTACLE, BUILDING = range(len(CLASSES))
#: Ground-truth traversability for a pedestrian robot: sidewalk and crosswalk preferred, nothing else.
TRAVERSABILITY = np.array([0, 0, 1, 1, 0, 0, 0, 0], dtype=np.float32)
#: Base colours (BGR) per class.
COLOURS = np.array(
    [
        [235, 206, 135],
        [70, 70, 75],
        [170, 180, 185],
        [235, 235, 235],
        [60, 140, 70],
        [200, 200, 200],
        [40, 80, 140],
        [150, 190, 215],
    ],
    dtype=np.float32,
)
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
    """The straight walk along +x. The walker follows a path (`_centre`: a point, its direction and its
    curvature per metre walked), offset to its left by `lateral` plus the sway; subclasses change the path
    and the world (`boxes`, `_ground`)."""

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
    start: float = 0.0  # seconds into the walk of the first frame and IMU sample (a piece of a long walk)

    @property
    def camera(self) -> CameraModel:
        focal = 0.6 * self.width
        return CameraModel(
            focal, focal, self.width / 2 - 0.5, self.height / 2 - 0.5, width=self.width, height=self.height
        )

    @property
    def frame_times(self) -> np.ndarray:
        return self.start + np.arange(round(self.duration * self.fps)) / self.fps

    def _centre(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The path at `s` metres walked: points (n x 2), unit directions (n x 2), curvatures (left turns > 0)."""
        return np.stack([s, np.zeros_like(s)], -1), np.stack([np.ones_like(s), np.zeros_like(s)], -1), np.zeros_like(s)

    def position(self, t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * self.step_frequency
        point, direction, _ = self._centre(self.speed * t)
        offset = self.lateral + self.sway * np.sin(w * t / 2)
        left = np.stack([-direction[:, 1], direction[:, 0]], -1)
        return np.column_stack(
            [point + offset[:, None] * left, SIDEWALK_TOP + self.camera_height + self.bob * np.sin(w * t)]
        )

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        """d2/dt2 of centre + a(t) left(s(t)): on a path of curvature k at speed v, dT/dt = k v left and
        dleft/dt = -k v T, so the centripetal k v^2 (1 - k a) and the Coriolis-like -2 a' k v T join a'' left."""
        w, v = 2 * np.pi * self.step_frequency, self.speed
        _, direction, k = self._centre(v * t)
        left = np.stack([-direction[:, 1], direction[:, 0]], -1)
        a = self.lateral + self.sway * np.sin(w * t / 2)
        da, dda = self.sway * (w / 2) * np.cos(w * t / 2), -self.sway * (w / 2) ** 2 * np.sin(w * t / 2)
        horizontal = (k * v**2 * (1 - k * a) + dda)[:, None] * left - (2 * da * k * v)[:, None] * direction
        return np.column_stack([horizontal, -self.bob * w**2 * np.sin(w * t)])

    def rotation(self, t: np.ndarray) -> np.ndarray:
        """Camera-to-world rotations: columns are the camera's right, down and forward axes in the world."""
        w = 2 * np.pi * self.step_frequency
        _, direction, _ = self._centre(self.speed * t)
        yaw = np.arctan2(direction[:, 1], direction[:, 0]) + 0.03 * np.sin(w * t / 2)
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
        t = self.start + np.arange(round(self.duration * self.imu_rate)) / self.imu_rate
        rotation = self.rotation(t)
        accel = np.einsum("nji,nj->ni", rotation, self.acceleration(t) + np.array([0.0, 0.0, GRAVITY]))
        h = 1e-5
        step = np.swapaxes(self.rotation(t - h), -1, -2) @ self.rotation(t + h)
        return ImuSamples(t, accel, rotations_to_rotvecs(step) / (2 * h))

    def boxes(self, origin: np.ndarray) -> tuple[Box, ...]:
        """The boxes a camera at `origin` may see."""
        return BOXES

    def _ground(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The class of the ground (z = 0) at x, y: a road with a crosswalk at x in [10, 14], grass beyond."""
        road = (y > -8.2) & (y < -1.2)
        crossing = road & (x > 10) & (x < 14) & (np.floor(y / 0.5) % 2 == 0)
        return np.where(crossing, CROSSWALK, np.where(road, ROAD, GRASS))

    #: Facades with brick-like noise and windows of varying shade, textured obstacles: what a long walk's
    #: structure from motion needs to track; the straight walk keeps its plain look (its tests' numbers).
    detail = False

    def render(self, t: float) -> SyntheticFrame:
        """Ray-cast one frame at time t."""
        camera = self.camera
        u, v = np.meshgrid(np.arange(self.width), np.arange(self.height))
        rays = camera.unproject(np.stack([u.ravel(), v.ravel()], 1))  # camera z = 1, so hit distance = depth
        pose = self.poses(np.array([t]))[0]
        origin, direction = pose[:3, 3], rays @ pose[:3, :3].T
        boxes = self.boxes(origin)
        nearby = [_rays_near(box, pose, camera) for box in boxes]
        depth, points, label, normal_axis = _cast(origin, direction, boxes, nearby)
        on_ground = label == GRASS
        label[on_ground] = self._ground(points[on_ground, 0], points[on_ground, 1])
        rgb = _shade(points, label, normal_axis, direction, self.detail)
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

    def write(self, out: str | Path, video: bool = False) -> Path:
        """images/, depth/ (uint16 mm), semantic/, traversability/ (uint8 = 255 * value), times.txt,
        trajectory.tum, camera.yaml (ORB-SLAM3 settings) and imu.csv. `video`: the frames as walk.mp4
        (H.264, rendered one at a time: a long walk in little memory and disk) instead of the four folders."""
        from egotrav.io.calibration import Calibration, write_orbslam3
        from egotrav.io.video import write_video

        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if video:
            write_video((self.render(t).rgb for t in self.frame_times), out / "walk.mp4", self.fps)
        else:
            for folder in ("images", "depth", "semantic", "traversability"):
                (out / folder).mkdir(exist_ok=True)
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

    def write_bag(self, path: str | Path) -> Path:
        """The walk as a ROS 2 bag, as a robot records it and `egotrav poses` reads it (`--image-topic
        /camera/image/compressed --imu-topic /imu/data`): JPEG frames in the camera's optical frame and the
        IMU in its own frame, mounted in the camera's axes (said on /tf_static)."""
        from egotrav.io.rosbag import MapBagWriter

        with MapBagWriter(path) as bag:
            bag.transform(self.start, "camera_optical", "imu_link", np.eye(4), topic="/tf_static")
            bag.imu("/imu/data", self.imu(), "imu_link")
            for t in self.frame_times:
                bag.colour_image("/camera/image/compressed", t, "camera_optical", self.render(t).rgb)
        return Path(path)


@dataclass(frozen=True)
class CityBlockLoop(SyntheticWalk):
    """A walk counter-clockwise round a city block on its sidewalk, the building on the left: one lap of the
    default block (226 x 160 m) at 1.3 m/s takes ten minutes. Around it a road with a mid-block crosswalk on
    each side and parked cars, across the road another sidewalk and a row of buildings, along the kerb a
    bollard or a planter every 12 m. Rendering keeps only the boxes within `view_m` of the camera."""

    duration: float = 600.0
    block: tuple[float, float] = (226.0, 160.0)  # the building's footprint, x by y, from the origin
    sidewalk: float = 3.0  # metres of sidewalk round the block (and across the road)
    road: float = 8.0
    walk_offset: float = 1.5  # the walker's distance from the facade
    corner_radius: float = 2.0
    lateral: float = 0.0
    view_m: float = 50.0
    detail = True

    @property
    def path_length(self) -> float:
        """Metres in one lap."""
        width, depth = self.block
        straight = 2 * (width + depth) + 8 * (self.walk_offset - self.corner_radius)
        return straight + 2 * np.pi * self.corner_radius

    @property
    def lap_seconds(self) -> float:
        return self.path_length / self.speed

    def _centre(self, s: np.ndarray):
        """The rounded rectangle `walk_offset` off the facade, starting halfway along its south side heading
        east: four straights and four quarter-circle left turns."""
        width, depth = self.block
        d, r = self.walk_offset, self.corner_radius
        sides = np.array([width, depth, width, depth]) + 2 * d - 2 * r
        arc = np.pi * r / 2
        lengths = np.ravel(np.column_stack([sides, np.full(4, arc)]))  # straight, turn, straight, turn ...
        ends = np.cumsum(lengths)
        s = np.mod(np.asarray(s, float) + sides[0] / 2, ends[-1])
        piece = np.minimum(np.searchsorted(ends, s, side="right"), 7)
        along = s - (ends - lengths)[piece]
        side = piece // 2
        heading = side * np.pi / 2
        corners = np.array([[-d + r, -d], [width + d, -d + r], [width + d - r, depth + d], [-d, depth + d - r]])
        unit = np.stack([np.cos(heading), np.sin(heading)], -1)
        left = np.stack([-unit[:, 1], unit[:, 0]], -1)
        turning = piece % 2 == 1
        # A turn starts where its side's straight ends, its centre r to the left of it.
        start = corners[side] + np.where(turning, sides[side], 0)[:, None] * unit
        angle = np.where(turning, along / r, 0.0)
        turned = np.stack([np.cos(heading + angle), np.sin(heading + angle)], -1)
        turned_left = np.stack([-turned[:, 1], turned[:, 0]], -1)
        point = np.where(turning[:, None], start + r * left - r * turned_left, start + along[:, None] * unit)
        return point, turned, np.where(turning, 1.0 / r, 0.0)

    @cached_property
    def _world(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every box's low and high corners and class."""
        width, depth = self.block
        side, road = self.sidewalk, self.road
        outer, far = side + road, side + road + side
        boxes = [
            ((0, 0, 0), (width, depth, 15.0), BUILDING),
            ((-side, -side, 0), (width + side, depth + side, SIDEWALK_TOP), SIDEWALK),
        ]
        # Across the road: a sidewalk strip and a row of buildings on each of the four sides.
        for low, high in (
            ((-far, -far), (width + far, -outer)),
            ((-far, depth + outer), (width + far, depth + far)),
            ((-far, -outer), (-outer, depth + outer)),
            ((width + outer, -outer), (width + far, depth + outer)),
        ):
            boxes.append(((low[0], low[1], 0), (high[0], high[1], SIDEWALK_TOP), SIDEWALK))
        gap = far + 12
        for low, high in (
            ((-gap, -gap), (width + gap, -far)),
            ((-gap, depth + far), (width + gap, depth + gap)),
            ((-gap, -far), (-far, depth + far)),
            ((width + far, -far), (width + gap, depth + far)),
        ):
            boxes.append(((low[0], low[1], 0), (high[0], high[1], 12.0), BUILDING))
        # Along each side: by the kerb every 12 m a bollard or a planter; on the road, parked cars (a gap every
        # third, none near the corners).
        for corner_xy, heading_xy, length in (
            ((0, 0), (1, 0), width),
            ((width, 0), (0, 1), depth),
            ((width, depth), (-1, 0), width),
            ((0, depth), (0, -1), depth),
        ):
            corner, heading = np.array(corner_xy, float), np.array(heading_xy, float)
            outward = np.array([heading[1], -heading[0]])
            for index, u in enumerate(np.arange(6.0, length, 12.0)):
                radius, tall = (0.1, 1.0) if index % 2 == 0 else (0.4, 0.6)
                post = corner + u * heading + (side - 0.5) * outward
                boxes.append(((*(post - radius), SIDEWALK_TOP), (*(post + radius), SIDEWALK_TOP + tall), OBSTACLE))
            for index, u in enumerate(np.arange(12.5, length - 8, 25.0)):
                if index % 3 != 2:
                    car, extent = corner + u * heading + (side + 1.3) * outward, np.abs(2.25 * heading + 0.9 * outward)
                    boxes.append(((*(car - extent), 0.0), (*(car + extent), 1.5), OBSTACLE))
        lows = np.array([b[0] for b in boxes], float)
        highs = np.array([b[1] for b in boxes], float)
        return lows, highs, np.array([b[2] for b in boxes])

    def boxes(self, origin: np.ndarray) -> tuple[Box, ...]:
        low, high, label = self._world
        distance = np.linalg.norm(np.maximum(np.maximum(low - origin, origin - high), 0), axis=1)
        return tuple(Box(tuple(low[i]), tuple(high[i]), int(label[i])) for i in np.nonzero(distance < self.view_m)[0])

    def _ground(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Road between the block's sidewalk and the one across, striped across the middle of each side."""
        width, depth = self.block
        side, outer = self.sidewalk, self.sidewalk + self.road
        road = (x > -outer) & (x < width + outer) & (y > -outer) & (y < depth + outer)
        across_x = (np.abs(x - width / 2) < 2) & ((y < -side) | (y > depth + side))
        across_y = (np.abs(y - depth / 2) < 2) & ((x < -side) | (x > width + side))
        stripes = (across_x & (np.floor(y / 0.5) % 2 == 0)) | (across_y & (np.floor(x / 0.5) % 2 == 0))
        return np.where(road & stripes, CROSSWALK, np.where(road, ROAD, GRASS))


def _rays_near(box: Box, pose: np.ndarray, camera: CameraModel) -> np.ndarray | None:
    """The indices (row-major pixels) of the rays that can hit `box`: those in the pixel rectangle round the
    projection of its part in front of the camera (its corners there and where its edges cross the plane
    just in front), with a pixel's margin."""
    corners = np.array(
        [
            [x, y, z]
            for x in (box.low[0], box.high[0])
            for y in (box.low[1], box.high[1])
            for z in (box.low[2], box.high[2])
        ]
    )
    local = (corners - pose[:3, 3]) @ pose[:3, :3]
    near = 1e-3
    front = local[:, 2] > near
    if not front.any():
        return np.empty(0, int)
    ends = np.array([(a, a | bit) for a in range(8) for bit in (1, 2, 4) if not a & bit])  # the 12 edges
    crossing = ends[front[ends[:, 0]] != front[ends[:, 1]]]
    a, b = local[crossing[:, 0]], local[crossing[:, 1]]
    local = np.concatenate([local[front], a + ((near - a[:, 2]) / (b[:, 2] - a[:, 2]))[:, None] * (b - a)])
    u = camera.fx * local[:, 0] / local[:, 2] + camera.cx
    v = camera.fy * local[:, 1] / local[:, 2] + camera.cy
    width, height = camera.size
    columns = np.arange(max(0, int(np.floor(u.min())) - 1), min(width, int(np.ceil(u.max())) + 2))
    rows = np.arange(max(0, int(np.floor(v.min())) - 1), min(height, int(np.ceil(v.max())) + 2))
    return (rows[:, None] * width + columns[None, :]).ravel()


def _cast(origin: np.ndarray, direction: np.ndarray, boxes: tuple[Box, ...], candidates: list | None = None):
    """Nearest hit of each ray with the ground plane z = 0 or a box: distance (inf for sky), hit point
    (the origin for sky), class (GRASS for the ground, to be told apart by the caller) and the axis of the
    face's normal (0-2). `candidates`: per box, the indices of the rays that can hit it (None: all)."""
    count = len(direction)
    axis = np.full(count, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = [np.ascontiguousarray(1.0 / direction[:, i]) for i in range(3)]  # per axis: fast elementwise
        ground = np.where(direction[:, 2] < 0, -origin[2] * inverse[2], np.inf)
        best = np.where(ground > 1e-6, ground, np.inf)
        label = np.where(np.isfinite(best), GRASS, VOID)
        for box, rays in zip(boxes, candidates or [None] * len(boxes), strict=True):
            rays = slice(None) if rays is None else rays
            slabs = [
                ((low - o) * inv[rays], (high - o) * inv[rays])
                for low, high, o, inv in zip(box.low, box.high, origin, inverse, strict=True)
            ]
            near = [np.minimum(a, b) for a, b in slabs]
            t_enter = np.maximum(np.maximum(near[0], near[1]), near[2])
            t_exit = np.minimum(np.minimum(*(np.maximum(a, b) for a, b in slabs[:2])), np.maximum(*slabs[2]))
            hit = (t_exit >= t_enter) & (t_enter > 1e-6) & (t_enter < best[rays])
            if not hit.any():
                continue
            best[rays] = np.where(hit, t_enter, best[rays])
            label[rays] = np.where(hit, box.label, label[rays])
            entered = np.where(near[0] == t_enter, 0, np.where(near[1] == t_enter, 1, 2))
            axis[rays] = np.where(hit, entered, axis[rays])
    points = origin + np.where(np.isfinite(best), best, 0)[:, None] * direction
    # The vertical faces of the raised sidewalk are kerb too.
    label = np.where((label == SIDEWALK) & (axis != 2), KERB, label)
    return best, points, label, axis


def _noise(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Deterministic hash noise in [0, 1) per integer cell."""
    return np.modf(np.abs(np.sin(a * 12.9898 + b * 78.233)) * 43758.5453)[0]


def _shade(
    points: np.ndarray, label: np.ndarray, axis: np.ndarray, direction: np.ndarray, detail: bool = False
) -> np.ndarray:
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    colour = COLOURS[label].copy()
    fine = _noise(np.floor(x / 0.04), np.floor(y / 0.04))
    texture = np.ones(len(label))
    texture = np.where(label == ROAD, 0.85 + 0.3 * fine, texture)
    texture = np.where(label == GRASS, 0.7 + 0.6 * fine, texture)
    tiles = (np.modf(x / 0.5)[0] % 1 < 0.05) | (np.modf(np.abs(y) / 0.5)[0] < 0.05)
    texture = np.where(label == SIDEWALK, np.where(tiles, 0.7, 0.95 + 0.1 * fine), texture)
    if detail:
        along = np.where(axis == 0, y, x)  # across a vertical face
        windows = (np.modf(along / 2.0)[0] % 1 > 0.6) & (np.modf(z / 2.0)[0] > 0.4)
        patches = _noise(np.floor(x / 0.5), np.floor(y / 0.5))
        texture = np.where(label == ROAD, 0.75 + 0.15 * fine + 0.2 * patches, texture)
        texture = np.where((label == SIDEWALK) & ~tiles, 0.85 + 0.05 * fine + 0.15 * patches, texture)
        bricks = 0.8 + 0.3 * _noise(np.floor(along / 0.3), np.floor(z / 0.15))
        panes = 0.3 + 0.35 * _noise(np.floor(along / 2.0), np.floor(z / 2.0))
        texture = np.where(label == BUILDING, np.where(windows, panes, bricks), texture)
        texture = np.where(label == OBSTACLE, 0.6 + 0.6 * _noise(np.floor(along / 0.1), np.floor(z / 0.1)), texture)
    else:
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
