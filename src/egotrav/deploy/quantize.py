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

from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.io.video import IMAGE_SUFFIXES
from egotrav.model.preprocess import preprocess

#: At most this many calibration frames, evenly spaced over the dataset.
CALIBRATION_FRAMES = 300


def calibration_frames(folder: Path, preprocessing: dict, limit: int = CALIBRATION_FRAMES) -> list[np.ndarray]:
    """Model inputs (1 x 3 x H x W) of up to `limit` images of a dataset folder (its images/) or an image folder."""
    images = folder / "images" if (folder / "images").is_dir() else folder
    files = sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES) if images.is_dir() else []
    if not files:
        raise InputError(f"--calibration {folder} holds no images (give a dataset folder with images/)")
    chosen = [files[i] for i in np.linspace(0, len(files) - 1, min(limit, len(files))).round().astype(int)]
    frames = []
    for path in dict.fromkeys(chosen):
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{path} is not a readable image")
        frames.append(preprocess(image, preprocessing["image_size"], preprocessing["image_mean"],
                                 preprocessing["image_std"], preprocessing["channels"])[None])
    return frames


def quantize_int8(model, frames: list[np.ndarray]):
    """An ONNX ModelProto quantised to int8 (QuantizeLinear/DequantizeLinear pairs), calibrated on `frames`."""
    import nncf
    from nncf.quantization.advanced_parameters import AdvancedQuantizationParameters, QuantizationParameters

    # Per-tensor activations: NNCF would quantise each depthwise convolution's input per channel, but in
    # Segformer's Mix-FFN that quantiser lands before the tokens are reshaped into an image, on the token
    # axis, which ties the graph to the calibration frames' size.
    per_tensor = AdvancedQuantizationParameters(activations_quantization_params=QuantizationParameters(per_channel=False))
    dataset = nncf.Dataset(frames, lambda pixels: {"pixel_values": pixels})
    return nncf.quantize(model, dataset, model_type=nncf.ModelType.TRANSFORMER, subset_size=len(frames),
                         advanced_parameters=per_tensor)
