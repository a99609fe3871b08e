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

#: Measured: static int8 moves predictions of the briefly trained test model by about 0.004.
INT8_TOLERANCE = 0.02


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


def test_onnx_matches_pytorch_at_any_size(run, synthetic_dataset, tmp_path):
    import onnxruntime
    import torch

    pytorch = TraversabilityRuntime(run)
    fp32 = TraversabilityRuntime(export_onnx(run, tmp_path / "model.onnx"))
    int8 = TraversabilityRuntime(export_onnx(run, tmp_path / "model_int8.onnx", int8=True, calibration=synthetic_dataset))
    model = TraversabilityEstimator.from_pretrained(run / "best").eval()
    session = onnxruntime.InferenceSession(str(tmp_path / "model.onnx"), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    for size in ((96, 128), (360, 640), (77, 201)):
        x = torch.randn(1, 3, *size)
        with torch.no_grad():  # the graph's own output: logits at 1/4 of its input, as the model computes them
            logits = model.traversability_logits(x).numpy()
        assert np.abs(session.run(None, {"pixel_values": x.numpy()})[0] - logits).max() < 1e-4
        frame = rng.integers(0, 255, (*size, 3), dtype=np.uint8)
        reference = pytorch.predict(frame)
        assert reference.shape == size and 0 <= reference.min() and reference.max() <= 1
        assert np.abs(fp32.predict(frame) - reference).max() < 1e-4
        assert np.abs(int8.predict(frame) - reference).max() < INT8_TOLERANCE


def test_the_runtime_resizes_once_what_the_model_resizes_twice(run):
    """The runtime's one resize of the logits, straight to the frame, against the model's full-size output
    resized again; the two interpolations differ slightly, the predictions hardly."""
    import torch

    from egotrav.model.preprocess import preprocess

    model = TraversabilityEstimator.from_pretrained(run / "best").eval()
    frame = np.random.default_rng(1).integers(0, 255, (90, 160, 3), dtype=np.uint8)
    with torch.no_grad():
        full = model(torch.from_numpy(preprocess(frame, model.config.image_size)[None]))[0, 0].numpy()
    twice = cv2.resize(full, (160, 90), interpolation=cv2.INTER_LINEAR)
    assert np.abs(TraversabilityRuntime(run).predict(frame) - twice).max() < 0.02


@pytest.mark.filterwarnings("ignore")  # the legacy exporter's own warnings
def test_files_exported_before_the_logits_output_still_serve(run, tmp_path):
    """Older exports end at the full-size sigmoid, named traversability; the runtime reads them as before."""
    import json

    import onnx
    import torch

    from egotrav.deploy.runtime import PREPROCESSING_KEY

    model = TraversabilityEstimator.from_pretrained(run / "best").eval()
    axes = {0: "batch", 2: "height", 3: "width"}
    torch.onnx.export(model, (torch.zeros(1, 3, 64, 64),), str(tmp_path / "old.onnx"), input_names=["pixel_values"],
                      output_names=["traversability"], dynamic_axes={"pixel_values": axes, "traversability": axes},
                      opset_version=17, dynamo=False)
    graph = onnx.load(str(tmp_path / "old.onnx"))
    graph.metadata_props.add(key=PREPROCESSING_KEY, value=json.dumps({"image_size": 64}))
    onnx.save(graph, str(tmp_path / "old.onnx"))
    frame = np.random.default_rng(2).integers(0, 255, (90, 160, 3), dtype=np.uint8)
    old = TraversabilityRuntime(tmp_path / "old.onnx").predict(frame)
    assert old.shape == (90, 160) and np.abs(old - TraversabilityRuntime(run).predict(frame)).max() < 0.02


def test_predict_writes_pngs_and_overlays(run, synthetic_dataset, tmp_path):
    summary = run_predict(run, synthetic_dataset / "images", tmp_path / "out", threshold=0.5)
    assert summary["frames"] == 8 and (summary["backend"], summary["precision"]) == ("pytorch", "fp32")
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
