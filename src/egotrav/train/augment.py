"""Augmentations applied identically to image and soft label, from kornia: flip, rotation, resized crop,
and colour jitter (image only: kornia applies intensity changes to the input, never to the mask)."""

from __future__ import annotations

import kornia.augmentation as K
import torch

from egotrav.config import TrainConfig
from egotrav.model.preprocess import IMAGE_MEAN, IMAGE_STD


class Augment:
    def __init__(self, config: TrainConfig):
        size = (config.image_size, config.image_size)
        self.geometric = K.AugmentationSequential(
            K.RandomHorizontalFlip(),
            K.RandomRotation(config.rotation_deg),
            K.RandomResizedCrop(size, scale=config.crop_scale),
            data_keys=["input", "mask"],
        )
        self.colour = K.ColorJitter(0.2, 0.2, 0.2, 0.02, p=0.8)
        self.mean = torch.tensor(IMAGE_MEAN)[:, None, None]
        self.std = torch.tensor(IMAGE_STD)[:, None, None]

    def __call__(self, image: torch.Tensor, label: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """One normalised image (3 x H x W) and its label (1 x H x W) to an augmented training crop."""
        raw = image * self.std + self.mean  # colour jitter works on [0, 1] images
        raw, label = self.geometric(raw[None], label[None])
        raw = self.colour(raw).clamp(0, 1)
        return ((raw[0] - self.mean) / self.std), label[0]
