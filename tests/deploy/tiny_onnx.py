"""A tiny exported model built node by node (its logits are the frame's mean over channels): the runtime's
real loading path in milliseconds, with its metadata and graph names as each test wants them."""

from __future__ import annotations

import json
from pathlib import Path

import onnx
from onnx import TensorProto, helper

from egotrav.deploy.runtime import PRECISION_KEY, PREPROCESSING_KEY

GOOD = {"image_size": 32, "image_mean": [0.5, 0.5, 0.5], "image_std": [0.25, 0.25, 0.25], "channels": "RGB"}


def write_tiny_onnx(path: Path, preprocessing: dict | str | None = None, precision: str | None = "fp32",
                    inputs: tuple[str, ...] = ("pixel_values",), output: str = "logits", channels: int = 3,
                    keepdims: bool = True) -> Path:
    """`preprocessing`: the metadata as a dict (GOOD when None) or as raw text; `precision` None leaves it out;
    `channels` of the input; without `keepdims` the output is N x H x W."""
    dims = ["batch", channels, "height", "width"]
    out_dims = ["batch", 1, "height", "width"] if keepdims else ["batch", "height", "width"]
    graph = helper.make_graph(
        [helper.make_node("ReduceMean", [inputs[0]], [output], axes=[1], keepdims=int(keepdims))], "tiny",
        [helper.make_tensor_value_info(name, TensorProto.FLOAT, dims) for name in inputs],
        [helper.make_tensor_value_info(output, TensorProto.FLOAT, out_dims)])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    text = preprocessing if isinstance(preprocessing, str) else json.dumps(GOOD if preprocessing is None else preprocessing)
    model.metadata_props.add(key=PREPROCESSING_KEY, value=text)
    if precision is not None:
        model.metadata_props.add(key=PRECISION_KEY, value=precision)
    path.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(path))
    return path
