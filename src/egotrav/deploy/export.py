"""`egotrav export`: the estimator as ONNX with dynamic batch, height and width, optionally int8.

The preprocessing (training size, normalisation) is stored in the file's metadata, so the runtime needs
nothing else. int8 is ONNX Runtime's dynamic quantisation of the MatMul weights (attention and MLPs):
measured on this project's 2-core x86_64 machine at 640x360, quantising the convolutions as well made
inference three times slower (349 ms against 118 ms), MatMul alone runs as fast as fp32.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import torch

from egotrav.deploy.runtime import PREPROCESSING_KEY, model_folder
from egotrav.errors import InputError
from egotrav.model.estimator import TraversabilityEstimator
from egotrav.model.preprocess import CHANNELS

OPSET = 17


def export_onnx(run: Path, out: Path, int8: bool = False) -> Path:
    import onnx

    model = TraversabilityEstimator.from_pretrained(model_folder(Path(run))).eval()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fp32 = out if not int8 else out.with_name(out.stem + ".fp32.onnx")
    size = model.config.image_size
    example = torch.zeros(1, 3, size, size)
    axes = {0: "batch", 2: "height", 3: "width"}
    with warnings.catch_warnings():  # the tracer warns about Python control flow it freezes; the graph is checked by tests
        warnings.simplefilter("ignore")
        torch.onnx.export(model, (example,), str(fp32), input_names=["pixel_values"], output_names=["traversability"],
                          dynamic_axes={"pixel_values": axes, "traversability": axes}, opset_version=OPSET, dynamo=False)
    graph = onnx.load(str(fp32))
    preprocessing = {"image_size": size, "image_mean": model.config.image_mean, "image_std": model.config.image_std,
                     "channels": getattr(model.config, "channels", CHANNELS)}
    graph.metadata_props.add(key=PREPROCESSING_KEY, value=json.dumps(preprocessing))
    onnx.save(graph, str(fp32))
    if int8:
        from onnxruntime.quantization import QuantType, quantize_dynamic

        quantize_dynamic(str(fp32), str(out), weight_type=QuantType.QInt8, op_types_to_quantize=["MatMul"])
        quantized = onnx.load(str(out))
        if not any(p.key == PREPROCESSING_KEY for p in quantized.metadata_props):
            quantized.metadata_props.add(key=PREPROCESSING_KEY, value=json.dumps(preprocessing))
            onnx.save(quantized, str(out))
    if not out.is_file():
        raise InputError(f"the export did not write {out}")
    return out
