"""Semantic segmentation for the refinement step: Mask2Former or Segformer from Hugging Face, class names
mapped to the label rule's roles (crosswalk, road, vegetation, ...) by a class-map file per label set.

A new model needs only a class map; the shipped ones (configs/classmaps/) cover Mapillary Vistas,
Cityscapes and ADE20K, and `auto` picks the one whose class names the model's labels match best.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egotrav import weights
from egotrav.config import read_yaml, shipped_file
from egotrav.errors import InputError

CLASS_MAPS = Path(__file__).resolve().parents[1] / "configs" / "classmaps"


def _load_model(name: str):
    """Model and image processor by Hugging Face id or local folder; the architecture comes from its config."""
    from transformers import AutoConfig, AutoImageProcessor

    with weights.quiet_transformers():
        try:
            kind = AutoConfig.from_pretrained(name).model_type
        except (OSError, ValueError):
            raise InputError(
                f"no model {name!r}: give a Hugging Face model id (with network access) or a local model folder"
            ) from None
    if kind == "mask2former":
        from transformers import Mask2FormerForUniversalSegmentation as Model
    elif kind == "segformer":
        from transformers import SegformerForSemanticSegmentation as Model
    else:
        raise InputError(f"{name} is a {kind} model; the semantic refiner takes Mask2Former or Segformer")
    model = weights.load(Model, name, "semantic model").eval()
    with weights.quiet_transformers():
        try:
            return model, AutoImageProcessor.from_pretrained(name)
        except OSError:
            raise InputError(
                f"the semantic model {name} has no processor settings (preprocessor_config.json)"
            ) from None


def read_class_map(name_or_path: str, class_names: list[str] | None = None) -> dict[str, list[str]]:
    """Roles -> class names, from a shipped map (mapillary, cityscapes, ade20k), a YAML file, or `auto`."""
    if name_or_path == "auto":
        if not class_names:
            raise InputError("class map 'auto' needs the model's class names")
        known = {n.lower() for n in class_names}
        scores = {
            path.stem: sum(n.lower() in known for names in _read(path).values() for n in names)
            for path in sorted(CLASS_MAPS.glob("*.yaml"))
        }
        best = max(scores, key=lambda stem: scores[stem])
        if scores[best] == 0:
            raise InputError("no shipped class map matches the model's class names: pass --class-map FILE")
        return _read(CLASS_MAPS / f"{best}.yaml")
    return _read(shipped_file(name_or_path, CLASS_MAPS, "class map"))


def _read(path: Path) -> dict[str, list[str]]:
    return read_yaml(path, dict[str, list[str]], "class map (role: list of class names)")


class SemanticSegmenter:
    """Per-pixel classes of a frame and the role masks the label rule needs (`class_map` None: classes only)."""

    def __init__(self, model: str, class_map: str | None = "auto", device: str | None = None):
        import torch

        self.name = model
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        self.model, self.processor = _load_model(model)
        self.model.to(self.device)
        self.class_names = [self.model.config.id2label[i] for i in sorted(self.model.config.id2label)]
        lookup = {n.lower(): i for i, n in enumerate(self.class_names)}
        roles = {} if class_map is None else read_class_map(class_map, self.class_names)
        # A model may lack some of a map's classes (one fine-tuned on fewer), but a role none of whose
        # classes it has would never fire: the map is for another label set.
        empty = sorted(role for role, names in roles.items() if names and not any(n.lower() in lookup for n in names))
        if empty:
            raise InputError(
                f"the class map {class_map!r} names no class of {model} for the role "
                f"{', '.join(empty)} (it names {', '.join(roles[empty[0]][:3])}): choose the class "
                "map of the model's label set"
            )
        self.role_ids = {
            role: [lookup[n.lower()] for n in names if n.lower() in lookup] for role, names in roles.items()
        }

    def classes(self, image_bgr: np.ndarray) -> np.ndarray:
        """H x W class indices into `class_names`."""
        import torch

        rgb = np.ascontiguousarray(image_bgr[..., ::-1])
        inputs = self.processor(images=rgb, return_tensors="pt").to(self.device)
        inputs["pixel_values"] = inputs["pixel_values"].to(self.model.dtype)  # a float16 checkpoint runs in float16
        with torch.no_grad():
            outputs = self.model(**inputs)
        size = [image_bgr.shape[:2]]
        return self.processor.post_process_semantic_segmentation(outputs, target_sizes=size)[0].cpu().numpy()

    def roles(self, image_bgr: np.ndarray) -> dict[str, np.ndarray]:
        classes = self.classes(image_bgr)
        return {role: np.isin(classes, ids) for role, ids in self.role_ids.items()}


def load_semantic(model: str, class_map: str = "auto") -> SemanticSegmenter | None:
    """The semantic refiner, or None for `none` (the paper's variant without refinement)."""
    return None if model == "none" else SemanticSegmenter(model, class_map)
