"""Point clouds as PLY files: what `egotrav poses` writes (points.ply) and annotate reads for its scene checks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from egotrav.errors import InputError
from egotrav.files import write_text


def write_ply(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    """ASCII PLY with x y z and RGB per point, readable by MeshLab, CloudCompare and Open3D."""
    header = [
        "ply",
        "format ascii 1.0",
        f"element vertex {len(points)}",
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        "end_header",
    ]
    body = [f"{x:.5f} {y:.5f} {z:.5f} {r} {g} {b}" for (x, y, z), (r, g, b) in zip(points, colors, strict=True)]
    write_text(path, "\n".join(header + body) + "\n")


#: PLY property types and their numpy types.
_PLY_TYPES = {
    "char": "i1",
    "uchar": "u1",
    "short": "i2",
    "ushort": "u2",
    "int": "i4",
    "uint": "u4",
    "float": "f4",
    "double": "f8",
    "int8": "i1",
    "uint8": "u1",
    "int16": "i2",
    "uint16": "u2",
    "int32": "i4",
    "uint32": "u4",
    "float32": "f4",
    "float64": "f8",
}


def _vertex_header(path: Path, header: list[str]) -> tuple[int, list[tuple[str, str]], list[str | None]]:
    """A PLY header's vertex count, the vertices' (name, numpy type) properties, and every element's name;
    a header without a first vertex element of x, y and z numbers is one sentence."""
    count, properties, element, elements = None, [], None, []
    for line in header:
        words = line.split()
        if words[:1] == ["element"]:
            element = words[1] if len(words) > 1 else None
            elements.append(element)
            if element == "vertex" and len(words) == 3 and words[2].isdigit():
                count = int(words[2])
            elif count is None:
                raise InputError(f"{path}: the vertex element (element vertex N) must come first")
        elif words[:1] == ["property"] and element == "vertex":
            if len(words) != 3 or words[1] not in _PLY_TYPES:
                raise InputError(f"{path}: vertex property {' '.join(words[1:])!r} is not a plain number")
            properties.append((words[2], _PLY_TYPES[words[1]]))
    if count is None or not {"x", "y", "z"} <= {name for name, _ in properties}:
        raise InputError(f"{path} has no vertex element with x, y and z")
    return count, properties, elements


def read_points(path: str | Path) -> np.ndarray:
    """The N x 3 vertex positions of a PLY file (ASCII or binary), with non-finite rows dropped."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"point cloud {path} does not exist")
    if not path.is_file():
        raise InputError(f"point cloud {path} is a folder, not a PLY file")
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InputError(f"{path} is not a PLY point cloud (it must start with 'ply' and have an end_header line)")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    newline = data.find(b"\n", end)
    body = data[newline + 1 :] if newline >= 0 else b""
    fmt = next((line.split()[1] for line in header if line.startswith("format ") and len(line.split()) > 1), "")
    count, properties, elements = _vertex_header(path, header)
    names = [name for name, _ in properties]
    # With the vertices alone in the file, what follows them can only be vertices the header does not count.
    alone = elements == ["vertex"]
    try:
        if fmt == "ascii":
            lines = body.decode("ascii").splitlines()
            if alone and len([line for line in lines if line.strip()]) > count:
                raise InputError(f"{path} holds more vertex lines than its header says ({count}): repair its header")
            rows = np.loadtxt(lines[:count], ndmin=2) if count else np.zeros((0, len(names)))
            columns = {name: rows[:, i] for i, name in enumerate(names)}
        elif fmt in ("binary_little_endian", "binary_big_endian"):
            order = "<" if fmt == "binary_little_endian" else ">"
            vertex = np.dtype([(n, order + t) for n, t in properties])
            if alone and len(body) > count * vertex.itemsize:
                raise InputError(
                    f"{path} holds {len(body) - count * vertex.itemsize} bytes after the {count} vertices "
                    "its header says: repair its header"
                )
            records: Any = np.frombuffer(body, vertex, count=count)  # a structured array, indexed by field name
            columns = {name: records[name].astype(float) for name in names}
        else:
            raise InputError(f"{path}: PLY format {fmt!r} is neither ascii nor binary")
    except InputError:
        raise
    except (ValueError, UnicodeDecodeError, IndexError):
        raise InputError(f"{path} holds fewer or other vertices than its header says ({count})") from None
    points = np.stack([columns["x"], columns["y"], columns["z"]], axis=1).reshape(-1, 3)
    if len(points) != count:
        raise InputError(f"{path} holds {len(points)} vertices, its header says {count}")
    return points[np.isfinite(points).all(axis=1)]
