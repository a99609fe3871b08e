"""Training the reconstruction baseline (egotrav.model.autoencoder) on an annotated dataset's walked areas."""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from safetensors.torch import save_file
from torch.utils.data import DataLoader

from egotrav.model.autoencoder import DenoisingAutoencoder, to_unit
from egotrav.train.data import TraversabilityDataset


def train_autoencoder(samples: list[tuple[str, Path, Path]], out: Path, image_size: int, time_budget_s: float,
                      threshold: float = 0.05, noise: float = 0.1, batch_size: int = 8, lr: float = 1e-3,
                      seed: int = 0) -> dict:
    """Train on the labelled areas (label >= 0.5) of `samples` until the time budget ends; save to `out`."""
    torch.manual_seed(seed)
    model = DenoisingAutoencoder()
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    loader = DataLoader(TraversabilityDataset(samples, image_size), batch_size=batch_size, shuffle=True,
                        generator=torch.Generator().manual_seed(seed))
    started, epochs, loss = time.perf_counter(), 0, float("nan")
    while time.perf_counter() - started < time_budget_s:
        for images, labels in loader:
            clean = to_unit(images)
            noisy = (clean + noise * torch.randn_like(clean)).clamp(0, 1)
            error = ((model(noisy) - clean) ** 2).mean(dim=1, keepdim=True)
            walked = (labels >= 0.5).float()
            loss_tensor = (error * walked).sum() / walked.sum().clamp(min=1)
            optimizer.zero_grad()
            loss_tensor.backward()
            optimizer.step()
            loss = float(loss_tensor.detach())
        epochs += 1
    out.mkdir(parents=True, exist_ok=True)
    save_file(model.state_dict(), out / "autoencoder.safetensors")
    (out / "autoencoder.json").write_text(json.dumps({"image_size": image_size, "threshold": threshold}) + "\n")
    return {"epochs": epochs, "last_loss": loss, "parameters": sum(p.numel() for p in model.parameters())}
