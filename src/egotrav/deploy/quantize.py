"""Static post-training int8 quantisation of an exported estimator with NNCF, calibrated on real frames.

The whole network is quantised (convolutions and attention MatMuls, activations and weights), with NNCF's
transformer preset, which keeps the softmax, layer norms and GELUs in float. Calibration frames are
preprocessed exactly as the runtime will see them, at their own sizes; a few hundred are plenty (NNCF
collects per-tensor ranges) and more only make the export slower.

NNCF rather than ONNX Runtime's static quantiser (QDQ, per-channel weights), measured on the 2-core AMD EPYC
(AVX2, no VNNI) with the demo's estimator: ONNX Runtime's ran 80 ms against NNCF's 93 in ONNX Runtime but
134 against 120 in OpenVINO, with twice the largest error (0.09 against 0.05). On a CPU without VNNI or
AMX neither beats fp32 (67 ms); int8 is for CPUs that have them.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.io.lock import refuse_in_use
from egotrav.io.video import IMAGE_SUFFIXES
from egotrav.model.preprocess import preprocess, sigmoid

#: At most this many calibration frames, evenly spaced over the dataset.
CALIBRATION_FRAMES = 300
#: A calibration image whose grey levels vary less than this (standard deviation) is blank, and one whose mean
#: grey level lies outside this range is too dark or too bright to stand for real frames: its ranges would
#: clip them (6 real frames darkened to 4 % gave an int8 model 0.05-0.08 off fp32 on normal frames).
BLANK_STD = 2.0
MEAN_GREY = (16.0, 240.0)
#: The int8 graph is checked against the float one on this many calibration frames ...
CHECK_FRAMES = 20
#: ... and refused when their probabilities differ by more than this on average. The demo's and the tests'
#: int8 estimators differ by 0.0003-0.004 from fp32.
INT8_TOLERANCE = 0.05


def evenly_spaced(items: list, count: int) -> list:
    """At most `count` of `items`, evenly spaced from the first to the last."""
    return [items[i] for i in np.linspace(0, len(items) - 1, min(count, len(items))).round().astype(int)]


def calibration_frames(folder: Path, preprocessing: dict, limit: int = CALIBRATION_FRAMES) -> list[np.ndarray]:
    """Model inputs (1 x 3 x H x W) of up to `limit` images of a dataset folder (its images/) or an image folder."""
    if not folder.exists():
        raise InputError(f"--calibration {folder} does not exist")
    refuse_in_use(folder)
    images = folder / "images" if (folder / "images").is_dir() else folder
    files = sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if images.is_dir() else []
    if not files:
        raise InputError(f"--calibration {folder} holds no images (give a dataset folder with images/)")
    chosen = evenly_spaced(files, limit)
    frames, unusable = [], []
    for path in dict.fromkeys(chosen):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{path} is not a readable image")
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if grey.std() < BLANK_STD or not MEAN_GREY[0] <= grey.mean() <= MEAN_GREY[1]:
            unusable.append(path)
            continue
        frames.append(
            preprocess(
                image,
                preprocessing["image_size"],
                preprocessing["image_mean"],
                preprocessing["image_std"],
                preprocessing["channels"],
            )[None]
        )
    if len(unusable) >= len(frames):
        raise InputError(
            f"{len(unusable)} of the {len(unusable) + len(frames)} calibration images of {folder} are "
            f"blank, too dark or too bright (grey spread under {BLANK_STD:g}, or mean outside "
            f"{MEAN_GREY[0]:g}-{MEAN_GREY[1]:g}): int8 ranges learnt from them would clip real frames; "
            "give frames of the run's kind"
        )
    if unusable:
        print(
            f"egotrav export: {len(unusable)} blank, too dark or too bright calibration images left out "
            f"(first {unusable[0].name})",
            file=sys.stderr,
        )
    return frames


def check_int8(float_graph, int8_graph, frames: list[np.ndarray]) -> float:
    """Mean absolute difference of the two graphs' traversability probabilities on up to CHECK_FRAMES of the
    calibration frames; one sentence when it exceeds INT8_TOLERANCE (the int8 export is then not written)."""
    import onnxruntime

    sessions = [
        onnxruntime.InferenceSession(g.SerializeToString(), providers=["CPUExecutionProvider"])
        for g in (float_graph, int8_graph)
    ]
    differences = []
    for pixels in evenly_spaced(frames, CHECK_FRAMES):
        fp32, int8 = (sigmoid(s.run(None, {"pixel_values": pixels})[0]) for s in sessions)
        differences.append(float(np.abs(fp32 - int8).mean()))
    difference = float(np.mean(differences))
    if difference > INT8_TOLERANCE:
        raise InputError(
            f"the int8 model's probabilities differ from fp32 by {difference:.3f} on average on the "
            f"calibration frames (more than {INT8_TOLERANCE}): not written; calibrate on more, and "
            "more varied, frames of the run's kind"
        )
    return difference


def quantize_int8(model, frames: list[np.ndarray]):
    """An ONNX ModelProto quantised to int8 (QuantizeLinear/DequantizeLinear pairs), calibrated on `frames`."""
    import nncf
    from nncf.quantization.advanced_parameters import AdvancedQuantizationParameters, QuantizationParameters

    # Per-tensor activations: NNCF would quantise each depthwise convolution's input per channel, but in
    # Segformer's Mix-FFN that quantiser lands before the tokens are reshaped into an image, on the token
    # axis, which ties the graph to the calibration frames' size.
    per_tensor = AdvancedQuantizationParameters(
        activations_quantization_params=QuantizationParameters(per_channel=False)
    )
    dataset = nncf.Dataset(frames, lambda pixels: {"pixel_values": pixels})
    return nncf.quantize(
        model, dataset, model_type=nncf.ModelType.TRANSFORMER, subset_size=len(frames), advanced_parameters=per_tensor
    )
