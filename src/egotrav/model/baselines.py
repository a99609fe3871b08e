"""The paper's heuristic baselines: a semantic segmenter's classes mapped to hand-set traversability values.

`HeuristicBaseline(model, values)` serves the same `predict(frame)` as the estimator's runtime, so
`egotrav evaluate heuristic --semantic-model ID_OR_DIR --values ade20k|mapillary|FILE` scores it the same
way. Value tables (configs/heuristics/) list classes per value; classes not listed are 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egotrav.annotate.semantic import SemanticSegmenter
from egotrav.config import read_yaml, shipped_file
from egotrav.errors import InputError

VALUE_TABLES = Path(__file__).resolve().parents[1] / "configs" / "heuristics"


def read_values(name_or_path: str) -> dict[str, float]:
    """Class name (lower case) -> traversability, from a shipped table or a YAML file {value: [names]}."""
    path = shipped_file(name_or_path, VALUE_TABLES, "value table")
    table = read_yaml(path, dict[float, list[str]], "value table (traversability value: list of class names)")
    return {name.lower(): value for value, names in table.items() for name in names}


class HeuristicBaseline:
    def __init__(self, model: str, values: str):
        self.segmenter = SemanticSegmenter(model, class_map=None)
        table = read_values(values)
        names = [n.lower() for n in self.segmenter.class_names]
        # A model may lack some of a table's classes, but when a shipped table knows more of them, this
        # one is for another label set.
        known = len(set(table) & set(names))
        if not known:
            raise InputError(
                f"the value table {values!r} names no class of {model}: choose the table of the model's label set"
            )
        matched = {
            path.stem: len(set(read_values(str(path))) & set(names)) for path in sorted(VALUE_TABLES.glob("*.yaml"))
        }
        best = max(matched, key=lambda stem: matched[stem])
        if matched[best] > known:
            raise InputError(
                f"the value table {values!r} knows {known} of the classes of "
                f"{model}, the shipped table {best!r} {matched[best]}: choose the table of the "
                "model's label set"
            )
        self.lookup = np.array([table.get(n, 0.0) for n in names], dtype=np.float32)

    def predict(self, frame_bgr: np.ndarray) -> np.ndarray:
        """The argmax class of every pixel, looked up in the value table."""
        return self.lookup[self.segmenter.classes(frame_bgr)]


#: Classes of the datasets the paper's heuristic models learnt: ADE20K (Segformer), Mapillary Vistas v1.2
#: (Mask2Former).
CLASS_COUNTS = {"segformer": 150, "mask2former": 65}


def save_random_semantic_model(kind: str, folder: Path, names: list[str], size: str = "paper") -> Path:
    """A randomly initialised Segformer or Mask2Former saved as a Hugging Face folder, with `names` as its
    classes: `size="paper"` is the paper's architecture (mit-b0; Mask2Former with a Swin-T backbone, the
    nearest transformers has to its 43.9 M ResNet-50 model), `size="tiny"` a few-thousand-parameter
    stand-in. Without weights at hand (no network), this runs a baseline's code and times its architecture;
    its scores are those of random weights."""
    import torch

    labels = {"id2label": dict(enumerate(names)), "label2id": {n: i for i, n in enumerate(names)}}
    torch.manual_seed(0)
    if kind == "segformer":
        _save_random_segformer(folder, labels, size)
    elif kind == "mask2former":
        _save_random_mask2former(folder, labels, size)
    else:
        raise InputError(f"no random {kind!r} model: use segformer or mask2former")
    return Path(folder)


def _save_random_segformer(folder: Path, labels: dict, size: str) -> None:
    from transformers import SegformerConfig, SegformerForSemanticSegmentation, SegformerImageProcessor

    tiny = dict(
        num_encoder_blocks=2,
        depths=[1, 1],
        sr_ratios=[2, 1],
        hidden_sizes=[8, 16],
        patch_sizes=[7, 3],
        strides=[4, 2],
        num_attention_heads=[1, 1],
        mlp_ratios=[2, 2],
        decoder_hidden_size=16,
    )
    config = SegformerConfig(num_labels=len(labels["id2label"]), **labels, **(tiny if size == "tiny" else {}))
    SegformerForSemanticSegmentation(config).save_pretrained(folder)
    side = 64 if size == "tiny" else 512
    SegformerImageProcessor(size={"height": side, "width": side}).save_pretrained(folder)


def _save_random_mask2former(folder: Path, labels: dict, size: str) -> None:
    from transformers import (
        Mask2FormerConfig,
        Mask2FormerForUniversalSegmentation,
        Mask2FormerImageProcessor,
        SwinConfig,
    )

    if size == "tiny":
        swin = SwinConfig(
            image_size=64,
            patch_size=4,
            embed_dim=16,
            depths=[1, 1, 1, 1],
            num_heads=[1, 1, 1, 1],
            window_size=4,
            out_features=["stage1", "stage2", "stage3", "stage4"],
        )
        extra = dict(
            feature_size=32,
            mask_feature_size=32,
            hidden_dim=32,
            encoder_feedforward_dim=64,
            dim_feedforward=64,
            encoder_layers=1,
            decoder_layers=2,
            num_attention_heads=2,
            num_queries=8,
            common_stride=4,
        )
        processor = {"shortest_edge": 64, "longest_edge": 128}
    else:
        swin = SwinConfig(
            embed_dim=96,
            depths=[2, 2, 6, 2],
            num_heads=[3, 6, 12, 24],
            out_features=["stage1", "stage2", "stage3", "stage4"],
        )
        extra, processor = {}, {"shortest_edge": 360, "longest_edge": 640}
    config = Mask2FormerConfig(backbone_config=swin.to_dict(), use_pretrained_backbone=False, **labels, **extra)
    Mask2FormerForUniversalSegmentation(config).save_pretrained(folder)
    Mask2FormerImageProcessor(size=processor).save_pretrained(folder)


def value_table_classes(values: str, count: int) -> list[str]:
    """`count` class names: those of a value table first, then placeholders (for a random model's labels)."""
    listed = list(dict.fromkeys(read_values(values)))
    return (listed + [f"unlisted class {i}" for i in range(count)])[:count]
