"""The reconstruction baseline of Schmid et al. (the paper's "Autoencoder" row): a small convolutional
denoising autoencoder learns to reconstruct only the labelled (walked) areas of the training frames; at
test time pixels it reconstructs well (MSE below `threshold`, 0.05 in the paper) are traversable.

Images are reconstructed in [0, 1] RGB, so the threshold means what the paper's does. The per-pixel error
becomes a score p = threshold / (threshold + error), which is 0.5 exactly at the threshold, so the
evaluation's 0.5 cut reproduces the paper's rule and RMSE still sees a continuous value. Training is
egotrav.train.autoencoder.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch
from safetensors.torch import load_file
from torch import nn

from egotrav.errors import InputError
from egotrav.model.preprocess import IMAGE_MEAN, IMAGE_STD


class DenoisingAutoencoder(nn.Module):
    """Three stride-2 convolutions down to 1/8, three transposed convolutions back, sigmoid output."""

    def __init__(self, width: int = 32):
        super().__init__()

        def down(c_in, c_out):
            return nn.Sequential(nn.Conv2d(c_in, c_out, 3, stride=2, padding=1), nn.ReLU(inplace=True))

        def up(c_in, c_out):
            return nn.Sequential(nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1), nn.ReLU(inplace=True))

        self.encoder = nn.Sequential(down(3, width), down(width, 2 * width), down(2 * width, 4 * width))
        self.decoder = nn.Sequential(
            up(4 * width, 2 * width),
            up(2 * width, width),
            nn.ConvTranspose2d(width, 3, 4, stride=2, padding=1),
            nn.Sigmoid(),
        )

    def forward(self, rgb01: torch.Tensor) -> torch.Tensor:
        height, width = rgb01.shape[-2:]
        padded = nn.functional.pad(rgb01, (0, (-width) % 8, 0, (-height) % 8), mode="replicate")
        return self.decoder(self.encoder(padded))[..., :height, :width]


def to_unit(normalised: torch.Tensor) -> torch.Tensor:
    """The estimator's normalised input back to [0, 1] RGB."""
    mean = torch.tensor(IMAGE_MEAN, device=normalised.device)[:, None, None]
    std = torch.tensor(IMAGE_STD, device=normalised.device)[:, None, None]
    return (normalised * std + mean).clamp(0, 1)


class AutoencoderRuntime:
    """`predict(frame_bgr)` -> traversability score in [0, 1], like the estimator's runtime."""

    def __init__(self, folder: Path):
        folder = Path(folder)
        if not (folder / "autoencoder.json").is_file():
            raise InputError(f"{folder} holds no trained autoencoder (autoencoder.json)")
        settings = json.loads((folder / "autoencoder.json").read_text())
        self.image_size, self.threshold = settings["image_size"], settings["threshold"]
        self.model = DenoisingAutoencoder()
        self.model.load_state_dict(load_file(folder / "autoencoder.safetensors"))
        self.model.eval()

    def predict(self, frame_bgr: np.ndarray) -> np.ndarray:
        height, width = frame_bgr.shape[:2]
        scale = self.image_size / min(height, width)
        rgb = cv2.cvtColor(
            cv2.resize(frame_bgr, (round(width * scale), round(height * scale)), interpolation=cv2.INTER_AREA),
            cv2.COLOR_BGR2RGB,
        )
        clean = torch.from_numpy(rgb).permute(2, 0, 1).float()[None] / 255
        with torch.no_grad():
            error = ((self.model(clean) - clean) ** 2).mean(dim=1)[0].numpy()
        score = self.threshold / (self.threshold + error)
        return cv2.resize(score, (width, height), interpolation=cv2.INTER_LINEAR).astype(np.float32)
