import pytest
import torch

from egotrav.config import TrainConfig
from egotrav.train.loss import metrics, per_sample_loss


def test_paper_loss_by_hand():
    prediction = torch.tensor([[[[0.5, 0.2], [1.0, 0.1]]]])
    label = torch.tensor([[[[1.0, 0.0], [0.25, 0.0]]]])
    # L2 over the labelled pixels: ((0.5-1)^2 + (1-0.25)^2) / 2; L1 over the zero pixels: (0.2 + 0.1) / 2.
    expected = (0.25 + 0.5625) / 2 + 0.05 * 0.15
    assert per_sample_loss(prediction, label, TrainConfig(loss="paper")).item() == pytest.approx(expected)


def test_losses_are_per_sample_means():
    prediction = torch.rand(3, 1, 4, 4)
    label = (torch.rand(3, 1, 4, 4) > 0.5).float()
    for kind in ("paper", "bce"):
        config = TrainConfig(loss=kind)
        whole = per_sample_loss(prediction, label, config)
        assert whole.shape == (3,)
        assert torch.allclose(whole[1], per_sample_loss(prediction[1:2], label[1:2], config)[0])


def test_metrics_by_hand():
    scores = metrics(torch.tensor([0.9, 0.6, 0.2, 0.4]), torch.tensor([1.0, 0.0, 1.0, 0.0]))
    assert scores["iou"] == pytest.approx(1 / 3)
    assert scores["rmse"] == pytest.approx(((0.01 + 0.36 + 0.64 + 0.16) / 4) ** 0.5)
