"""Backends and precisions: OpenVINO agrees with ONNX Runtime, the static int8 export agrees with fp32 and
leaves nothing else behind, the folded decode head is the model's own, and bad choices are one sentence."""

import subprocess
import sys

import numpy as np
import pytest
import torch
from transformers import SegformerConfig

from egotrav.deploy.export import FoldedSegformer, run_export
from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError
from egotrav.model.estimator import EstimatorConfig, TraversabilityEstimator

from ..conftest import INT8_TOLERANCE



@pytest.fixture(autouse=True)
def openvino_cache_in_tmp(tmp_path, monkeypatch):
    """OpenVINO's compiled-model cache goes to the user's cache folder; tests keep theirs out of it."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


def tiny_estimator(adaptor: str = "conv1x1") -> TraversabilityEstimator:
    """A small random Segformer estimator whose batch norm is not the identity, so all of the fold is tested."""
    torch.manual_seed(0)
    segformer = SegformerConfig(hidden_sizes=[8, 16, 24, 32], decoder_hidden_size=32, num_attention_heads=[1, 1, 2, 2],
                                num_labels=5)
    model = TraversabilityEstimator(EstimatorConfig(segformer=segformer.to_dict(), adaptor=adaptor, image_size=64))
    norm = model.segformer.decode_head.batch_norm
    with torch.no_grad():
        norm.running_mean.normal_(0, 0.5), norm.running_var.uniform_(0.5, 2), norm.weight.normal_(1, 0.3), norm.bias.normal_(0, 0.3)
    return model.eval()


def frames():
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (*size, 3), dtype=np.uint8) for size in ((96, 128), (77, 201))]


@pytest.mark.parametrize("adaptor", ["conv1x1", "unet"])
def test_the_folded_decode_head_computes_the_models_logits(adaptor):
    model = tiny_estimator(adaptor)
    x = torch.randn(2, 3, 64, 96)
    with torch.no_grad():
        logits = model.traversability_logits(x)
        assert logits.shape == (2, 1, 16, 24)
        assert torch.allclose(torch.sigmoid(torch.nn.functional.interpolate(logits, size=(64, 96), mode="bilinear")), model(x))
        if adaptor == "conv1x1":
            assert (FoldedSegformer(model)(x) - logits).abs().max() < 1e-5


def test_openvino_agrees_with_onnxruntime_from_onnx_and_from_ir(trained_model):
    reference = TraversabilityRuntime(trained_model["model"])
    runtimes = [TraversabilityRuntime(trained_model["fp32"], "onnxruntime", "fp32"),
                TraversabilityRuntime(trained_model["fp32"], "openvino", "fp32"),
                TraversabilityRuntime(trained_model["fp32"].with_suffix(".xml"), "openvino", "fp32")]
    for frame in frames():
        expected = reference.predict(frame)
        for runtime in runtimes:
            assert np.abs(runtime.predict(frame) - expected).max() < 1e-4, runtime.backend


def test_int8_is_static_quantisation_close_to_fp32_and_leaves_no_stray_file(trained_model):
    import onnx

    assert trained_model["int8_files"] == ["model.bin", "model.onnx", "model.xml"]
    ops = {node.op_type for node in onnx.load(str(trained_model["int8"])).graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    fp32 = TraversabilityRuntime(trained_model["fp32"], "onnxruntime")
    for runtime in (TraversabilityRuntime(trained_model["int8"], "onnxruntime"), TraversabilityRuntime(trained_model["int8"], "openvino"),
                    TraversabilityRuntime(trained_model["int8"].with_suffix(".xml"), precision="int8")):
        assert runtime.precision == "int8"
        for frame in frames():
            assert np.abs(runtime.predict(frame) - fp32.predict(frame)).max() < INT8_TOLERANCE


def test_exported_models_are_served_without_torch_or_transformers(trained_model):
    for path, backend in ((trained_model["fp32"], "onnxruntime"), (trained_model["fp32"], "openvino"), (trained_model["int8"].with_suffix(".xml"), "auto")):
        code = ("import sys, numpy; from egotrav.deploy.runtime import TraversabilityRuntime; "
                f"TraversabilityRuntime({str(path)!r}, {backend!r}).predict(numpy.zeros((48, 64, 3), numpy.uint8)); "
                "print(sorted(m for m in ('torch', 'transformers') if m in sys.modules))")
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert result.stdout.strip() == "[]", result.stderr


def test_bad_choices_are_one_sentence(trained_model, tmp_path):
    refusals = [
        (lambda: TraversabilityRuntime(trained_model["fp32"], backend="tensorflow"), "--backend must be one of"),
        (lambda: TraversabilityRuntime(trained_model["fp32"], precision="fp16"), "--precision must be one of"),
        (lambda: TraversabilityRuntime(trained_model["fp32"], "onnxruntime", "bf16"), "bf16 needs the openvino backend"),
        (lambda: TraversabilityRuntime(trained_model["fp32"], precision="int8"), "export it with --int8"),
        (lambda: TraversabilityRuntime(trained_model["int8"], precision="fp32"), "int8 weights"),
        (lambda: TraversabilityRuntime(trained_model["fp32"].with_suffix(".xml"), "onnxruntime"), "is OpenVINO IR"),
        (lambda: TraversabilityRuntime(trained_model["model"], "openvino"), "is a PyTorch model"),
        (lambda: TraversabilityRuntime(trained_model["fp32"], "onnxruntime").predict(np.zeros((8, 8), np.uint8)), "H x W x 3"),
        (lambda: run_export(trained_model["model"], tmp_path / "m.onnx", int8=True), "--int8 needs --calibration"),
        (lambda: run_export(trained_model["model"], tmp_path / "m.onnx", int8=True, calibration=tmp_path), "holds no images"),
        (lambda: run_export(trained_model["model"], tmp_path / "m.onnx", calibration=tmp_path), "--calibration is for --int8"),
        (lambda: run_export(trained_model["model"], tmp_path / "m.onnx", format="tflite"), "--format must be one of"),
        (lambda: run_export(trained_model["model"], tmp_path / "m.xml"), "--out must name an .onnx file"),
    ]
    for call, message in refusals:
        with pytest.raises(InputError, match=message):
            call()
    assert not list(tmp_path.iterdir())


def test_the_cli_exports_ir_and_predicts_and_maps_with_the_chosen_backend(trained_model, data_dir, tmp_path):
    """`export --format openvino`, then `predict` and `map --model` with --backend/--precision: the outputs
    name the runtime that served them, and the map reports its loop rate."""
    import json

    from ..test_cli import egotrav

    onnx = tmp_path / "export" / "model.onnx"
    result = egotrav("export", trained_model["model"], "--out", onnx, "--format", "openvino")
    assert result.returncode == 0, result.stderr
    assert onnx.is_file() and onnx.with_suffix(".xml").is_file() and onnx.with_suffix(".bin").is_file()
    folder = data_dir / "kitti_depth"
    result = egotrav("predict", onnx.with_suffix(".xml"), folder / "rgb", "--out", tmp_path / "pred",
                     "--backend", "openvino", "--precision", "fp32")
    assert result.returncode == 0, result.stderr
    assert len(list((tmp_path / "pred").glob("*.png"))) == len(list((folder / "rgb").iterdir()))
    result = egotrav("map", folder, "--calib", folder / "intrinsics.txt", "--depth-scale", 256, "--size", 20,
                     "--resolution", 0.2, "--model", trained_model["int8"], "--backend", "onnxruntime",
                     "--precision", "int8", "--out", tmp_path / "map")
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "map" / "map.json").read_text())
    assert summary["semantic"] == "model (onnxruntime int8)" and summary["loop_hz"] > 0
