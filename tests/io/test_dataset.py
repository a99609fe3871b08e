import json

import numpy as np

from egotrav.io.dataset import DatasetWriter, label_to_png, png_to_label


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
