"""Samples of one or more dataset folders (or of a campaign folder's labelled recordings) as tensors, with a
stored, repeatable train/validation split: of the samples at random, or of whole recordings.

A sample's name is "<recording>/<sample id>": a campaign's recording name, or a plain dataset folder's name
(each folder one recording). Neighbouring frames of one walk look alike, so a split by recording is the one
whose validation loss says how the estimator does on a walk it has not seen."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from egotrav.errors import InputError
from egotrav.files import read_json
from egotrav.io.dataset import DatasetReader, checked_id
from egotrav.logs import Progress
from egotrav.model.preprocess import preprocess, resize_shorter
from egotrav.review import decisions

#: A campaign folder (`egotrav campaign --out DIR`) holds this file, listing its recordings and their datasets.
CAMPAIGN_FILE = "campaign.json"


@dataclass(frozen=True)
class TrainingRecording:
    name: str  # the campaign's name of the recording, or the dataset folder's name
    dataset: Path


def training_recordings(folders: list[Path]) -> tuple[list[TrainingRecording], dict[str, str]]:
    """The recordings to train on with their dataset folders: a campaign folder's recordings whose status is
    "labelled" (never one left out), and each plain dataset folder as one recording named after it; and the
    campaign's recordings left out, by name, with their reason."""
    recordings, left_out = [], {}
    for folder in map(Path, folders):
        if not (folder / CAMPAIGN_FILE).is_file():
            recordings.append(TrainingRecording(folder.name, folder))
            continue
        campaign = folder / CAMPAIGN_FILE
        listed = read_json(campaign, "campaign")
        entries = listed.get("recordings") if isinstance(listed, dict) else None
        if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
            raise InputError(
                f"{campaign} lists no recordings (a 'recordings' list of objects): it is not a campaign egotrav wrote"
            )
        labelled = []
        for number, entry in enumerate(entries, start=1):
            name = checked_id(entry.get("name"), f"recording {number} of {campaign}")
            if entry.get("status") != "labelled":
                left_out[name] = str(entry.get("reason") or entry.get("status"))
            elif not isinstance(entry.get("dataset"), str):
                raise InputError(f"recording {name} of {campaign} is labelled but names no dataset folder")
            else:
                labelled.append(TrainingRecording(name, folder / entry["dataset"]))
        if not labelled:
            raise InputError(
                f"no recording of the campaign {folder} is labelled, so none can be trained on "
                f"(left out: {'; '.join(f'{k}: {v}' for k, v in left_out.items()) or 'none listed'})"
            )
        recordings += labelled
    names = [r.name for r in recordings]
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:
        raise InputError(
            f"two of the recordings given are named {twice} "
            f"({' and '.join(str(r.dataset) for r in recordings if r.name == twice)}): a sample's name "
            "begins with its recording's, so each recording needs a name of its own"
        )
    return recordings, left_out


@dataclass(frozen=True)
class TrainingSample:
    name: str  # recording name / sample id: unique across the recordings of a run
    image: Path
    label: Path
    confidence: float | None  # the label's confidence from annotate, when it recorded one
    weight: float = 1.0  # the sample's share of the loss beside the others (a teacher's label: teacher_weight)


def list_samples(
    folders: list[Path], min_confidence: float | None = None, by_confidence: bool = False
) -> tuple[list[TrainingSample], dict]:
    """The samples of the dataset (or campaign) folders to train on, in manifest order, and how many were left out:
    those a person rejected in `egotrav review`, and those below `min_confidence`. With a threshold or
    `by_confidence` (a loss weighted by it) every sample kept must have a confidence."""
    samples, left_out = [], {"rejected in review": 0, "below min_confidence": 0}
    for recording in training_recordings(folders)[0]:
        folder = recording.dataset
        reader = DatasetReader(folder)
        rejected = {key for key, decision in decisions(folder).items() if decision == "rejected"}
        unknown = [s.id for s in reader.samples if s.record.get("confidence") is None and s.id not in rejected]
        if unknown and (min_confidence is not None or by_confidence):
            flag = "--min-confidence" if min_confidence is not None else "--weight-by-confidence"
            raise InputError(
                f"{len(unknown)} of the {len(reader.samples)} samples of {folder} record no label "
                f"confidence (first {unknown[0]}): annotate it again, or train without {flag}"
            )
        for sample in reader.samples:
            confidence = sample.record.get("confidence")
            if sample.id in rejected:
                left_out["rejected in review"] += 1
                continue
            if min_confidence is not None and confidence is not None and confidence < min_confidence:
                left_out["below min_confidence"] += 1
                continue
            samples.append(TrainingSample(f"{recording.name}/{sample.id}", sample.image, sample.label, confidence))
    if not samples:
        raise InputError(f"no sample of {', '.join(map(str, folders))} is left to train on (left out: {left_out})")
    _check_readable(samples)
    return samples, left_out


def _check_readable(samples: list[TrainingSample]) -> None:
    """Decode every image and label once before training starts: a damaged file is one sentence now, not a
    stop in the middle of an epoch (the cost is about one epoch's reading)."""
    with Progress("train") as progress:
        progress.phase("checking the samples", len(samples))
        for sample in samples:
            _read(sample)
            progress.advance()


def _read(sample: TrainingSample) -> tuple[np.ndarray, np.ndarray]:
    image = cv2.imread(str(sample.image), cv2.IMREAD_COLOR)
    label = cv2.imread(str(sample.label), cv2.IMREAD_GRAYSCALE)
    for path, pixels in ((sample.image, image), (sample.label, label)):
        if pixels is None:
            raise InputError(f"{path} is not a readable PNG (damaged or cut short): annotate the dataset again")
    if image.shape[:2] != label.shape:
        raise InputError(
            f"{sample.label} is {label.shape[1]}x{label.shape[0]}, but its image is {image.shape[1]}x{image.shape[0]}"
        )
    return image, label


def split(names: list[str], val_fraction: float, seed: int) -> dict[str, list[str]]:
    """A random train/validation split by name (at least one validation sample when val_fraction > 0)."""
    order = np.random.default_rng(seed).permutation(len(names))
    count = 0 if val_fraction == 0 else max(1, round(val_fraction * len(names)))
    if count >= len(names):
        raise InputError(f"{len(names)} samples are too few for a validation fraction of {val_fraction}")
    return {"train": sorted(names[i] for i in order[count:]), "val": sorted(names[i] for i in order[:count])}


def split_by_recording(names: list[str], count: int, seed: int) -> dict[str, Any]:
    """`count` whole recordings, drawn at random, held out for validation (a name begins with its recording's),
    and which recordings went where."""
    recording = {name: name.split("/", 1)[0] for name in names}
    recordings = sorted(set(recording.values()))
    if count >= len(recordings):
        raise InputError(
            f"--val-recordings {count} would hold out every one of the {len(recordings)} recordings with "
            f"samples ({', '.join(recordings)}), leaving none to train on: give at most {len(recordings) - 1}"
        )
    held = {recordings[i] for i in np.random.default_rng(seed).permutation(len(recordings))[:count]}
    return {
        "train": sorted(n for n in names if recording[n] not in held),
        "val": sorted(n for n in names if recording[n] in held),
        "recordings": {"train": sorted(set(recordings) - held), "val": sorted(held)},
    }


class TraversabilityDataset(Dataset):
    """(normalised image, label in [0, 1], weight) triples; `augment` (a callable on image and label) makes
    training crops; the weight is the sample's own, times the label's confidence with `weighted` where it has
    one (a teacher's label has none)."""

    def __init__(self, samples: list[TrainingSample], image_size: int, augment=None, weighted: bool = False):
        self.samples, self.image_size, self.augment, self.weighted = samples, image_size, augment, weighted

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        sample = self.samples[index]
        image, label = _read(sample)
        pixels = torch.from_numpy(preprocess(image, self.image_size))
        target = torch.from_numpy(resize_shorter(label, self.image_size, cv2.INTER_LINEAR)).float()[None] / 255
        confidence = sample.confidence if self.weighted and sample.confidence is not None else 1.0
        weight = torch.tensor(sample.weight * confidence, dtype=torch.float32)
        if self.augment is not None:
            return (*self.augment(pixels, target), weight)
        return centre_crop(pixels, self.image_size), centre_crop(target, self.image_size), weight


def centre_crop(tensor: torch.Tensor, size: int) -> torch.Tensor:
    height, width = tensor.shape[-2:]
    top, left = (height - size) // 2, (width - size) // 2
    return tensor[..., top : top + size, left : left + size]
