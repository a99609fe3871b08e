"""`egotrav labels convert`: class-index label images to the binary evaluation set through a class map.

A class map (YAML) lists the `traversable` and the `ignore` class indices; every other class is
non-traversable. `camvid` and `rellis` ship in configs/labelmaps/ and are chosen by name.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, Field

from egotrav.config import STRICT, read_yaml, shipped_file
from egotrav.errors import InputError
from egotrav.evaluate.metrics import IGNORE, NON_TRAVERSABLE, TRAVERSABLE
from egotrav.io.dataset import write_png
from egotrav.io.video import IMAGE_SUFFIXES
from egotrav.results import StageReport

LABEL_MAPS = Path(__file__).resolve().parents[1] / "configs" / "labelmaps"


class LabelMap(BaseModel):
    """Which class indices of a human label set are traversable, and which are not scored."""

    model_config = STRICT

    traversable: list[int] = Field(min_length=1, description="Class indices a person can walk on.")
    ignore: list[int] = Field([], description="Class indices left out of the scores (e.g. unlabelled).")


def read_label_map(name_or_path: str) -> dict[str, list[int]]:
    path = shipped_file(name_or_path, LABEL_MAPS, "class map")
    return read_yaml(path, LabelMap, "class map (traversable, ignore: lists of class indices)").model_dump()


def binary_label(classes: np.ndarray, label_map: dict[str, list[int]]) -> np.ndarray:
    label = np.full(classes.shape, NON_TRAVERSABLE, np.uint8)
    label[np.isin(classes, label_map["traversable"])] = TRAVERSABLE
    label[np.isin(classes, label_map["ignore"])] = IGNORE
    return label


class LabelsReport(StageReport):
    """What labels convert did: the images converted, and those left out for want of a label."""

    converted: int
    without_label: int


def run_labels_convert(source: Path, destination: Path, classes: str) -> LabelsReport:
    """SRC/images + SRC/labels (class indices, same stems) to DST/images + DST/labels (0/255/128)."""
    label_map = read_label_map(classes)
    images, labels = Path(source) / "images", Path(source) / "labels"
    if not images.is_dir() or not labels.is_dir():
        raise InputError(f"{source} must hold images/ and labels/ folders")
    (Path(destination) / "images").mkdir(parents=True, exist_ok=True)
    (Path(destination) / "labels").mkdir(parents=True, exist_ok=True)
    converted, missing = 0, []
    for image in sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        candidates = [labels / f"{image.stem}{suffix}" for suffix in (".png", image.suffix)]
        label_path = next((c for c in candidates if c.is_file()), None)
        if label_path is None:
            missing.append(image.stem)
            continue
        classes_image = cv2.imread(str(label_path), cv2.IMREAD_UNCHANGED)
        if classes_image is None or classes_image.ndim != 2:
            raise InputError(f"{label_path} is not a single-channel class-index image")
        write_png(Path(destination) / "labels" / f"{image.stem}.png", binary_label(classes_image, label_map))
        shutil.copy(image, Path(destination) / "images" / image.name)
        converted += 1
    if converted == 0:
        raise InputError(f"no image in {images} has a label in {labels}")
    return LabelsReport(converted=converted, without_label=len(missing))
