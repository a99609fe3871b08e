"""Paths over the grid map: OMPL's RRT* with a cost of length, geometric and semantic traversability.

A motion's cost is w_length * length + the integral along it of
w_geometric * (1 - geometric) + w_semantic * (1 - semantic), sampled every half cell. Cells whose geometric
traversability is below `geometric_limit` are obstacles. `grid_optimum` runs Dijkstra over the same cost
on the 8-connected grid, the reference the planner benchmark holds RRT* against.

OMPL's Python traps (see DEVELOPERS.md): the validity checker must return a Python bool, and a custom cost
must override `motionCost` of an `OptimizationObjective` subclass (OMPL never calls a `stateCost`
override).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass
from functools import lru_cache

import cv2
import numpy as np

from egotrav.config import PlanConfig
from egotrav.deploy.mapfile import MapFile
from egotrav.errors import InputError


@dataclass
class Plan:
    """A planned path (N x 2, map frame, metres) and what it costs."""

    path: np.ndarray
    solved: bool
    cost: float
    length: float
    geometric_cost: float
    semantic_cost: float
    time_s: float
    planner: str
    iterations: int = 0  # RRT*'s samples; 0 for the grid search
    cut_short: bool = False  # the time cap stopped RRT* before its iterations

    def summary(self) -> dict:
        numbers = asdict(self)
        numbers.pop("path")
        return {key: round(value, 4) if isinstance(value, float) else value for key, value in numbers.items()}


class CostField:
    """The per-cell costs of a map and line integrals over them."""

    def __init__(self, saved: MapFile, config: PlanConfig):
        self.grid, self.config = saved.grid, config
        self.resolution, self.origin, self.cells = self.grid.resolution, self.grid.origin, self.grid.cells
        self.geometric_penalty = (1 - saved["geometric"]).astype(np.float64)
        self.semantic_penalty = (1 - saved["semantic"]).astype(np.float64)
        self.valid = saved["geometric"] >= config.geometric_limit
        # States the planner may use: cells whose 8 neighbours are valid too. OMPL checks a motion every half
        # cell, so any point of a motion is within a quarter cell of a checked state, in its cell or a
        # neighbour: a motion between clear states never enters an obstacle cell, not even at a corner.
        self.clear = cv2.erode(
            self.valid.astype(np.uint8), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=1
        ).astype(bool)  # beyond the map's edge counts as valid: the bounds, not the erosion, keep states inside
        self.endpoints: set[tuple[int, int]] = set()  # start and goal cells, allowed when merely valid
        self.per_metre = config.w_geometric * self.geometric_penalty + config.w_semantic * self.semantic_penalty
        self.bounds = self.grid.bounds

    def cell(self, x: float, y: float) -> tuple[int, int]:
        i, j = self.grid.cell_of((x, y))
        return int(i), int(j)

    def is_valid(self, x: float, y: float) -> bool:
        """Whether the planner may use the state (x, y): inside the map and clear (see __init__)."""
        i, j = self.cell(x, y)
        if not (0 <= i < self.cells and 0 <= j < self.cells):
            return False
        return bool(self.clear[i, j] or (self.valid[i, j] and (i, j) in self.endpoints))

    def _samples(self, a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """The length of segment a-b and the cells of its samples, one every half cell (both ends inside); the
        cell formula of Grid.cell_of, inlined because OMPL calls this for every motion it weighs."""
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        t = self._fractions(max(2, int(2 * length / self.resolution) + 1))
        i = ((a[0] - self.origin[0] + t * (b[0] - a[0])) / self.resolution + 0.5).astype(np.int64)
        j = ((a[1] - self.origin[1] + t * (b[1] - a[1])) / self.resolution + 0.5).astype(np.int64)
        return length, np.minimum(i, self.cells - 1), np.minimum(j, self.cells - 1)

    @staticmethod
    @lru_cache(maxsize=4096)
    def _fractions(count: int) -> np.ndarray:
        return (np.arange(count) + 0.5) / count

    def motion_cost(self, a, b) -> float:
        length, i, j = self._samples(a, b)
        return self.config.w_length * length + length * float(self.per_metre[i, j].mean())

    def path_terms(self, path: np.ndarray) -> dict[str, float]:
        """Length and the two traversability integrals of a polyline, and its total cost."""
        length = geometric = semantic = 0.0
        for a, b in zip(path[:-1], path[1:], strict=False):
            step, i, j = self._samples(a, b)
            length += step
            geometric += step * float(self.geometric_penalty[i, j].mean())
            semantic += step * float(self.semantic_penalty[i, j].mean())
        cost = self.config.w_length * length + self.config.w_geometric * geometric + self.config.w_semantic * semantic
        return {"cost": cost, "length": length, "geometric_cost": geometric, "semantic_cost": semantic}

    def check_endpoint(self, xy: np.ndarray, what: str) -> None:
        i, j = self.cell(*xy)
        if not (0 <= i < self.cells and 0 <= j < self.cells):
            low, high = self.bounds
            raise InputError(
                f"the {what} ({xy[0]:.2f}, {xy[1]:.2f}) m is outside the map, which spans x "
                f"{low[0]:.2f}..{high[0]:.2f} m and y {low[1]:.2f}..{high[1]:.2f} m"
            )
        if not self.valid[i, j]:
            raise InputError(
                f"the {what} ({xy[0]:.2f}, {xy[1]:.2f}) m lies in an untraversable cell (geometric "
                f"traversability {1 - self.geometric_penalty[i, j]:.2f} < {self.config.geometric_limit})"
            )


_SEEDED: list[int] = []


def _seed_once(ou, seed: int) -> None:
    """OMPL accepts a seed only before its first random number, so only a process's first plan repeats."""
    if not _SEEDED:
        ou.RNG.setSeed(seed)
        _SEEDED.append(seed)


def goal_ahead(start: np.ndarray, heading: float, distance: float, yaw: float) -> np.ndarray:
    """The waypoint `distance` metres ahead of a robot at `start` facing `heading`, turned by `yaw` (radians)."""
    angle = heading + yaw
    return np.asarray(start, float) + distance * np.array([math.cos(angle), math.sin(angle)])


def plan_path(saved: MapFile, start: np.ndarray, goal: np.ndarray, config: PlanConfig) -> Plan:
    """RRT* from start to goal (map frame, metres) for `config.iterations` samples, or until the optional
    `config.time_budget_s` cap."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    field = CostField(saved, config)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    field.check_endpoint(start, "start")
    field.check_endpoint(goal, "goal")
    field.endpoints = {field.cell(*start), field.cell(*goal)}
    ou.setLogLevel(ou.LOG_WARN)
    _seed_once(ou, config.seed)

    space, info = _plane(ob, field)

    class TraversabilityObjective(ob.OptimizationObjective):
        def motionCost(self, a, b):  # noqa: N802 (OMPL's name)
            return ob.Cost(field.motion_cost((a[0], a[1]), (b[0], b[1])))

    objective = TraversabilityObjective(info)
    problem = ob.ProblemDefinition(info)
    start_state, goal_state = space.allocState(), space.allocState()
    for state, xy in ((start_state, start), (goal_state, goal)):
        state[0], state[1] = float(xy[0]), float(xy[1])
    problem.setStartAndGoalStates(start_state, goal_state)
    problem.setOptimizationObjective(objective)
    planner = og.RRTstar(info)
    if config.planner_range is not None:
        planner.setRange(config.planner_range)
    planner.setProblemDefinition(problem)
    planner.setup()
    began = time.perf_counter()
    cap = math.inf if config.time_budget_s is None else config.time_budget_s
    done = itertools.count(1)  # OMPL asks once per iteration whether to stop
    planner.solve(
        ob.PlannerTerminationCondition(lambda: next(done) > config.iterations or time.perf_counter() - began > cap)
    )
    elapsed = time.perf_counter() - began
    iterations = int(planner.numIterations())
    solved = bool(problem.hasExactSolution())
    if solved:
        solution = problem.getSolutionPath()
        path = np.array([[solution.getState(k)[0], solution.getState(k)[1]] for k in range(solution.getStateCount())])
        terms = field.path_terms(path)
    else:
        path = np.zeros((0, 2))
        terms = {"cost": math.inf, "length": 0.0, "geometric_cost": 0.0, "semantic_cost": 0.0}
    return Plan(
        path,
        solved,
        time_s=elapsed,
        planner="ompl.RRTstar",
        iterations=iterations,
        cut_short=iterations < config.iterations,
        **terms,
    )


def _plane(ob, field: CostField):
    """OMPL's state space over the map's extent and its space information, states valid where `field` says."""
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for axis in range(2):
        bounds.setLow(axis, float(field.bounds[0][axis]))
        bounds.setHigh(axis, float(field.bounds[1][axis]))
    space.setBounds(bounds)
    info = ob.SpaceInformation(space)
    info.setStateValidityChecker(lambda state: field.is_valid(state[0], state[1]))
    info.setStateValidityCheckingResolution(field.resolution / 2 / float(np.max(field.bounds[1] - field.bounds[0])))
    info.setup()
    return space, info


def grid_optimum(saved: MapFile, start: np.ndarray, goal: np.ndarray, config: PlanConfig) -> Plan:
    """The cheapest 8-connected grid path under the same cost (Dijkstra, SciPy's: not in a robot's install, as
    only the benchmark and the tests need it): the reference RRT* is held against.

    An edge between neighbouring cells costs its length times (w_length + the mean of the two cells'
    per-metre costs), the same integrand RRT* samples.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    field = CostField(saved, config)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    field.check_endpoint(start, "start")
    field.check_endpoint(goal, "goal")
    field.endpoints = {field.cell(*start), field.cell(*goal)}
    began = time.perf_counter()
    n = field.cells
    index = np.arange(n * n).reshape(n, n)
    rows, cols, weights = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = index[max(0, -di) : n - max(0, di), max(0, -dj) : n - max(0, dj)].ravel()
        b = a + di * n + dj  # the neighbour of cell a at offset (di, dj)
        both = field.valid.ravel()[a] & field.valid.ravel()[b]
        a, b = a[both], b[both]
        length = field.resolution * math.hypot(di, dj)
        cost = length * (config.w_length + (field.per_metre.ravel()[a] + field.per_metre.ravel()[b]) / 2)
        rows += [a, b]
        cols += [b, a]
        weights += [cost, cost]
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n, n * n))
    source = int(index[field.cell(*start)])
    target = int(index[field.cell(*goal)])
    distances, predecessors = dijkstra(graph.tocsr(), indices=source, return_predecessors=True)
    elapsed = time.perf_counter() - began
    if not np.isfinite(distances[target]):
        return Plan(np.zeros((0, 2)), False, math.inf, 0.0, 0.0, 0.0, elapsed, "dijkstra-8")
    chain = [target]
    while chain[-1] != source:
        chain.append(int(predecessors[chain[-1]]))
    cells = np.array(np.unravel_index(np.array(chain[::-1]), (n, n))).T
    path = field.grid.position_of(cells)
    terms = field.path_terms(path)
    return Plan(
        path,
        True,
        float(distances[target]),
        terms["length"],
        terms["geometric_cost"],
        terms["semantic_cost"],
        elapsed,
        "dijkstra-8",
    )
