"""A label's confidence in [0, 1], from signals the annotation already has, so a user can find and drop the
labels that are likely wrong without hand-labelling frames.

Signals, each in [0, 1] and recorded on its own in the manifest (`confidence_signals`):

- `prompt_agreement`: the frame is segmented again from each leave-one-out subset of its prompts, and the
  signal is the mean IoU of those masks with the label's mask. One prompt on a shrub, a car or a planter
  gives a mask the other prompts do not, so the subsets disagree.
- `footstep_coverage`: the share of the frame's in-view footsteps (the whole projected track, not only the
  prompts) that the final label marks traversable. A mask that floods elsewhere, or a refinement that cut
  away where the walker went, leaves footsteps outside.
- `colour_consistency`: the share of the label's pixels whose colour (CIE Lab) lies within a few standard
  deviations of the colours under the footsteps. A mask that swallows a planter, a car or the grass beside
  the path takes in colours the walked surface does not have.

The confidence is their weighted mean, with the weights of `ConfidenceConfig` (a weight of 0 skips that
signal's computation).
"""

from __future__ import annotations

import cv2
import numpy as np

from egotrav.config import ConfidenceConfig


def prompt_subsets(prompts: np.ndarray) -> list[np.ndarray]:
    """Every leave-one-out subset of the prompts (none for fewer than two)."""
    if len(prompts) < 2:
        return []
    return [np.delete(prompts, i, axis=0) for i in range(len(prompts))]


def mask_agreement(mask: np.ndarray, others: list[np.ndarray | None]) -> float | None:
    """Mean IoU of `mask` with each of `others` (a subset that gave no mask counts 0); None without others."""
    if not others:
        return None
    scores = []
    for other in others:
        if other is None:
            scores.append(0.0)
            continue
        union = (mask | other).sum()
        scores.append(float((mask & other).sum() / union) if union else 0.0)
    return float(np.mean(scores))


def footstep_coverage(values: np.ndarray, pixels: np.ndarray) -> float | None:
    """Share of the footstep pixels where the label is above 0; None without footsteps."""
    if len(pixels) == 0:
        return None
    height, width = values.shape
    u = np.clip(np.round(pixels[:, 0]).astype(int), 0, width - 1)
    v = np.clip(np.round(pixels[:, 1]).astype(int), 0, height - 1)
    return float((values[v, u] > 0).mean())


def colour_consistency(image: np.ndarray, values: np.ndarray, pixels: np.ndarray,
                       config: ConfidenceConfig) -> float | None:
    """Share of the label's pixels (value above 0) whose Lab colour is within `config.colour_sigmas` standard
    deviations (per channel, at least `config.colour_min_spread`) of the mean colour under the footsteps
    (disks of `config.colour_sample_radius` of the image width around each)."""
    inside = values > 0
    if len(pixels) == 0 or not inside.any():
        return None
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB).astype(np.float32)
    walked = np.zeros(inside.shape, np.uint8)
    radius = max(1, round(config.colour_sample_radius * inside.shape[1]))
    for u, v in np.round(pixels).astype(int):
        cv2.circle(walked, (int(u), int(v)), radius, 1, -1)
    samples = lab[walked > 0]
    if len(samples) == 0:
        return None
    spread = np.maximum(samples.std(axis=0), config.colour_min_spread)
    distance = np.abs((lab[inside] - samples.mean(axis=0)) / spread).max(axis=1)
    return float((distance <= config.colour_sigmas).mean())


def combine(signals: dict[str, float | None], config: ConfidenceConfig) -> float | None:
    """The weighted mean of the signals that were measured; None when none was."""
    weights = config.weights()
    present = {name: value for name, value in signals.items() if value is not None and weights.get(name, 0) > 0}
    if not present:
        return None
    total = sum(weights[name] for name in present)
    return float(sum(weights[name] * value for name, value in present.items()) / total)
