"""The scene's points against one frame: footsteps hidden behind things, pixels that are not the ground."""

import numpy as np

from egotrav.annotate import scene
from egotrav.annotate.footsteps import FrameFootsteps
from egotrav.camera import CameraModel
from egotrav.config import SceneConfig
from egotrav.synthetic import OBSTACLE, SyntheticWalk

UP = np.array([0.0, 0.0, 1.0])


def view(pixels, depths, heights):
    return scene.PointsInView(np.array(pixels, float), np.array(depths, float), np.array(heights, float))


def test_points_in_view_are_in_front_inside_and_near_with_their_heights():
    camera = CameraModel(100, 100, 50, 50, width=100, height=100)
    level = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]])  # looking along +y, 1.5 m up
    points = np.array([[0.0, 5, 1.5], [0, 5, 0.2], [0, -5, 1.5], [50, 5, 1.5], [0, 40, 1.5]])
    seen = scene.points_in_view(points, level, camera, UP, 0.0, SceneConfig())
    assert seen.depths.tolist() == [5, 5]  # behind, outside the image and beyond max_depth_m are left out
    assert np.allclose(seen.heights, [1.5, 0.2]) and np.allclose(seen.pixels[0], [50, 50])


def test_a_footstep_is_hidden_only_by_enough_points_well_in_front_of_it_and_above_the_ground():
    config = SceneConfig(occlusion_radius=0.05, occlusion_min_points=2, occlusion_margin_m=0.5)
    footsteps, depths = np.array([[50.0, 50]]), np.array([5.0])
    hidden = [view([[50, 50], [51, 50]], [2, 2], [0.6, 0.6])]
    kept = [view([[50, 50]], [2], [0.6]),  # one point only
            view([[50, 50], [51, 50]], [4.8, 4.8], [0.6, 0.6]),  # not far enough in front
            view([[50, 50], [51, 50]], [2, 2], [0.05, 0.05]),  # on the ground
            view([[70, 50], [71, 50]], [2, 2], [0.6, 0.6])]  # beside the footstep
    assert all(scene.hidden_footsteps(footsteps, depths, v, 100, config).tolist() == [True] for v in hidden)
    assert all(scene.hidden_footsteps(footsteps, depths, v, 100, config).tolist() == [False] for v in kept)


def test_off_ground_pixels_need_several_points_above_the_ground():
    config = SceneConfig(off_ground_radius=0.05, off_ground_min_points=2, off_ground_height_m=0.3)
    mask = scene.off_ground_mask(view([[20, 20], [22, 20], [70, 70], [40, 40], [42, 40]], [3] * 5,
                                      [0.5, 0.5, 0.5, 0.1, 0.1]), (100, 100), config)
    assert mask[20, 21] and not mask[70, 70] and not mask[40, 41]  # a lone point, and points on the ground


def test_hidden_footsteps_leave_the_prompts():
    steps = FrameFootsteps(0, 0.0, np.array([[1.0, 1], [2, 2], [3, 3], [4, 4]]), np.ones(4), np.arange(4.0),
                           np.array([[1.0, 1], [4, 4]]), 0.0)
    kept = steps.without(np.array([False, False, False, True]), 2)
    assert kept.pixels.tolist() == [[1, 1], [2, 2], [3, 3]] and kept.occluded.tolist() == [[4, 4]]
    assert [4, 4] not in kept.prompts.tolist() and len(kept.prompts) == 2


def test_on_the_synthetic_walk_footsteps_behind_obstacles_are_hidden_and_on_the_sidewalk_not():
    """The walk's scene points stand in for SfM points: a footstep 1 m behind an obstacle's visible surface
    is hidden in most cases, one on the sidewalk almost never."""
    walk = SyntheticWalk(duration=4.0, fps=5.0)
    points, config = walk.points(), SceneConfig()
    behind, open_ground = [], []
    for t in walk.frame_times[::4]:
        frame, pose = walk.render(t), walk.poses(np.array([t]))[0]
        seen = scene.points_in_view(points, pose, walk.camera, UP, 0.12, config)
        for mask, extra, found in ((frame.semantic == OBSTACLE, 1.0, behind), (frame.traversability > 0.5, 0.0, open_ground)):
            spots = np.argwhere(mask)[::97]
            found += scene.hidden_footsteps(spots[:, ::-1].astype(float), frame.depth[mask][::97] + extra, seen,
                                            walk.width, config).tolist()
    assert np.mean(behind) > 0.7 and np.mean(open_ground) < 0.02, (np.mean(behind), np.mean(open_ground))


def test_a_depth_image_hides_footsteps_behind_obstacles_and_not_on_the_sidewalk():
    walk = SyntheticWalk(duration=1.0, fps=5.0)
    frame = walk.render(walk.frame_times[2])
    depth = np.where(frame.depth > 0, frame.depth, np.nan)
    obstacle, sidewalk = np.argwhere(frame.semantic == OBSTACLE)[::53], np.argwhere(frame.traversability > 0.5)[::53]
    behind = scene.hidden_by_depth(obstacle[:, ::-1].astype(float), depth[tuple(obstacle.T)] + 1.0, depth, SceneConfig())
    on_path = scene.hidden_by_depth(sidewalk[:, ::-1].astype(float), depth[tuple(sidewalk.T)], depth, SceneConfig())
    assert behind.mean() > 0.9 and not on_path.any(), (behind.mean(), on_path.mean())
    unknown = scene.hidden_by_depth(np.array([[5.0, 5]]), np.array([9.0]), np.full_like(depth, np.nan), SceneConfig())
    assert unknown.tolist() == [False]
