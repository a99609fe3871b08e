"""The training dataset folder: images/<id>.png, labels/<id>.png, manifest.jsonl, skips.jsonl, config.yaml,
and from `egotrav annotate` masks/<id>.png (the prompt mask before semantic refinement, 0 or 255).

Every file is written under a temporary name and renamed, and a sample's manifest line is appended only
after both of its images are in place, so a run killed at any moment leaves no half sample: on reopening,
a manifest cut mid-line is repaired and samples without a line are done again.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np


def write_png(path: Path, image: np.ndarray) -> None:
    """Write a PNG atomically (temporary name in the same folder, then rename)."""
    temporary = path.with_name(f".{path.stem}.tmp.png")
    if not cv2.imwrite(str(temporary), image):
        raise OSError(f"could not write {path}")
    os.replace(temporary, path)


def label_to_png(label: np.ndarray) -> np.ndarray:
    """A float label in [0, 1] to the uint8 on-disk form, value = round(255 * label)."""
    return np.round(255 * np.clip(label, 0, 1)).astype(np.uint8)


def png_to_label(image: np.ndarray) -> np.ndarray:
    return image.astype(np.float32) / 255


def write_sample(root: Path, sample_id: str, image: np.ndarray, label: np.ndarray) -> None:
    """A sample's image and label files, each written atomically; its manifest line is the writer's job."""
    write_png(Path(root) / "images" / f"{sample_id}.png", image)
    write_png(Path(root) / "labels" / f"{sample_id}.png", label_to_png(label))


class DatasetWriter:
    """Appends samples to a dataset folder and knows which ones are already done (written or skipped)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        for folder in ("images", "labels"):
            (self.root / folder).mkdir(parents=True, exist_ok=True)
        self.manifest = self.root / "manifest.jsonl"
        self.skips = self.root / "skips.jsonl"
        self.records = [r for r in _read_lines(self.manifest) if self._complete(r["id"])]
        self.skipped = _read_lines(self.skips)
        _rewrite(self.manifest, self.records)
        _rewrite(self.skips, self.skipped)
        self.done = {r["id"] for r in self.records} | {r["id"] for r in self.skipped}

    def _complete(self, sample_id: str) -> bool:
        return (self.root / "images" / f"{sample_id}.png").is_file() and (self.root / "labels" / f"{sample_id}.png").is_file()

    def add(self, sample_id: str, image: np.ndarray, label: np.ndarray, record: dict) -> None:
        write_sample(self.root, sample_id, image, label)
        self.commit(sample_id, record)

    def commit(self, sample_id: str, record: dict) -> None:
        """Record a sample whose files are already written (by this process or a worker)."""
        if not self._complete(sample_id):
            raise OSError(f"the files of sample {sample_id} are missing from {self.root}")
        record = {"id": sample_id, **record}
        _append(self.manifest, record)
        self.records.append(record)
        self.done.add(sample_id)

    def skip(self, sample_id: str, reason: str, record: dict) -> None:
        entry = {"id": sample_id, "reason": reason, **record}
        _append(self.skips, entry)
        self.skipped.append(entry)
        self.done.add(sample_id)


def _read_lines(path: Path) -> list[dict]:
    """JSON lines, dropping a last line cut short by a kill."""
    if not path.is_file():
        return []
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return records


def _rewrite(path: Path, records: list[dict]) -> None:
    temporary = path.with_suffix(".tmp")
    temporary.write_text("".join(json.dumps(r) + "\n" for r in records))
    os.replace(temporary, path)


def _append(path: Path, record: dict) -> None:
    with path.open("a") as stream:
        stream.write(json.dumps(record) + "\n")
        stream.flush()
        os.fsync(stream.fileno())


def copy_subset(source: Path, destination: Path, keep) -> int:
    """A new dataset folder with the samples of `source` whose manifest record `keep(record)` accepts."""
    source, destination = Path(source), Path(destination)
    writer = DatasetWriter(destination)
    kept = 0
    for record in _read_lines(source / "manifest.jsonl"):
        if keep(record) and record["id"] not in writer.done:
            for folder in ("images", "labels", "masks"):
                if (source / folder / f"{record['id']}.png").is_file():
                    (destination / folder).mkdir(exist_ok=True)
                    shutil.copy(source / folder / f"{record['id']}.png", destination / folder)
            writer.commit(record["id"], {k: v for k, v in record.items() if k != "id"})
            kept += 1
    return kept
