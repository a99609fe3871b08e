"""The paper's metrics against binary human labels (0 non-traversable, 255 traversable, 128 ignore).

A prediction in [0, 1] is traversable at or above the threshold. Precision and recall are computed for
the traversable and the non-traversable class, each over all pixels of the set, and reported as the mean
of the two classes (the paper's table note); IoU is the traversable class's; RMSE is between the
continuous prediction and the binary label. Ignored pixels take no part.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TRAVERSABLE, NON_TRAVERSABLE, IGNORE = 255, 0, 128


@dataclass
class Counts:
    """Confusion counts (traversable = positive) and the squared error, summed over pixels."""

    tp: int = 0
    fp: int = 0
    fn: int = 0
    tn: int = 0
    squared_error: float = 0.0
    images: int = 0

    def add(self, prediction: np.ndarray, label: np.ndarray, threshold: float = 0.5) -> "Counts":
        if prediction.shape != label.shape:
            raise ValueError(f"prediction {prediction.shape} and label {label.shape} differ in size")
        valid = label != IGNORE
        truth = label[valid] == TRAVERSABLE
        value = prediction[valid].astype(np.float64)
        predicted = value >= threshold
        self.tp += int(np.sum(predicted & truth))
        self.fp += int(np.sum(predicted & ~truth))
        self.fn += int(np.sum(~predicted & truth))
        self.tn += int(np.sum(~predicted & ~truth))
        self.squared_error += float(np.sum((value - truth) ** 2))
        self.images += 1
        return self

    def __iadd__(self, other: "Counts") -> "Counts":
        for name in ("tp", "fp", "fn", "tn", "squared_error", "images"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        return self

    def summary(self) -> dict:
        def ratio(a, b):
            return a / b if b else float("nan")

        pixels = self.tp + self.fp + self.fn + self.tn
        precision = {
            "traversable": ratio(self.tp, self.tp + self.fp),
            "non_traversable": ratio(self.tn, self.tn + self.fn),
        }
        recall = {
            "traversable": ratio(self.tp, self.tp + self.fn),
            "non_traversable": ratio(self.tn, self.tn + self.fp),
        }
        return {
            "precision": (precision["traversable"] + precision["non_traversable"]) / 2,
            "recall": (recall["traversable"] + recall["non_traversable"]) / 2,
            "iou": ratio(self.tp, self.tp + self.fp + self.fn),
            "rmse": float(np.sqrt(ratio(self.squared_error, pixels))),
            "precision_traversable": precision["traversable"],
            "precision_non_traversable": precision["non_traversable"],
            "recall_traversable": recall["traversable"],
            "recall_non_traversable": recall["non_traversable"],
            "images": self.images,
            "pixels": pixels,
            "predicted_traversable": self.tp + self.fp,
        }
