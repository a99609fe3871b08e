"""A model file is checked when it is loaded, by either backend: an export's metadata that is not JSON, sizes
out of range, an unknown channel order or precision, a graph with other input or output names or shapes, and
a model folder's config.json out of range are each one sentence, before any frame is read."""

import numpy as np
import pytest

from egotrav.deploy.runtime import TraversabilityRuntime, native_bf16
from egotrav.errors import InputError

from .tiny_onnx import GOOD, write_tiny_onnx

BAD = {
    "not JSON": ({"preprocessing": "{image_size: 32"}, "not a JSON object"),
    "a JSON list": ({"preprocessing": "[32]"}, "not a JSON object"),
    "no image size": ({"preprocessing": {"channels": "RGB"}}, "image_size None"),
    "image size 0": ({"preprocessing": {**GOOD, "image_size": 0}}, "image_size 0,"),
    "image size 200000": ({"preprocessing": {**GOOD, "image_size": 200000}}, "image_size 200000"),
    "image size as text": ({"preprocessing": {**GOOD, "image_size": "64"}}, "image_size '64'"),
    "image size true": ({"preprocessing": {**GOOD, "image_size": True}}, "image_size True"),
    "channels xyz": ({"preprocessing": {**GOOD, "channels": "xyz"}}, "channels 'xyz'"),
    "two means": ({"preprocessing": {**GOOD, "image_mean": [0.5, 0.5]}}, "image_mean"),
    "zero std": ({"preprocessing": {**GOOD, "image_std": [0.2, 0, 0.2]}}, "image_std"),
    "unknown precision": ({"precision": "fp16"}, "egotrav_precision 'fp16'"),
    "another input": ({"inputs": ("image",)}, "its inputs are ['image']"),
    "two inputs": ({"inputs": ("pixel_values", "depth")}, "its inputs are ['pixel_values', 'depth']"),
    "another output": ({"output": "mask"}, "first output ['mask']"),
    "one channel in": ({"channels": 1}, "it takes ['?', 1, '?', '?']"),
    "no channel axis out": ({"keepdims": False}, "gives ['?', '?', '?']"),
}


@pytest.fixture(autouse=True)
def openvino_cache_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
def test_a_good_tiny_file_serves(tmp_path, backend):
    runtime = TraversabilityRuntime(write_tiny_onnx(tmp_path / "m.onnx"), backend)
    assert (runtime.image_size, runtime.channels) == (32, "RGB")
    # `auto` precision: the file's fp32, or bf16 on OpenVINO where the CPU has it natively and it ran faster
    assert runtime.precision == "fp32" or (backend == "openvino" and native_bf16() and runtime.precision == "bf16")
    assert runtime.predict(np.zeros((40, 50, 3), np.uint8)).shape == (40, 50)


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_file_is_one_sentence_at_load(tmp_path, backend, case):
    made, words = BAD[case]
    path = write_tiny_onnx(tmp_path / "m.onnx", **made)
    with pytest.raises(InputError, match="m.onnx") as refusal:
        TraversabilityRuntime(path, backend)
    assert words in str(refusal.value) and "\n" not in str(refusal.value)


def test_a_model_folder_with_an_edited_config_is_one_sentence(tmp_path):
    """A PyTorch model folder's config.json is read as strictly as an exported file's metadata."""
    import json

    import torch
    from transformers import SegformerConfig

    from egotrav.model.estimator import EstimatorConfig, TraversabilityEstimator

    torch.manual_seed(0)
    segformer = SegformerConfig(hidden_sizes=[8, 8, 8, 8], decoder_hidden_size=8, num_attention_heads=[1, 1, 1, 1])
    TraversabilityEstimator(EstimatorConfig(segformer=segformer.to_dict(), image_size=64)).save_pretrained(tmp_path / "model")
    assert TraversabilityRuntime(tmp_path / "model").predict(np.zeros((40, 50, 3), np.uint8)).shape == (40, 50)
    config = json.loads((tmp_path / "model" / "config.json").read_text())
    for size in (0, 200000, "64"):  # the only preprocessing value a config.json holds (the rest is fixed)
        (tmp_path / "model" / "config.json").write_text(json.dumps({**config, "image_size": size}))
        with pytest.raises(InputError, match=f"image_size {size!r},"):
            TraversabilityRuntime(tmp_path / "model")
