"""What every estimator sees: a BGR uint8 frame resized so its shorter side is the training size, in the
channel order the model was trained on, normalised by the model's mean and standard deviation; and what
becomes of what it gives back: its low-resolution logits resized once, straight to the frame's size, then
the sigmoid.

NumPy and OpenCV only, so a runtime serving an exported model needs neither torch nor transformers; the
training data loader wraps the same arrays in tensors.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

#: Segformer's input normalisation (ImageNet statistics), stored with every estimator and exported model.
IMAGE_MEAN = (0.485, 0.456, 0.406)
IMAGE_STD = (0.229, 0.224, 0.225)
#: The channel order estimators are trained on (frames are decoded as BGR).
CHANNELS: Literal["RGB", "BGR"] = "RGB"


def resize_shorter(image: np.ndarray, side: int, interpolation: int) -> np.ndarray:
    """`image` resized so that its shorter side is `side` pixels, keeping its aspect ratio."""
    height, width = image.shape[:2]
    scale = side / min(height, width)
    return cv2.resize(image, (max(1, round(width * scale)), max(1, round(height * scale))), interpolation=interpolation)


def preprocess(
    image_bgr: np.ndarray, shorter_side: int, mean=IMAGE_MEAN, std=IMAGE_STD, channels: str = CHANNELS
) -> np.ndarray:
    """A BGR uint8 frame to the model's input: 3 x H x W float32, resized, reordered and normalised."""
    pixels = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB) if channels == "RGB" else image_bgr
    pixels = resize_shorter(pixels, shorter_side, cv2.INTER_AREA).astype(np.float32) / 255
    pixels = (pixels - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    return np.ascontiguousarray(pixels.transpose(2, 0, 1))


def sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 + 0.5 * np.tanh(0.5 * x)  # no overflow for large logits, unlike 1 / (1 + exp(-x))


def logits_to_frame(logits: np.ndarray, height: int, width: int) -> np.ndarray:
    """An h x w logit map to H x W float32 traversability in [0, 1]."""
    return sigmoid(cv2.resize(logits, (width, height), interpolation=cv2.INTER_LINEAR)).astype(np.float32)
