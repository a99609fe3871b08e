import json
import re

import cv2
import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.evaluate.labels import run_labels_convert, read_label_map
from egotrav.evaluate.report import run_evaluate


@pytest.fixture(scope="module")
def camvid(data_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("camvid")
    assert run_labels_convert(data_dir / "camvid", out, "camvid").to_json() == {"converted": 5, "without_label": 0}
    return out


def test_camvid_converts_pavement_to_traversable_and_unlabelled_to_ignore(camvid, data_dir):
    classes = cv2.imread(str(data_dir / "camvid/labels/0001TP_008550.png"), cv2.IMREAD_UNCHANGED)
    label = cv2.imread(str(camvid / "labels/0001TP_008550.png"), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(label)) <= {0, 128, 255}
    assert np.array_equal(label == 255, classes == 4) and np.array_equal(label == 128, classes == 11)
    assert read_label_map("rellis")["traversable"] == [1, 3, 10, 23, 33]
    with pytest.raises(InputError, match="does not exist"):
        read_label_map("kitti-360")


def test_perfect_predictions_score_perfectly_and_the_report_shows_them(camvid, tmp_path):
    predictions = tmp_path / "predictions"
    predictions.mkdir()
    for label in (camvid / "labels").glob("*.png"):
        binary = cv2.imread(str(label), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(predictions / label.name), np.where(binary == 255, 255, 0).astype(np.uint8))
    groups = tmp_path / "groups.txt"
    groups.write_text("0001TP_008550 same\n0001TP_008640 same\nSeq05VD_f00000 different\n")
    summary = run_evaluate(camvid, tmp_path / "report", predictions=predictions, group_by=groups)
    assert summary.iou == 1.0 and summary.rmse == 0.0 and summary.precision == 1.0 and summary.images == 5
    assert set(summary.groups) == {"same", "different"} and summary.groups["same"].images == 2
    saved = json.loads((tmp_path / "report/metrics.json").read_text())
    for key in ("precision", "recall", "iou", "rmse", "precision_traversable", "precision_non_traversable",
                "recall_traversable", "recall_non_traversable", "images", "pixels"):
        assert key in saved
    assert len((tmp_path / "report/per_image.csv").read_text().splitlines()) == 6
    report = (tmp_path / "report/report.md").read_text()
    for picture in re.findall(r"\]\((pictures/[^)]+)\)", report):
        assert (tmp_path / "report" / picture).is_file()


def test_evaluate_a_model_and_refuse_bad_input(camvid, synthetic_dataset, tmp_path):
    from egotrav.config import TrainConfig
    from egotrav.train.loop import run_train

    run_train([synthetic_dataset], tmp_path / "run", TrainConfig(epochs=1, batch_size=4, lr=1e-3, image_size=64))
    summary = run_evaluate(camvid, tmp_path / "report", model=tmp_path / "run")
    assert summary.images == 5 and 0 <= summary.rmse <= 1
    assert "null" in (tmp_path / "report/metrics.json").read_text() or summary.precision == summary.precision
    with pytest.raises(InputError, match="not both"):
        run_evaluate(camvid, tmp_path / "x")
    with pytest.raises(InputError, match="no prediction"):
        run_evaluate(camvid, tmp_path / "y", predictions=tmp_path)
