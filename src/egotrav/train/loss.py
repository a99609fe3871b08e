"""Losses on soft traversability labels, averaged per sample first (so data-parallel training over any
number of processes computes the same gradient as one process with the whole batch)."""

from __future__ import annotations

import torch

from egotrav.config import TrainConfig


def per_sample_loss(prediction: torch.Tensor, label: torch.Tensor, config: TrainConfig) -> torch.Tensor:
    """B losses. `paper`: mean squared error over the non-zero-label pixels plus zero_weight x mean absolute
    prediction over the zero-label pixels; `bce`: binary cross-entropy with the soft label."""
    prediction, label = prediction.flatten(1), label.flatten(1)
    if config.loss == "bce":
        return torch.nn.functional.binary_cross_entropy(prediction.clamp(1e-6, 1 - 1e-6), label, reduction="none").mean(
            1
        )
    positive = (label > 0).float()
    squared = ((prediction - label) ** 2 * positive).sum(1) / positive.sum(1).clamp(min=1)
    absolute = (prediction.abs() * (1 - positive)).sum(1) / (1 - positive).sum(1).clamp(min=1)
    return squared + config.zero_weight * absolute


def metrics(prediction: torch.Tensor, label: torch.Tensor, threshold: float = 0.5) -> dict[str, float]:
    """IoU of the traversable class (label > 0.5 as truth) and RMSE, over all pixels given."""
    predicted, truth = prediction >= threshold, label > 0.5
    union = (predicted | truth).sum().item()
    return {
        "iou": (predicted & truth).sum().item() / union if union else 1.0,
        "rmse": torch.sqrt(((prediction - label) ** 2).mean()).item(),
    }
