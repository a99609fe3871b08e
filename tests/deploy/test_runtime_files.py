"""An exported file is checked when it is loaded, by either backend: metadata that is not JSON, sizes out of
range, an unknown channel order or precision, and a graph with other input or output names are each one
sentence, before any frame is read."""

import numpy as np
import pytest

from egotrav.deploy.runtime import TraversabilityRuntime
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
    assert (runtime.image_size, runtime.channels, runtime.precision) == (32, "RGB", "fp32")
    assert runtime.predict(np.zeros((40, 50, 3), np.uint8)).shape == (40, 50)


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_file_is_one_sentence_at_load(tmp_path, backend, case):
    made, words = BAD[case]
    path = write_tiny_onnx(tmp_path / "m.onnx", **made)
    with pytest.raises(InputError, match="m.onnx") as refusal:
        TraversabilityRuntime(path, backend)
    assert words in str(refusal.value) and "\n" not in str(refusal.value)
