"""The label rule (paper step 4): the prompt mask, refined by semantic classes, becomes a soft label.

With semantics: the profile's "add" roles (urban: crosswalk) join the prompt mask and its "remove" roles
(urban: road; field: vegetation) leave it. If the footsteps still lie mostly inside, the refined mask is
labelled 1. If not, the walker used a removed class (crossed on the road): the prompt mask's part on that
class gets `removed_value` (0.25), the rest of the mask and the added classes 1. Everything else is 0.
Without semantics (`none`) the prompt mask itself is the label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egotrav.config import RefineConfig


@dataclass(frozen=True)
class Label:
    values: np.ndarray  # H x W float32 in [0, 1]
    rule: str  # "prompt_mask", "refined" or "walked_on_removed"
    footsteps_inside: float | None  # fraction of footsteps inside the refined mask


def apply_rule(
    prompt_mask: np.ndarray, footsteps: np.ndarray, roles: dict[str, np.ndarray] | None, config: RefineConfig
) -> Label:
    """The soft label for one frame; `roles` maps role names to boolean masks (None: no semantic model)."""
    if roles is None:
        return Label(prompt_mask.astype(np.float32), "prompt_mask", None)
    added, removed = (_union(roles, names, prompt_mask.shape) for names in (config.add_roles, config.remove_roles))
    refined = (prompt_mask | added) & ~removed
    u, v = np.round(footsteps).astype(int).T if len(footsteps) else (np.zeros(0, int), np.zeros(0, int))
    inside = float(refined[v, u].mean()) if len(u) else 0.0
    if inside >= config.footsteps_inside_fraction:
        return Label(refined.astype(np.float32), "refined", inside)
    values = np.zeros(prompt_mask.shape, np.float32)
    values[prompt_mask & removed] = config.removed_value
    values[(prompt_mask & ~removed) | added] = 1.0
    return Label(values, "walked_on_removed", inside)


def _union(roles: dict[str, np.ndarray], names: list[str], shape: tuple[int, ...]) -> np.ndarray:
    union = np.zeros(shape, dtype=bool)
    for name in names:
        if name in roles:
            union |= roles[name]
    return union
