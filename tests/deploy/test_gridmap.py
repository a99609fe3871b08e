"""The grid map: points land in the right cells, the KITTI road is flat, kerbs are steps, the map moves."""

import numpy as np
import pytest

from egotrav.camera import CameraModel
from egotrav.config import MapConfig
from egotrav.deploy.mapfile import MapFile
from egotrav.deploy.gridmap import GridMap, geometric_traversability, ground_up, level_camera_pose
from egotrav.errors import InputError
from egotrav.io.calibration import read_calibration
from egotrav.io.depth import read_depth


def flat_ground_depth(camera: CameraModel, height: float, pose: np.ndarray, shape=(90, 160)) -> np.ndarray:
    """The exact depth image of a horizontal plane `height` below a camera with pose `pose` (NaN: sky)."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    rays = camera.unproject(np.stack([u.ravel(), v.ravel()], axis=1))
    down = -(rays @ pose[:3, :3].T)[:, 2]  # how fast each unit-depth ray falls
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(down > 1e-6, height / down, np.nan)
    return depth.reshape(shape).astype(np.float32)


CAMERA = CameraModel(80.0, 80.0, 79.5, 44.5)


def test_level_camera_looks_along_x_with_z_up():
    pose = level_camera_pose()
    assert np.allclose(pose[:3, :3] @ [0, 0, 1], [1, 0, 0])  # optical axis -> forward
    assert np.allclose(pose[:3, :3] @ [0, -1, 0], [0, 0, 1])  # image up -> z
    tilted = level_camera_pose(np.array([0.0, -np.cos(0.2), -np.sin(0.2)]))  # camera pitched 0.2 rad down
    assert np.allclose(tilted[:3, :3] @ [0, -np.cos(0.2), -np.sin(0.2)], [0, 0, 1])
    assert tilted[2, 2] == pytest.approx(-np.sin(0.2))  # its optical axis points down


def test_flat_ground_is_flat_and_fully_traversable():
    pose = level_camera_pose(np.array([0.0, -np.cos(0.3), -np.sin(0.3)]))
    depth = flat_ground_depth(CAMERA, 1.2, pose)
    grid = GridMap(MapConfig(size=8, resolution=0.05))
    assert grid.integrate(depth, CAMERA, pose) > 1000
    layers = grid.layers()
    seen = layers["observed"] > 0
    assert np.allclose(layers["elevation"][seen], -1.2, atol=1e-4)
    assert np.all(layers["geometric"][seen] > 0.99)
    unseen = ~np.isfinite(layers["step"])
    assert np.all(layers["geometric"][unseen] == MapConfig().unobserved_geometric)


def test_a_point_lands_in_its_cell_and_rows_run_along_x():
    grid = GridMap(MapConfig(size=4, resolution=0.1))
    depth = np.full((1, 1), 1.55, np.float32)
    camera = CameraModel(1.0, 1.0, 0.0, 0.0)  # its only pixel looks straight along the optical axis
    pose = level_camera_pose()
    pose[:3, 3] = [-0.5, 0.35, 0.0]
    grid.integrate(depth, camera, pose, semantic=np.full((1, 1), 0.8, np.float32))
    i, j = grid.grid.cell_of(np.array([[1.05, 0.35]]))[0]  # the point's cell, whose centre it is
    assert grid.count[i, j] == 1 and grid.count.sum() == 1
    assert grid.grid.position_of([i, j]) == pytest.approx([1.05, 0.35])
    assert grid.layers()["semantic"][i, j] == pytest.approx(0.8)


def test_step_and_slope_are_measured_against_their_limits():
    config = MapConfig(size=4, resolution=0.05, footprint_radius=0.2)
    elevation = np.zeros((80, 80), np.float32)
    elevation[40:] = 0.15  # a kerb across the map at row 40
    layers = geometric_traversability(elevation, 0.05, config)
    assert layers["step"][40, 40] == pytest.approx(0.15)
    assert layers["geometric"][40, 40] <= 1 - 0.15 / config.max_step + 1e-6  # the worst criterion decides
    assert layers["geometric"][10, 10] == pytest.approx(1.0)
    ramp = (np.arange(80, dtype=np.float32)[:, None] * 0.05 * np.tan(np.radians(15))).repeat(80, axis=1)
    sloped = geometric_traversability(ramp, 0.05, config)
    assert sloped["slope"][40, 40] == pytest.approx(15, abs=0.01)
    assert sloped["roughness"][40, 40] == pytest.approx(0, abs=1e-4)  # a plane is smooth however steep


def test_moving_keeps_what_stays_inside():
    grid = GridMap(MapConfig(size=2, resolution=0.1))
    grid.count[15, 10] = 3
    grid.move_to((0.5, 0.0))  # five cells forward
    assert grid.count[10, 10] == 3 and grid.count.sum() == 3
    grid.move_to((5.0, 0.0))
    assert grid.count.sum() == 0


@pytest.fixture(scope="module")
def kitti_map(data_dir):
    folder = data_dir / "kitti_depth"
    camera = read_calibration(folder / "intrinsics.txt").camera
    depth = read_depth(folder / "depth" / "0000000005.png", depth_scale=256)
    grid = GridMap(MapConfig(size=40, resolution=0.1))
    grid.integrate(depth, camera, level_camera_pose())
    return grid, grid.layers()


def test_kitti_road_is_flat_about_the_camera_height_below(kitti_map):
    grid, layers = kitti_map
    (i0, j0), (i1, j1) = grid.grid.cell_of(np.array([[8.0, -1.2], [16.0, 1.2]]))  # the lane ahead
    road = layers["elevation_mean"][i0:i1, j0:j1]
    assert -1.75 < np.nanmedian(road) < -1.5  # camera about 1.65 m above the road
    assert np.nanstd(road) < 0.05
    assert np.nanmedian(layers["geometric"][i0:i1, j0:j1]) > 0.7


def test_ground_plane_levels_the_camera_at_its_height(data_dir):
    folder = data_dir / "kitti_depth"
    camera = read_calibration(folder / "intrinsics.txt").camera
    depth = read_depth(folder / "depth" / "0000000005.png", depth_scale=256)
    up = ground_up(depth, camera, MapConfig())
    assert np.degrees(np.arccos(up @ [0, -1, 0])) < 3  # KITTI's camera is close to level
    grid = GridMap(MapConfig(size=40, resolution=0.1))
    grid.integrate(depth, camera, level_camera_pose(up))
    (i0, j0), (i1, j1) = grid.grid.cell_of(np.array([[8.0, -1.2], [16.0, 1.2]]))
    assert np.nanmedian(grid.layers()["elevation_mean"][i0:i1, j0:j1]) == pytest.approx(-1.65, abs=0.04)


def test_kitti_kerb_shows_as_a_step(kitti_map):
    grid, layers = kitti_map
    (i0, j0), (i1, j1) = grid.grid.cell_of(np.array([[8.0, -2.4], [14.0, -1.6]]))  # the kerb on the right
    (k0, l0), (k1, l1) = grid.grid.cell_of(np.array([[8.0, -0.8], [14.0, 0.8]]))
    kerb = np.nanmedian(layers["step"][i0:i1, j0:j1])
    lane = np.nanmedian(layers["step"][k0:k1, l0:l1])
    assert kerb > 0.1 and kerb > 2.5 * lane


def test_saved_map_reloads(tmp_path, kitti_map):
    grid, layers = kitti_map
    grid.save(tmp_path / "map.npz")
    loaded = MapFile.read(tmp_path)
    assert np.allclose(loaded.grid.origin, grid.grid.origin) and loaded.grid.resolution == 0.1
    assert np.array_equal(np.isnan(loaded["elevation"]), np.isnan(layers["elevation"]))
    assert {"elevation", "count", "geometric", "semantic"} <= set(loaded.layers)
    assert np.allclose(loaded.robot, [*grid.grid.centre, 0.0])  # no robot pose given: the centre, facing +x


def test_bad_semantic_sizes_are_one_sentence():
    grid = GridMap(MapConfig(size=2, resolution=0.1))
    with pytest.raises(InputError, match="traversability image is 3x2"):
        grid.integrate(np.ones((4, 4), np.float32), CAMERA, level_camera_pose(), semantic=np.ones((2, 3)))
