"""One `predict` for a trained estimator, whether a PyTorch run (or model folder) or an ONNX file.

Frames of any size in, traversability of the same size out: the runtime resizes each frame so its
shorter side is the training size, normalises it as in training, and scales the prediction back.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.model.preprocess import CHANNELS, IMAGE_MEAN, IMAGE_STD, preprocess

#: ONNX metadata key holding the preprocessing (image_size, image_mean, image_std).
PREPROCESSING_KEY = "egotrav_preprocessing"


def model_folder(path: Path) -> Path:
    """A run's best checkpoint (else its last), or the model folder itself."""
    for candidate in (path / "best", path / "last", path):
        if (candidate / "config.json").is_file():
            return candidate
    raise InputError(f"{path} is neither a training run nor a model folder (no config.json)")


class TraversabilityRuntime:
    def __init__(self, path: str | Path, threads: int | None = None):
        path = Path(path)
        if not path.exists():
            raise InputError(f"{path} does not exist")
        if path.suffix == ".onnx":
            import onnxruntime

            options = onnxruntime.SessionOptions()
            if threads:
                options.intra_op_num_threads = threads
            try:
                self.session = onnxruntime.InferenceSession(str(path), options, providers=onnxruntime.get_available_providers())
            except Exception as error:  # ONNX Runtime raises its own error classes
                raise InputError(f"{path} is not a loadable ONNX model ({str(error).splitlines()[0]})") from None
            meta = self.session.get_modelmeta().custom_metadata_map
            if PREPROCESSING_KEY not in meta:
                raise InputError(f"{path} was not exported by egotrav export (no preprocessing metadata)")
            settings = json.loads(meta[PREPROCESSING_KEY])
            self.image_size = settings["image_size"]
            self.mean, self.std = settings.get("image_mean", IMAGE_MEAN), settings.get("image_std", IMAGE_STD)
            self.channels = settings.get("channels", CHANNELS)
            self.model = None
        else:
            import torch

            from egotrav.model.estimator import TraversabilityEstimator

            if threads:
                torch.set_num_threads(threads)
            self.device = "cuda" if torch.cuda.is_available() else "cpu"
            self.model = TraversabilityEstimator.from_pretrained(model_folder(path)).eval().to(self.device)
            config = self.model.config
            self.image_size, self.mean, self.std = config.image_size, config.image_mean, config.image_std
            self.channels = getattr(config, "channels", CHANNELS)
            self.session = None

    def predict(self, frame_bgr: np.ndarray) -> np.ndarray:
        """H x W float32 traversability in [0, 1] for a BGR uint8 frame of any size."""
        pixels = preprocess(frame_bgr, self.image_size, self.mean, self.std, self.channels)[None]
        if self.session is not None:
            output = self.session.run(None, {"pixel_values": pixels})[0][0, 0]
        else:
            import torch

            with torch.no_grad():
                output = self.model(torch.from_numpy(pixels).to(self.device))[0, 0].cpu().numpy()
        height, width = frame_bgr.shape[:2]
        return cv2.resize(output, (width, height), interpolation=cv2.INTER_LINEAR).clip(0, 1).astype(np.float32)
