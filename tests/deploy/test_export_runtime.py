"""A trained estimator predicts, exports, reloads and serves: PyTorch and ONNX Runtime agree."""

import cv2
import numpy as np
import pytest

from egotrav.config import TrainConfig
from egotrav.deploy.export import export_onnx
from egotrav.deploy.predict import run_predict
from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError
from egotrav.model.estimator import TraversabilityEstimator
from egotrav.train.loop import train

#: Measured: int8 weights move predictions of the tiny test model by about 1e-3; this is the documented bound.
INT8_TOLERANCE = 0.05


@pytest.fixture(scope="module")
def run(synthetic_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    train([synthetic_dataset], out, TrainConfig(epochs=2, batch_size=4, lr=1e-3, image_size=64, val_fraction=0.25, loss="bce"))
    return out


def test_the_saved_model_reloads_bit_exactly(run):
    import torch

    first, second = (TraversabilityEstimator.from_pretrained(run / "best").eval() for _ in range(2))
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        assert torch.equal(first(x), second(x))
    assert not list(run.rglob("*.pt")) and not list(run.rglob("*.bin"))


def test_onnx_matches_pytorch_at_any_size(run, tmp_path):
    pytorch = TraversabilityRuntime(run)
    fp32 = TraversabilityRuntime(export_onnx(run, tmp_path / "model.onnx"))
    int8 = TraversabilityRuntime(export_onnx(run, tmp_path / "model_int8.onnx", int8=True))
    rng = np.random.default_rng(0)
    for size in ((96, 128), (360, 640), (77, 201)):
        frame = rng.integers(0, 255, (*size, 3), dtype=np.uint8)
        reference = pytorch.predict(frame)
        assert reference.shape == size and 0 <= reference.min() and reference.max() <= 1
        assert np.abs(fp32.predict(frame) - reference).max() < 1e-4
        assert np.abs(int8.predict(frame) - reference).max() < INT8_TOLERANCE


def test_predict_writes_pngs_and_overlays(run, synthetic_dataset, tmp_path):
    summary = run_predict(run, synthetic_dataset / "images", tmp_path / "out")
    assert summary["frames"] == 8
    png = cv2.imread(str(tmp_path / "out" / "frame_000000.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint8 and png.shape == (96, 128)
    assert cv2.imread(str(tmp_path / "out" / "overlays" / "frame_000000.png")).shape == (96, 256, 3)


def test_runtime_refusals(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        TraversabilityRuntime(tmp_path / "missing.onnx")
    with pytest.raises(InputError, match="neither a training run nor a model folder"):
        TraversabilityRuntime(tmp_path)
    (tmp_path / "junk.onnx").write_bytes(b"nope")
    with pytest.raises(InputError, match="not a loadable ONNX model"):
        TraversabilityRuntime(tmp_path / "junk.onnx")
