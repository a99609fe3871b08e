"""The grid a map lives on and its saved form, map.npz: the one place that knows where a cell is.

The map's world is x forward, y left, z up (the robot's). Cell [i, j] is centred at
`origin + (i, j) * resolution`: the row index runs along x and the column along y. The mapper, the
planner, the navigator and the pictures all ask a `Grid` for cells, centre and bounds.
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from egotrav.errors import InputError
from egotrav.files import write_file

#: Cells a side above which a map is refused before it is allocated (8192^2 float32 layers: 256 MB each).
MAX_CELLS = 8192


@dataclass(frozen=True)
class Grid:
    """A square grid of `cells` x `cells` cells, `resolution` metres a side, cell [0, 0] centred at `origin`."""

    cells: int
    resolution: float
    origin: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise InputError(f"a map's cells must be a positive number of metres, not {self.resolution}")
        if not 3 <= self.cells <= MAX_CELLS:
            raise InputError(
                f"a map of {self.cells} cells a side is outside 3..{MAX_CELLS} (check the map's size and resolution)"
            )
        if np.asarray(self.origin).shape != (2,) or not np.all(np.isfinite(self.origin)):
            raise InputError("a map's origin must be two finite numbers x, y")

    @classmethod
    def around(cls, centre, size: float, resolution: float) -> Grid:
        """The grid of side `size` metres (rounded to whole cells) centred on `centre` (x, y)."""
        cells = size / resolution if resolution > 0 else math.inf
        if not math.isfinite(cells) or cells > MAX_CELLS:
            raise InputError(
                f"a {size} m map with {resolution} m cells would have {cells:.0f} cells a side, more "
                f"than {MAX_CELLS}: use coarser cells or a smaller map"
            )
        cells = int(round(cells))
        return cls(cells, resolution, np.asarray(centre, float) - (cells - 1) / 2 * resolution)

    @property
    def centre(self) -> np.ndarray:
        return self.origin + (self.cells - 1) / 2 * self.resolution

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The outer edges (x, y) of the lowest and the highest cell."""
        low = self.origin - self.resolution / 2
        return low, low + self.cells * self.resolution

    def cell_of(self, xy) -> np.ndarray:
        """Integer cell indices (N x 2, or 2) of world positions; outside cells fall outside 0..cells-1."""
        return np.floor((np.asarray(xy, float) - self.origin) / self.resolution + 0.5).astype(np.int64)

    def position_of(self, cells: np.ndarray) -> np.ndarray:
        """World x, y of the centres of cells (N x 2)."""
        return self.origin + np.asarray(cells, float) * self.resolution

    def shifted(self, cells: np.ndarray) -> Grid:
        """The same grid moved by whole cells."""
        return replace(self, origin=self.origin + np.asarray(cells) * self.resolution)


@dataclass
class MapFile:
    """A saved map: its grid, its named H x W float32 layers, and the robot (x, y, heading in radians)."""

    grid: Grid
    layers: dict[str, np.ndarray]
    robot: np.ndarray

    #: Layers a map needs to be planned on.
    REQUIRED = ("geometric", "semantic")

    def __getitem__(self, name: str) -> np.ndarray:
        return self.layers[name]

    def write(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {
            **self.layers,
            "resolution": np.float64(self.grid.resolution),
            "origin": self.grid.origin,
            "robot": np.asarray(self.robot, float),
        }
        write_file(path, lambda temporary: np.savez_compressed(temporary, **arrays))

    @classmethod
    def read(cls, path: str | Path) -> MapFile:
        """A map.npz (or a folder holding one), checked: layers square, of the grid's size, numbers finite."""
        path = Path(path)
        if path.is_dir():
            path = path / "map.npz"
        if not path.is_file():
            raise InputError(f"{path} does not exist: make a map with `egotrav map` first")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except (ValueError, OSError, zipfile.BadZipFile, EOFError):
            raise InputError(f"{path} is not a readable map.npz (damaged, or not written by egotrav map)") from None
        missing = {*cls.REQUIRED, "resolution", "origin"} - set(arrays)
        if missing:
            raise InputError(f"{path} is not an egotrav map: it lacks {', '.join(sorted(missing))}")
        try:
            resolution, origin = float(arrays.pop("resolution")), np.asarray(arrays.pop("origin"), float)
        except (TypeError, ValueError):
            raise InputError(f"{path} holds a resolution or origin that is not a number") from None
        shape = arrays["geometric"].shape
        if len(shape) != 2 or shape[0] != shape[1]:
            raise InputError(f"{path}: the geometric layer is {shape}, not a square grid")
        try:
            grid = Grid(shape[0], resolution, origin)
        except InputError as error:
            raise InputError(f"{path} is not a usable map: {error}") from None
        robot = arrays.pop("robot", np.array([*grid.centre, 0.0]))  # a map written by other code: its centre
        robot = np.asarray(robot, float)
        if robot.shape != (3,) or not np.all(np.isfinite(robot)):
            raise InputError(f"{path} holds a robot pose that is not three finite numbers x, y, heading")
        for name, layer in arrays.items():
            if layer.shape != shape or not np.issubdtype(layer.dtype, np.number):
                raise InputError(f"{path}: layer {name} is {layer.dtype} {layer.shape}, not a {shape} number grid")
        for name in cls.REQUIRED:
            if not np.all(np.isfinite(arrays[name])):
                raise InputError(f"{path}: the {name} layer holds NaN or infinite values")
        return cls(grid, arrays, robot)
