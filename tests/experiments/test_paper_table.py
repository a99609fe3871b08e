"""`egotrav benchmark --quick` on the bundled sample: every row of Table I, resumable, in the paper's layout."""

import json

import cv2
import numpy as np
import pytest

from egotrav.config import BENCHMARK_ROWS
from egotrav.errors import InputError
from egotrav.experiments.paper_table import (BenchmarkRow, BenchmarkTable, load_benchmark_config, markdown_table,
                                             run_benchmark)


def strict_json(path):
    """JSON as the standard defines it: no NaN or Infinity."""
    def refuse(name):
        raise ValueError(f"{name} in {path}")
    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.fixture(scope="module")
def table(benchmark_table):
    return benchmark_table


def test_every_row_of_table_one_is_measured(table):
    rows = strict_json(table / "table.json")["rows"]
    assert [row["row"] for row in rows] == list(BENCHMARK_ROWS)
    for row in rows:
        assert row["time_ms"] > 0 and row["parameters_m"] > 0, row["row"]
        assert 0 <= row["rmse"] <= 1 and row["recall_non_traversable"] is not None
    by_name = {row["row"]: row for row in rows}
    assert 3.6 < by_name["ours"]["parameters_m"] < 3.9  # Segformer-b0 + 1x1 conv, the paper's 3.7 M
    assert by_name["frozen_unet"]["parameters_m"] > by_name["frozen_conv1x1"]["parameters_m"]
    assert by_name["scratch"]["same_as"] == "ours"  # no pretrained init offline: said, not trained twice
    assert "random weights" in by_name["segformer_heuristic"]["note"]
    # Trained for steps, not seconds, so the table is the same on a busy machine as on a quiet one.
    assert {by_name[name]["steps"] for name in ("ours", "point_labels", "autoencoder", "frozen_unet", "mobilesam")} == {8}
    assert not any("cut training short" in row["note"] for row in rows)


def test_the_markdown_is_the_papers_layout(table):
    text = (table / "table.md").read_text()
    assert "| Method | Time (ms) | Params (M) | Precision (trav. / non-trav.) | Recall (trav. / non-trav.) | IoU | RMSE |" in text
    assert text.count("\n| [") + text.count("\n| Autoencoder") + text.count("Heuristic |") == len(BENCHMARK_ROWS)
    assert "--quick" in text and "x86_64" in text or "aarch64" in text
    assert "Training per row: 8 optimiser steps of 8 at 96 px" in text


def test_point_labels_are_discs_at_the_footsteps(table, data_dir):
    manifest = (table / "datasets" / "points" / "manifest.jsonl").read_text().splitlines()
    record = json.loads(manifest[0])
    label = cv2.imread(str(table / "datasets" / "points" / "labels" / f"{record['id']}.png"), cv2.IMREAD_GRAYSCALE)
    u, v = np.round(record["footsteps"][0]).astype(int)
    assert label[v, u] == 255
    assert set(np.unique(label)) <= {0, 255}
    assert (label == 255).sum() <= len(record["footsteps"]) * np.pi * 31 ** 2


def test_a_rerun_resumes_from_the_rows_done(table, data_dir):
    before = strict_json(table / "table.json")
    results = sorted((table / "rows").glob("*/result.json"))
    stamps = [path.stat().st_mtime_ns for path in results]
    config = load_benchmark_config(data_dir / "benchmark" / "benchmark.yaml")
    again = run_benchmark(config, table, quick=True)
    assert len(results) == len(before["rows"]) and [path.stat().st_mtime_ns for path in results] == stamps
    assert [r.iou for r in again.rows] == [r["iou"] for r in before["rows"]]


def test_bad_configs_are_one_sentence(tmp_path, data_dir):
    (tmp_path / "rows.yaml").write_text("dataset: x\nlabelled: y\nrows: [ours, magic]\n")
    with pytest.raises(InputError, match="unknown benchmark rows magic"):
        load_benchmark_config(tmp_path / "rows.yaml")
    (tmp_path / "missing.yaml").write_text("dataset: nowhere\nlabelled: ../labels\n")
    with pytest.raises(InputError, match="nowhere does not exist"):
        run_benchmark(load_benchmark_config(tmp_path / "missing.yaml"), tmp_path / "out")
    (tmp_path / "nowhere").mkdir()
    with pytest.raises(InputError, match="no manifest.jsonl"):
        run_benchmark(load_benchmark_config(tmp_path / "missing.yaml"), tmp_path / "out")


def test_skipped_rows_say_why():
    table = BenchmarkTable(dataset="d", labelled="l", train_samples=1, labelled_images=1, machine="m", quick=False,
                           training={"epochs": 3, "time_budget_s": 1, "image_size": 8, "loss": "bce"},
                           latency_frame="640x360", rows=[BenchmarkRow(row="no_refinement", method="M", skipped="no masks")])
    assert "| M | - | - | - | - | - | - | not run: no masks |" in markdown_table(table)
    assert "Training per row: 3 epochs (capped at 1 s) at 8 px" in markdown_table(table)


def test_semantic_models_go_to_the_row_of_their_architecture(tmp_path):
    from egotrav.experiments.paper_table import semantic_overrides
    from tests.annotate.tiny_models import save_tiny_mask2former, save_tiny_sam, save_tiny_segformer

    segformer = save_tiny_segformer(tmp_path / "segformer", ["road", "sidewalk"])
    mask2former = save_tiny_mask2former(tmp_path / "m2f")
    assert semantic_overrides([str(mask2former), str(segformer)]) == {
        "mask2former_semantic": str(mask2former), "segformer_semantic": str(segformer)}
    with pytest.raises(InputError, match="sam model"):
        semantic_overrides([str(save_tiny_sam(tmp_path / "sam"))])
    with pytest.raises(InputError, match="no semantic model"):
        semantic_overrides([str(tmp_path / "nothing")])


def test_changed_settings_rerun_a_row_instead_of_reusing_it(data_dir, tmp_path):
    config = load_benchmark_config(data_dir / "benchmark" / "benchmark.yaml").model_copy(update={"rows": ["autoencoder"]})
    first = run_benchmark(config, tmp_path, quick=True).rows[0]
    changed = run_benchmark(config.model_copy(update={"autoencoder": config.autoencoder.model_copy(update={"threshold": 0.08})}), tmp_path, quick=True).rows[0]
    assert changed.config != first.config and "0.08" in changed.note


def test_a_time_budget_that_cuts_a_row_short_says_so(data_dir, tmp_path):
    config = load_benchmark_config(data_dir / "benchmark" / "benchmark.yaml")
    train = config.train.model_copy(update={"image_size": 64, "steps": 10**6, "time_budget_s": 0.5})
    autoencoder = config.autoencoder.model_copy(update={"steps": None})  # the rows' million steps
    row = run_benchmark(config.model_copy(update={"rows": ["autoencoder"], "train": train, "autoencoder": autoencoder,
                                                  "latency_repeats": 1}), tmp_path).rows[0]
    assert 0 < row.steps < 10**6 and f"cut training short after {row.steps} steps" in row.note
    assert "(capped at 0.5 s)" in (tmp_path / "table.md").read_text()
