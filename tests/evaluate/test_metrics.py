import numpy as np
import pytest

from egotrav.evaluate.metrics import Counts


def test_metrics_by_hand():
    # Truth: row 0 traversable, row 1 not, the last pixel ignored.
    label = np.array([[255, 255, 255], [0, 0, 128]], np.uint8)
    prediction = np.array([[0.9, 0.6, 0.2], [0.7, 0.1, 0.99]])
    s = Counts().add(prediction, label).summary()
    # tp 2, fn 1, fp 1, tn 1 over 5 pixels.
    assert s["precision_traversable"] == pytest.approx(2 / 3)
    assert s["precision_non_traversable"] == pytest.approx(1 / 2)
    assert s["recall_traversable"] == pytest.approx(2 / 3)
    assert s["recall_non_traversable"] == pytest.approx(1 / 2)
    assert s["precision"] == pytest.approx((2 / 3 + 1 / 2) / 2)
    assert s["iou"] == pytest.approx(2 / 4)
    assert s["rmse"] == pytest.approx(np.sqrt((0.01 + 0.16 + 0.64 + 0.49 + 0.01) / 5))
    assert (s["images"], s["pixels"], s["predicted_traversable"]) == (1, 5, 3)


def test_threshold_is_inclusive():
    s = Counts().add(np.array([[0.5]]), np.array([[255]], np.uint8)).summary()
    assert s["iou"] == 1.0


def test_image_order_and_ignored_pixels_change_nothing():
    rng = np.random.default_rng(0)
    pairs = [(rng.random((8, 8)), rng.choice([0, 255], (8, 8)).astype(np.uint8)) for _ in range(4)]
    forward, backward = Counts(), Counts()
    for p, l in pairs:
        forward.add(p, l)
    for p, l in reversed(pairs):
        backward.add(p, l)
    assert forward.summary() == pytest.approx(backward.summary(), rel=1e-12)  # sums in another order
    ignored = Counts()
    for p, l in pairs:
        l = l.copy()
        l[0, :] = 128
        p = p.copy()
        p[0, :] = rng.random(8)  # whatever is predicted where the label is ignored
        ignored.add(p, l)
    again = Counts()
    for p, l in pairs:
        l = l.copy()
        l[0, :] = 128
        again.add(p, l)
    assert ignored.summary() == again.summary()


def test_counts_add_up_over_images():
    a, b = np.array([[0.9, 0.1]]), np.array([[255, 0]], np.uint8)
    total = Counts().add(a, b)
    total += Counts().add(a, b)
    assert total.summary()["pixels"] == 4 and total.images == 2
