"""The training dataset folder: images/<id>.png, labels/<id>.png, manifest.jsonl, skips.jsonl, config.yaml,
and from `egotrav annotate` masks/<id>.png (the prompt mask before semantic refinement, 0 or 255) and
overlays/<id>.png; review.jsonl holds a person's decisions from `egotrav review`. metadata.jsonl pairs each
image with its label for Hugging Face `datasets` (`load_dataset("imagefolder", data_dir=DATASET)` gives
`image`, `label`, and the recording, frame, timestamp and confidence: `recording` names the walk, so a set of
many walks is filtered and split by walk; null in a dataset an older egotrav wrote), rewritten from the
manifest on every open.

Every file is written under a temporary name and renamed, and a sample's manifest line is appended only
after both of its images are in place, so a run killed at any moment leaves no half sample: on reopening,
a manifest cut mid-line is repaired and samples without a line are done again. `DatasetReader` is how
training and the benchmark read a finished dataset: strictly, ids checked to be plain file names, so a
damaged or crafted manifest is one sentence and never a path outside the folder.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.files import append_line, write_file, write_text
from egotrav.io.lock import refuse_in_use

#: A sample id: a plain file name (letters, digits, _ . -), never a path or a hidden name.
SAMPLE_ID = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,199}")


def write_png(path: Path, image: np.ndarray) -> None:
    """Write a PNG atomically (temporary name in the same folder, then rename)."""

    def write(temporary: Path) -> None:
        if not cv2.imwrite(str(temporary), image):
            raise OSError(f"could not write {path}")

    write_file(path, write)


def label_to_png(label: np.ndarray) -> np.ndarray:
    """A float label in [0, 1] to the uint8 on-disk form, value = round(255 * label)."""
    return np.round(255 * np.clip(label, 0, 1)).astype(np.uint8)


def png_to_label(image: np.ndarray) -> np.ndarray:
    return image.astype(np.float32) / 255


def read_label(path: Path) -> np.ndarray:
    """A label PNG as float values in [0, 1]."""
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise InputError(f"label {path} cannot be read")
    return png_to_label(image)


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
        self.metadata = self.root / "metadata.jsonl"
        self.records = [r for r in _first_of_each(read_lines(self.manifest)) if self._complete(r["id"])]
        self.skipped = _first_of_each(read_lines(self.skips))
        _rewrite(self.manifest, self.records)
        _rewrite(self.skips, self.skipped)
        _rewrite(self.metadata, [hugging_face_row(r) for r in self.records])
        self.done = {r["id"] for r in self.records} | {r["id"] for r in self.skipped}

    def _complete(self, sample_id: str) -> bool:
        return (self.root / "images" / f"{sample_id}.png").is_file() and (
            self.root / "labels" / f"{sample_id}.png"
        ).is_file()

    def add(self, sample_id: str, image: np.ndarray, label: np.ndarray, record: dict) -> None:
        write_sample(self.root, sample_id, image, label)
        self.commit(sample_id, record)

    def commit(self, sample_id: str, record: dict) -> None:
        """Record a sample whose files are already written (by this process or a worker)."""
        if not self._complete(sample_id):
            raise OSError(f"the files of sample {sample_id} are missing from {self.root}")
        record = {"id": sample_id, **record}
        _append(self.manifest, record)
        _append(self.metadata, hugging_face_row(record))
        self.records.append(record)
        self.done.add(sample_id)

    def rewrite(self) -> None:
        """Write the manifest (and metadata.jsonl) again whole from `records`, atomically, after records changed."""
        _rewrite(self.manifest, self.records)
        _rewrite(self.metadata, [hugging_face_row(r) for r in self.records])

    def skip(self, sample_id: str, reason: str, record: dict) -> None:
        entry = {"id": sample_id, "reason": reason, **record}
        _append(self.skips, entry)
        self.skipped.append(entry)
        self.done.add(sample_id)


def hugging_face_row(record: dict) -> dict:
    """A manifest record as a line of metadata.jsonl: `file_name` becomes the `image` column and
    `label_file_name` the `label` column of an imagefolder dataset."""
    row = {"file_name": f"images/{record['id']}.png", "label_file_name": f"labels/{record['id']}.png"}
    return row | {key: record.get(key) for key in ("id", "recording", "frame", "timestamp", "confidence")}


def _first_of_each(records) -> list[dict]:
    """Records with a plain-file-name id, each id once (an older egotrav let two runs write one dataset)."""
    seen, kept = set(), []
    for record in records:
        sample_id = record.get("id")
        if isinstance(sample_id, str) and SAMPLE_ID.fullmatch(sample_id) and sample_id not in seen:
            seen.add(sample_id)
            kept.append(record)
    return kept


def read_lines(path: Path) -> list[dict]:
    """JSON lines of a file this project appends to (none for a missing file), without a last line cut short
    by a kill: what a writer resuming its own folder trusts. Any other damaged line (one with more after it,
    or one that never began as a JSON object) is not a kill's doing, so it is one sentence. Readers of
    finished datasets use DatasetReader."""
    if not path.is_file():
        return []
    lines = path.read_text(errors="replace").splitlines()
    records = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            record = None
        if not isinstance(record, dict):
            if any(rest.strip() for rest in lines[number:]) or not line.startswith("{"):
                raise InputError(
                    f"{path} line {number} is damaged (not a JSON object, nor one cut short by a "
                    "kill): repair or delete that line, or pass --fresh to start over"
                )
            break  # the last line, cut short by a kill: its sample is done again
        records.append(record)
    return records


def _rewrite(path: Path, records: list[dict]) -> None:
    write_text(path, "".join(json.dumps(r) + "\n" for r in records))


def _append(path: Path, record: dict) -> None:
    append_line(path, json.dumps(record))


#: What a dataset folder holds; `clear_dataset` removes exactly these (and nothing else the user put there).
DATASET_ENTRIES = (
    "images",
    "labels",
    "masks",
    "overlays",
    "manifest.jsonl",
    "skips.jsonl",
    "metadata.jsonl",
    "config.yaml",
    "review.jsonl",
)


def clear_dataset(root: Path) -> None:
    """Remove a dataset's own files, for a run that starts it over."""
    for name in DATASET_ENTRIES:
        path = Path(root) / name
        shutil.rmtree(path) if path.is_dir() else path.unlink(missing_ok=True)


@dataclass(frozen=True)
class Sample:
    """One sample of a dataset: its manifest record and its files."""

    id: str
    record: dict
    image: Path
    label: Path
    mask: Path | None  # the prompt mask before refinement, when annotate kept it


class DatasetReader:
    """A finished dataset folder, read strictly: every manifest line a JSON object with a plain-file-name id,
    no id twice, every sample's image and label present; anything else is one sentence."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        manifest = self.root / "manifest.jsonl"
        if not self.root.is_dir():
            raise InputError(f"dataset {self.root} does not exist")
        if not manifest.is_file():
            raise InputError(f"{self.root} is not an egotrav dataset (no manifest.jsonl)")
        refuse_in_use(self.root)
        self.samples: list[Sample] = []
        seen = set()
        for number, line in enumerate(_text_lines(manifest), start=1):
            if not line.strip():
                continue
            record = _record(line, manifest, number)
            sample_id = checked_id(record.get("id"), f"{manifest} line {number}")
            if sample_id in seen:
                raise InputError(
                    f"{manifest} lists {sample_id} twice (line {number}): two runs wrote into one "
                    "dataset; annotate it again with --fresh"
                )
            seen.add(sample_id)
            image, label = self.root / "images" / f"{sample_id}.png", self.root / "labels" / f"{sample_id}.png"
            if not image.is_file() or not label.is_file():
                raise InputError(f"{manifest} line {number} names {sample_id}, whose image or label is missing")
            mask = self.root / "masks" / f"{sample_id}.png"
            self.samples.append(Sample(sample_id, record, image, label, mask if mask.is_file() else None))

    @property
    def records(self) -> list[dict]:
        return [sample.record for sample in self.samples]


def checked_id(value, where: str) -> str:
    """A sample id that is safe to join into a path inside the dataset, or one sentence saying where it is not."""
    if not isinstance(value, str) or not SAMPLE_ID.fullmatch(value):
        raise InputError(f"{where} has the id {value!r}, which is not a plain file name (letters, digits, _ . -)")
    return value


def _text_lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path} is not text: the dataset is damaged") from None


def _record(line: str, path: Path, number: int) -> dict:
    try:
        record = json.loads(line)
    except json.JSONDecodeError:
        raise InputError(
            f"{path} line {number} is not a JSON object (cut short by a kill, or damaged): "
            "run the same egotrav annotate command again to repair it"
        ) from None
    if not isinstance(record, dict):
        raise InputError(f"{path} line {number} is not a JSON object")
    return record


def copy_subset(source: Path, destination: Path, keep) -> int:
    """A new dataset folder with the samples of `source` whose manifest record `keep(record)` accepts."""
    destination = Path(destination)
    writer = DatasetWriter(destination)
    kept = 0
    for sample in DatasetReader(source).samples:
        if keep(sample.record) and sample.id not in writer.done:
            for path, folder in ((sample.image, "images"), (sample.label, "labels"), (sample.mask, "masks")):
                if path is not None:
                    (destination / folder).mkdir(exist_ok=True)
                    shutil.copy(path, destination / folder)
            writer.commit(sample.id, {k: v for k, v in sample.record.items() if k != "id"})
            kept += 1
    return kept
