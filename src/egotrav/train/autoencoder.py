"""Training the reconstruction baseline (egotrav.model.autoencoder) on an annotated dataset's walked areas."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import torch
from safetensors.torch import save_file
from torch.utils.data import DataLoader

from egotrav.config import AutoencoderConfig, TrainConfig
from egotrav.files import write_json
from egotrav.model.autoencoder import DenoisingAutoencoder, to_unit
from egotrav.train.data import TraversabilityDataset


@dataclass(frozen=True)
class AutoencoderTraining:
    """What the training did: epochs and optimiser steps run, and what stopped it (steps, epochs or the time
    budget, which makes the model depend on the machine's speed)."""

    epochs: int
    steps: int
    stopped_by: str
    last_loss: float
    parameters: int


def train_autoencoder(
    samples: list, out: Path, config: AutoencoderConfig, training: TrainConfig
) -> AutoencoderTraining:
    """Train on the walked areas (label >= config.walked_label) of `samples` and save to `out`. `training` is
    what the trained rows share: image size, seed, and their steps, epochs and time budget (the ends of
    training when config.steps is not set; the time budget caps it either way)."""
    steps = config.steps or training.steps
    torch.manual_seed(training.seed)
    model = DenoisingAutoencoder()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    loader = DataLoader(
        TraversabilityDataset(samples, training.image_size),
        batch_size=config.batch_size,
        shuffle=True,
        generator=torch.Generator().manual_seed(training.seed),
    )
    started, epochs, done, loss = time.perf_counter(), 0, 0, float("nan")
    cap = training.time_budget_s

    def stop() -> str | None:
        if steps is not None and done >= steps:
            return "steps"
        if epochs >= training.epochs:  # steps end training within the epochs, as in the trained rows
            return "epochs"
        if cap is not None and time.perf_counter() - started >= cap:
            return "time_budget"
        return None

    while (stopped_by := stop()) is None:
        for images, labels, _ in loader:
            clean = to_unit(images)
            noisy = (clean + config.noise * torch.randn_like(clean)).clamp(0, 1)
            error = ((model(noisy) - clean) ** 2).mean(dim=1, keepdim=True)
            walked = (labels >= config.walked_label).float()
            loss_tensor = (error * walked).sum() / walked.sum().clamp(min=1)
            optimizer.zero_grad()
            loss_tensor.backward()
            optimizer.step()
            loss, done = float(loss_tensor.detach()), done + 1
            if steps is not None and done >= steps:
                break
        epochs += 1
    out.mkdir(parents=True, exist_ok=True)
    save_file(model.state_dict(), out / "autoencoder.safetensors")
    write_json(out / "autoencoder.json", {"image_size": training.image_size, "threshold": config.threshold})
    return AutoencoderTraining(epochs, done, stopped_by, loss, sum(p.numel() for p in model.parameters()))
