"""`egotrav export`: the estimator as ONNX with dynamic batch, height and width, optionally int8 and OpenVINO IR.

The graph ends at the adaptor's logits at the backbone's resolution (1/4 of the input for Segformer): the
runtime resizes them once, straight to the frame's size, and applies the sigmoid. Segformer's decode head
is folded on the way out, exactly up to float rounding: its per-stage projections, the fusing 1x1
convolution and the batch norm are linear, and bilinear upsampling commutes with per-pixel linear maps, so
each stage's projection, fusion and normalisation become one 1x1 convolution at the stage's own
resolution, and the 150-class classifier with the 1x1 adaptor becomes one 256-to-1 convolution. Most of
the decode head's work (a 1024-channel convolution at 1/4 size) disappears; the encoder is untouched.
Measured on the 2-core AMD EPYC, a 640x360 frame in ONNX Runtime: 117 ms with the full head and a full-size
output resized again, 67 ms folded and resized once.

The preprocessing (training size, normalisation, channel order) and the precision are stored in the
file's metadata, so the runtime needs nothing else. `int8` is a static post-training quantisation of the
whole network (egotrav.deploy.quantize), calibrated on frames of the run's dataset.
"""

from __future__ import annotations

import io
import json
import sys
import warnings
from pathlib import Path

import torch
from torch import nn

from egotrav.deploy.runtime import OUTPUT_NAME, PRECISION_KEY, PREPROCESSING_KEY
from egotrav.errors import InputError
from egotrav.files import write_file
from egotrav.model.estimator import TraversabilityEstimator
from egotrav.model.preprocess import CHANNELS

OPSET = 17
FORMATS = ("onnx", "openvino")


class FoldedSegformer(nn.Module):
    """A Segformer + 1x1 conv estimator's logits with the decode head folded (see the module docstring)."""

    def __init__(self, model: TraversabilityEstimator):
        super().__init__()
        self.encoder = model.segformer.segformer
        head = model.segformer.decode_head
        hidden, stages = head.config.decoder_hidden_size, len(head.linear_projections)
        norm = head.batch_norm
        with torch.no_grad():  # folded in float64, so the fold adds no rounding of its own
            scale = norm.weight.double() / torch.sqrt(norm.running_var.double() + norm.eps)
            shift = norm.bias.double() - scale * norm.running_mean.double()
            fuse = head.linear_fuse.weight[:, :, 0, 0].double() * scale[:, None]
            self.stages = nn.ModuleList()
            for index, projection in enumerate(head.linear_projections):
                block = fuse[:, (stages - 1 - index) * hidden : (stages - index) * hidden]  # concatenated deepest first
                conv = nn.Conv2d(projection.proj.in_features, hidden, 1)
                conv.weight.copy_((block @ projection.proj.weight.double())[:, :, None, None])
                conv.bias.copy_(block @ projection.proj.bias.double() + (shift if index == 0 else 0))
                self.stages.append(conv)
            adaptor = model.adaptor.weight[:, :, 0, 0].double()
            self.classifier = nn.Conv2d(hidden, 1, 1)
            self.classifier.weight.copy_((adaptor @ head.classifier.weight[:, :, 0, 0].double())[:, :, None, None])
            self.classifier.bias.copy_(adaptor @ head.classifier.bias.double() + model.adaptor.bias.double())

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        features = self.encoder(pixel_values, output_hidden_states=True).hidden_states
        hidden = self.stages[0](features[0])
        for stage, feature in zip(self.stages[1:], features[1:], strict=True):
            hidden = hidden + nn.functional.interpolate(
                stage(feature), size=features[0].shape[-2:], mode="bilinear", align_corners=False
            )
        return self.classifier(torch.relu(hidden))


class Logits(nn.Module):
    """Any other estimator (U-Net adaptor, SAM backbone): its logits, unfolded."""

    def __init__(self, model: TraversabilityEstimator):
        super().__init__()
        self.model = model

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        return self.model.traversability_logits(pixel_values)


def export_graph(model: TraversabilityEstimator) -> nn.Module:
    """The module that is exported: folded where the architecture allows it."""
    foldable = model.config.backbone == "segformer" and model.config.adaptor == "conv1x1"
    return (FoldedSegformer(model) if foldable else Logits(model)).eval()


def _float_graph(model):
    """The estimator traced into an ONNX graph with dynamic batch, height and width, kept in memory (an int8
    export leaves no other file behind)."""
    import onnx

    size = model.config.image_size
    buffer = io.BytesIO()
    with warnings.catch_warnings():  # the tracer warns about Python control flow it freezes; tests check the graph
        warnings.simplefilter("ignore")
        torch.onnx.export(
            export_graph(model),
            (torch.zeros(1, 3, size, size),),
            buffer,
            input_names=["pixel_values"],
            output_names=[OUTPUT_NAME],
            dynamic_axes={
                "pixel_values": {0: "batch", 2: "height", 3: "width"},
                OUTPUT_NAME: {0: "batch", 2: "logit_height", 3: "logit_width"},
            },
            opset_version=OPSET,
            dynamo=False,
        )
    return onnx.load_from_string(buffer.getvalue())


def run_export(run: Path, out: Path, int8: bool = False, calibration: Path | None = None, format: str = "onnx") -> Path:
    """Write `out` (.onnx) and, with format="openvino", OpenVINO IR beside it (`out` with .xml and .bin).
    int8 needs `calibration`, a dataset folder (or image folder) of the run's kind of frames."""
    import onnx

    if format not in FORMATS:
        raise InputError(f"--format must be one of {', '.join(FORMATS)}, not {format!r}")
    if int8 and calibration is None:
        raise InputError("--int8 needs --calibration DATASET, a dataset folder of the frames the run was trained on")
    if calibration is not None and not int8:
        raise InputError("--calibration is for --int8 only: an fp32 export needs no calibration frames")
    out = Path(out)
    if out.suffix != ".onnx":
        raise InputError(f"--out must name an .onnx file, not {out}")
    from egotrav.model.estimator import load_estimator

    model = load_estimator(Path(run))
    preprocessing = {
        "image_size": model.config.image_size,
        "image_mean": model.config.image_mean,
        "image_std": model.config.image_std,
        "channels": getattr(model.config, "channels", CHANNELS),
    }
    if int8 and calibration is not None:  # --int8 without a calibration was refused above
        from egotrav.deploy.quantize import calibration_frames

        frames = calibration_frames(Path(calibration), preprocessing)  # refuses a bad folder before the export
    graph = _float_graph(model)
    if int8:
        from egotrav.deploy.quantize import check_int8, quantize_int8

        float_graph, graph = graph, quantize_int8(graph, frames)
        difference = check_int8(float_graph, graph, frames)
        print(
            f"egotrav export: int8 probabilities differ from fp32 by {difference:.4f} on average on the calibration "
            "frames",
            file=sys.stderr,
        )
    graph.metadata_props.add(key=PREPROCESSING_KEY, value=json.dumps(preprocessing))
    graph.metadata_props.add(key=PRECISION_KEY, value="int8" if int8 else "fp32")
    out.parent.mkdir(parents=True, exist_ok=True)
    write_file(out, lambda temporary: onnx.save(graph, str(temporary)))
    if format == "openvino":
        import openvino
        from openvino.tools.ovc import convert_model  # by name: the runtime imports openvino without it

        # the ONNX metadata travels into the IR; fp32 weights stay fp32
        openvino.save_model(convert_model(str(out)), str(out.with_suffix(".xml")), compress_to_fp16=False)
    return out
