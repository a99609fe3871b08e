"""Training the reconstruction baseline (egotrav.model.autoencoder) on an annotated dataset's walked areas."""

from __future__ import annotations

import time
from pathlib import Path

import torch
from safetensors.torch import save_file
from torch.utils.data import DataLoader

from egotrav.config import AutoencoderConfig
from egotrav.files import write_json
from egotrav.model.autoencoder import DenoisingAutoencoder, to_unit
from egotrav.train.data import TraversabilityDataset


def train_autoencoder(
    samples: list, out: Path, image_size: int, config: AutoencoderConfig | None = None, seed: int = 0
) -> dict:
    """Train on the walked areas (label >= config.walked_label) of `samples` for config.time_budget_s seconds;
    save to `out`."""
    config = config or AutoencoderConfig()
    torch.manual_seed(seed)
    model = DenoisingAutoencoder()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    loader = DataLoader(
        TraversabilityDataset(samples, image_size),
        batch_size=config.batch_size,
        shuffle=True,
        generator=torch.Generator().manual_seed(seed),
    )
    started, epochs, loss = time.perf_counter(), 0, float("nan")
    while time.perf_counter() - started < config.time_budget_s:
        for images, labels, _ in loader:
            clean = to_unit(images)
            noisy = (clean + config.noise * torch.randn_like(clean)).clamp(0, 1)
            error = ((model(noisy) - clean) ** 2).mean(dim=1, keepdim=True)
            walked = (labels >= config.walked_label).float()
            loss_tensor = (error * walked).sum() / walked.sum().clamp(min=1)
            optimizer.zero_grad()
            loss_tensor.backward()
            optimizer.step()
            loss = float(loss_tensor.detach())
        epochs += 1
    out.mkdir(parents=True, exist_ok=True)
    save_file(model.state_dict(), out / "autoencoder.safetensors")
    write_json(out / "autoencoder.json", {"image_size": image_size, "threshold": config.threshold})
    return {"epochs": epochs, "last_loss": loss, "parameters": sum(p.numel() for p in model.parameters())}
