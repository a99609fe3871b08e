import json

import numpy as np
import pytest

from egotrav.io.dataset import DatasetReader, DatasetWriter, label_to_png, png_to_label


def test_label_png_round_trip_is_within_half_a_step():
    label = np.linspace(0, 1, 101, dtype=np.float32).reshape(1, -1)
    assert np.abs(png_to_label(label_to_png(label)) - label).max() <= 0.5 / 255 + 1e-6  # float32 rounding
    assert label_to_png(np.array([[0.25]]))[0, 0] == 64


def test_a_manifest_cut_mid_line_and_a_sample_without_its_line_are_repaired(tmp_path):
    writer = DatasetWriter(tmp_path)
    image, label = np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), np.float32)
    writer.add("frame_000001", image, label, {"frame": 1})
    writer.add("frame_000002", image, label, {"frame": 2})
    writer.skip("frame_000003", "no footsteps in view", {"frame": 3})
    # A kill: the third sample's images landed, its manifest line was cut short.
    writer.add("frame_000004", image, label, {"frame": 4})
    text = (tmp_path / "manifest.jsonl").read_text()
    (tmp_path / "manifest.jsonl").write_text(text[: len(text) - 10])
    (tmp_path / "images" / "frame_000002.png").unlink()  # and a sample whose image vanished
    again = DatasetWriter(tmp_path)
    assert again.done == {"frame_000001", "frame_000003"}
    lines = [json.loads(line) for line in (tmp_path / "manifest.jsonl").read_text().splitlines()]
    assert [r["id"] for r in lines] == ["frame_000001"]
    assert not list(tmp_path.rglob("*.tmp*"))


def test_copy_subset_keeps_what_the_predicate_accepts(tmp_path):
    from egotrav.io.dataset import copy_subset

    writer = DatasetWriter(tmp_path / "all")
    for frame in range(5):
        writer.add(f"frame_{frame:06d}", np.zeros((4, 4, 3), np.uint8), np.ones((4, 4)), {"frame": frame})
    assert copy_subset(tmp_path / "all", tmp_path / "odd", lambda r: r["frame"] % 2 == 1) == 2
    assert DatasetWriter(tmp_path / "odd").done == {"frame_000001", "frame_000003"}


def test_the_dataset_loads_with_hugging_face_datasets_as_image_label_pairs(tmp_path, monkeypatch):
    """metadata.jsonl pairs each image with its label, so `imagefolder` gives image and label columns (not
    a classification set of the folder names), and it follows the manifest when a cut line is repaired."""
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    datasets = pytest.importorskip("datasets", reason="datasets is not installed: pip install -e '.[dev]'")
    folder = tmp_path / "data"
    writer = DatasetWriter(folder)
    rng = np.random.default_rng(0)
    for index in range(3):
        label = np.zeros((8, 12), np.float32)
        label[4:] = 1
        writer.add(f"frame_{index:06d}", rng.integers(0, 255, (8, 12, 3), dtype=np.uint8), label,
                   {"frame": index, "timestamp": index / 10, "confidence": 0.5 + index / 10})
    with (folder / "manifest.jsonl").open("a") as stream:
        stream.write('{"id": "frame_0000')  # a kill mid-line: the reopened writer drops it
    DatasetWriter(folder)
    loaded = datasets.load_dataset("imagefolder", data_dir=str(folder), split="train", cache_dir=str(tmp_path / "cache"))
    assert {"image", "label", "frame", "confidence"} <= set(loaded.column_names) and len(loaded) == 3
    first = loaded.sort("frame")[0]
    assert first["image"].size == (12, 8) and np.array(first["label"])[5, 0] == 255 and first["confidence"] == 0.5


def test_the_recording_column_splits_by_walk_and_is_null_in_an_older_dataset(tmp_path, monkeypatch):
    """New records name their recording in metadata.jsonl; a dataset an older egotrav wrote (no `recording` in
    its manifest) still opens, reads and loads, its rows' recording null."""
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    folder = tmp_path / "data"
    writer = DatasetWriter(folder)
    image, label = np.zeros((8, 12, 3), np.uint8), np.ones((8, 12), np.float32)
    writer.add("frame_000000", image, label, {"frame": 0})  # as an older egotrav wrote it
    writer = DatasetWriter(folder)
    writer.add("frame_000001", image, label, {"frame": 1, "recording": "GX0042"})
    rows = [json.loads(line) for line in (folder / "metadata.jsonl").read_text().splitlines()]
    assert [row["recording"] for row in rows] == [None, "GX0042"]
    assert [sample.id for sample in DatasetReader(folder).samples] == ["frame_000000", "frame_000001"]
    datasets = pytest.importorskip("datasets", reason="datasets is not installed: pip install -e '.[dev]'")
    loaded = datasets.load_dataset("imagefolder", data_dir=str(folder), split="train", cache_dir=str(tmp_path / "cache"))
    assert loaded.filter(lambda row: row["recording"] == "GX0042")["frame"] == [1]
