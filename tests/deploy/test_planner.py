"""RRT* on cost grids: it avoids obstacles, follows the semantic layer, and comes near the grid optimum."""

import numpy as np
import pytest

from egotrav.config import PlanConfig
from egotrav.deploy.mapfile import Grid, MapFile
from egotrav.deploy.planner import CostField, goal_ahead, grid_optimum, plan_path
from egotrav.errors import InputError

RESOLUTION = 0.05


def layers(geometric: np.ndarray, semantic: np.ndarray) -> MapFile:
    layers = {"geometric": geometric.astype(np.float32), "semantic": semantic.astype(np.float32)}
    return MapFile(Grid(geometric.shape[0], RESOLUTION, np.zeros(2)), layers, np.zeros(3))


def road_and_sidewalk() -> MapFile:
    """A 10 m x 10 m flat map: road (0.25) where y < 6 m, sidewalk (1) from 6 m to 8 m, grass (0) beyond."""
    semantic = np.full((200, 200), 0.25)
    semantic[:, 120:160] = 1.0
    semantic[:, 160:] = 0.0
    return layers(np.ones((200, 200)), semantic)


def on_sidewalk(path: np.ndarray) -> float:
    """The share of a path's samples on the sidewalk band."""
    dense = np.concatenate([np.linspace(a, b, 50) for a, b in zip(path[:-1], path[1:])])
    return float(np.mean((dense[:, 1] >= 6.0) & (dense[:, 1] < 8.0)))


def test_motion_cost_integrates_the_layers():
    field = CostField(road_and_sidewalk(), PlanConfig(w_length=1, w_geometric=2, w_semantic=4))
    assert field.motion_cost((1.0, 2.0), (5.0, 2.0)) == pytest.approx(4 * (1 + 4 * 0.75), rel=1e-6)
    assert field.motion_cost((1.0, 7.0), (5.0, 7.0)) == pytest.approx(4.0, rel=1e-6)
    terms = field.path_terms(np.array([[1.0, 2.0], [5.0, 2.0], [5.0, 7.0]]))
    assert terms["length"] == pytest.approx(9.0)
    assert terms["geometric_cost"] == pytest.approx(0.0)


def test_the_path_takes_the_sidewalk_when_the_semantic_layer_prefers_it():
    start, goal = np.array([0.5, 5.0]), np.array([9.5, 5.0])  # both on the road, 1 m from the sidewalk
    with_semantics = plan_path(road_and_sidewalk(), start, goal, PlanConfig())
    without = plan_path(road_and_sidewalk(), start, goal, PlanConfig(w_semantic=0.0))
    assert with_semantics.solved and without.solved
    # Measured over OMPL seeds 1-6 at the default 200 iterations (the seed a test meets depends on the plans
    # its process made before): 0.69-0.76 on the sidewalk with the semantic layer, 0.0 without, and a
    # straight length of 9.009-9.092 m for 9 m. The bounds sit outside that spread.
    assert on_sidewalk(with_semantics.path) > 0.6
    assert on_sidewalk(without.path) < 0.05
    assert without.length == pytest.approx(9.0, rel=0.05)
    assert np.allclose(with_semantics.path[0], start) and np.allclose(with_semantics.path[-1], goal)


def test_obstacles_are_avoided_and_rrt_star_nears_the_grid_optimum():
    geometric = np.ones((200, 200))
    geometric[90:110, 40:160] = 0.0  # a wall across the way
    grid = layers(geometric, np.ones((200, 200)))
    start, goal = np.array([1.0, 5.0]), np.array([9.0, 5.0])
    optimum = grid_optimum(grid, start, goal, PlanConfig())
    plan = plan_path(grid, start, goal, PlanConfig())
    field = CostField(grid, PlanConfig())
    dense = np.concatenate([np.linspace(a, b, 200) for a, b in zip(plan.path[:-1], plan.path[1:])])
    assert all(field.valid[field.cell(x, y)] for x, y in dense)  # no point of the path in an obstacle cell
    assert plan.cost < 1.10 * optimum.cost  # 1.008-1.043 over OMPL seeds 1-6 at 200 iterations
    assert optimum.length > 9.0  # the wall forces a detour


def test_endpoints_and_unreachable_goals_are_reported():
    geometric = np.ones((200, 200))
    geometric[100:104, :] = 0.0  # a wall from side to side
    grid = layers(geometric, np.ones((200, 200)))
    with pytest.raises(InputError, match="outside the map"):
        plan_path(grid, np.array([1.0, 1.0]), np.array([20.0, 1.0]), PlanConfig())
    with pytest.raises(InputError, match="untraversable cell"):
        plan_path(grid, np.array([1.0, 1.0]), np.array([5.1, 1.0]), PlanConfig())
    plan = plan_path(grid, np.array([1.0, 1.0]), np.array([9.0, 1.0]), PlanConfig(iterations=300))
    assert not plan.solved and len(plan.path) == 0 and plan.iterations == 300
    assert not grid_optimum(grid, np.array([1.0, 1.0]), np.array([9.0, 1.0]), PlanConfig()).solved


def test_a_plan_is_budgeted_in_iterations_and_a_time_cap_says_it_cut_the_plan_short():
    grid, start, goal = road_and_sidewalk(), np.array([0.5, 5.0]), np.array([9.5, 5.0])
    plan = plan_path(grid, start, goal, PlanConfig(iterations=400))
    assert plan.iterations == 400 and not plan.cut_short
    capped = plan_path(grid, start, goal, PlanConfig(iterations=10**9, time_budget_s=0.05))
    assert capped.cut_short and capped.iterations < 10**9


def test_goal_ahead_turns_by_the_yaw():
    assert goal_ahead(np.array([1.0, 2.0]), 0.0, 4.0, 0.0) == pytest.approx([5.0, 2.0])
    assert goal_ahead(np.array([0.0, 0.0]), np.pi / 2, 4.0, -np.pi / 2) == pytest.approx([4.0, 0.0])
