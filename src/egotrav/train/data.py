"""Samples of one or more dataset folders as tensors, with a stored, repeatable train/validation split."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from egotrav.errors import InputError
from egotrav.model.preprocess import preprocess, resize_shorter


def list_samples(folders: list[Path]) -> list[tuple[str, Path, Path]]:
    """(name, image, label) of every sample in the manifests of the dataset folders, in manifest order."""
    samples = []
    for folder in folders:
        manifest = Path(folder) / "manifest.jsonl"
        if not manifest.is_file():
            raise InputError(f"{folder} is not an egotrav dataset (no manifest.jsonl)")
        for line in manifest.read_text().splitlines():
            sample_id = json.loads(line)["id"]
            samples.append((f"{Path(folder).name}/{sample_id}", Path(folder) / "images" / f"{sample_id}.png",
                            Path(folder) / "labels" / f"{sample_id}.png"))
    if not samples:
        raise InputError("the datasets hold no samples")
    return samples


def split(names: list[str], val_fraction: float, seed: int) -> dict[str, list[str]]:
    """A random train/validation split by name (at least one validation sample when val_fraction > 0)."""
    order = np.random.default_rng(seed).permutation(len(names))
    count = 0 if val_fraction == 0 else max(1, round(val_fraction * len(names)))
    if count >= len(names):
        raise InputError(f"{len(names)} samples are too few for a validation fraction of {val_fraction}")
    return {"train": sorted(names[i] for i in order[count:]), "val": sorted(names[i] for i in order[:count])}


class TraversabilityDataset(Dataset):
    """(normalised image, label in [0, 1]) pairs; `augment` (a callable on both) makes training crops."""

    def __init__(self, samples: list[tuple[str, Path, Path]], image_size: int, augment=None):
        self.samples, self.image_size, self.augment = samples, image_size, augment

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        _, image_path, label_path = self.samples[index]
        image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        label = cv2.imread(str(label_path), cv2.IMREAD_GRAYSCALE)
        if image is None or label is None:
            raise InputError(f"sample {self.samples[index][0]} is not readable")
        pixels = torch.from_numpy(preprocess(image, self.image_size))
        target = torch.from_numpy(resize_shorter(label, self.image_size, cv2.INTER_LINEAR)).float()[None] / 255
        if self.augment is not None:
            return self.augment(pixels, target)
        return centre_crop(pixels, self.image_size), centre_crop(target, self.image_size)


def centre_crop(tensor: torch.Tensor, size: int) -> torch.Tensor:
    height, width = tensor.shape[-2:]
    top, left = (height - size) // 2, (width - size) // 2
    return tensor[..., top : top + size, left : left + size]
