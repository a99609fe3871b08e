"""The paper's heuristic baselines: a semantic segmenter's classes mapped to hand-set traversability values.

`HeuristicBaseline(model, values)` serves the same `predict(frame)` as the estimator's runtime, so
`egotrav evaluate heuristic --semantic-model ID_OR_DIR --values ade20k|mapillary|FILE` scores it the same
way. Value tables (configs/heuristics/) list classes per value; classes not listed are 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from egotrav.annotate.semantic import SemanticSegmenter
from egotrav.config import shipped_file
from egotrav.errors import InputError

VALUE_TABLES = Path(__file__).resolve().parents[1] / "configs" / "heuristics"


def read_values(name_or_path: str) -> dict[str, float]:
    """Class name (lower case) -> traversability, from a shipped table or a YAML file {value: [names]}."""
    path = shipped_file(name_or_path, VALUE_TABLES, "value table")
    table = yaml.safe_load(path.read_text()) or {}
    try:
        return {str(name).lower(): float(value) for value, names in table.items() for name in names}
    except (TypeError, ValueError):
        raise InputError(f"{path} must map traversability values to lists of class names") from None


class HeuristicBaseline:
    def __init__(self, model: str, values: str):
        self.segmenter = SemanticSegmenter(model, class_map=_any_class_map())
        table = read_values(values)
        names = [n.lower() for n in self.segmenter.class_names]
        if not any(n in table for n in names):
            raise InputError(f"no class of {model} appears in the value table {values!r}")
        self.lookup = np.array([table.get(n, 0.0) for n in names], dtype=np.float32)

    def predict(self, frame_bgr: np.ndarray) -> np.ndarray:
        """The argmax class of every pixel, looked up in the value table."""
        return self.lookup[self.segmenter.classes(frame_bgr)]


def _any_class_map() -> str:
    """The semantic segmenter wants a role map; the heuristic uses none of its roles."""
    from egotrav.annotate.semantic import CLASS_MAPS

    return str(CLASS_MAPS / "cityscapes.yaml")
