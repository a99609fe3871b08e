import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.evaluate.report import run_evaluate
from egotrav.model.baselines import HeuristicBaseline, read_values
from tests.annotate.tiny_models import save_tiny_segformer


def test_value_tables_hold_the_papers_footnotes():
    ade = read_values("ade20k")
    assert ade["sidewalk"] == 1.0 and ade["dirt track"] == 0.5 and ade["road"] == 0.25
    mapillary = read_values("mapillary")
    assert mapillary["lane marking - crosswalk"] == 1.0 and mapillary["lane marking - general"] == 0.25


def test_heuristic_baseline_looks_up_each_pixels_class(tmp_path):
    folder = save_tiny_segformer(tmp_path / "segformer", ["road", "sidewalk", "grass", "sky"])
    baseline = HeuristicBaseline(str(folder), "ade20k")
    assert baseline.lookup.tolist() == [0.25, 1.0, 0.5, 0.0]
    frame = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    prediction = baseline.predict(frame)
    classes = baseline.segmenter.classes(frame)
    assert np.array_equal(prediction, baseline.lookup[classes])
    other = save_tiny_segformer(tmp_path / "indoor", ["floor", "wall", "ceiling"])
    assert HeuristicBaseline(str(other), "ade20k").lookup.tolist() == [1.0, 0.0, 0.0]
    with pytest.raises(InputError, match="no class"):
        HeuristicBaseline(str(other), "mapillary")


def test_evaluate_scores_the_heuristic(tmp_path, data_dir):
    from egotrav.evaluate.labels import run_labels_convert

    run_labels_convert(data_dir / "camvid", tmp_path / "camvid", "camvid")
    folder = save_tiny_segformer(tmp_path / "segformer", ["road", "sidewalk", "grass", "sky"])
    summary = run_evaluate(tmp_path / "camvid", tmp_path / "report", model="heuristic", semantic_model=str(folder))
    assert summary.images == 5
    with pytest.raises(InputError, match="--semantic-model"):
        run_evaluate(tmp_path / "camvid", tmp_path / "r2", model="heuristic")


def test_the_papers_rellis_value_tables():
    assert read_values("ade20k_rellis") == {"path": 1.0, "grass": 1.0, "sand": 1.0, "dirt track": 1.0, "land": 1.0,
                                            "field": 1.0, "hill": 0.5, "earth": 0.5}
    assert read_values("mapillary_rellis") == {"terrain": 1.0}
