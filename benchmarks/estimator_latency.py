"""Latency of the estimator against the paper's heuristic baselines (prints numbers only).

At 640x360, batch 1, after warm-up, the median of repeated runs: this estimator in PyTorch and in ONNX
Runtime (fp32, int8); Segformer-b0 with 150 ADE20K classes plus the per-class argmax and value lookup;
a Mask2Former of about the paper's size (Swin-T backbone, 47.4 M parameters; the paper's 43.9 M is the
ResNet-50 variant) plus the same lookup. All randomly initialised:
latency does not depend on the weights.

    .venv/bin/python benchmarks/estimator_latency.py [--repeats 20]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
from pathlib import Path

import torch
from transformers import (Mask2FormerConfig, Mask2FormerForUniversalSegmentation, SegformerConfig,
                          SegformerForSemanticSegmentation, SwinConfig)

from egotrav.deploy.export import export_onnx
from egotrav.experiments.benchmark import median_ms
from egotrav.model.estimator import create_estimator

HEIGHT, WIDTH = 360, 640


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    torch.manual_seed(0)
    x = torch.randn(1, 3, HEIGHT, WIDTH)
    rows = {}

    estimator = create_estimator().eval()
    with torch.no_grad():
        rows["estimator, PyTorch"] = (median_ms(lambda: estimator(x), args.repeats), estimator)
    folder = Path(tempfile.mkdtemp())
    estimator.save_pretrained(folder / "model")
    import onnxruntime

    for name, int8 in (("estimator, ONNX Runtime fp32", False), ("estimator, ONNX Runtime int8", True)):
        path = export_onnx(folder / "model", folder / f"{'int8' if int8 else 'fp32'}.onnx", int8=int8)
        session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        rows[name] = (median_ms(lambda: session.run(None, {"pixel_values": x.numpy()}), args.repeats), None)

    values = torch.rand(150)  # a hand-set traversability value per class

    segformer = SegformerForSemanticSegmentation(SegformerConfig(num_labels=150)).eval()

    def segformer_heuristic():
        logits = segformer(pixel_values=x).logits
        logits = torch.nn.functional.interpolate(logits, size=(HEIGHT, WIDTH), mode="bilinear", align_corners=False)
        return values[logits.argmax(1)]

    with torch.no_grad():
        rows["Segformer-b0 + argmax + lookup"] = (median_ms(segformer_heuristic, args.repeats), segformer)

    swin_tiny = SwinConfig(embed_dim=96, depths=[2, 2, 6, 2], num_heads=[3, 6, 12, 24],
                           out_features=["stage1", "stage2", "stage3", "stage4"])
    mask2former = Mask2FormerForUniversalSegmentation(
        Mask2FormerConfig(backbone_config=swin_tiny.to_dict(), num_labels=65, use_pretrained_backbone=False)).eval()

    def mask2former_heuristic():
        out = mask2former(pixel_values=x)
        classes = out.class_queries_logits.softmax(-1)[..., :-1]  # drop "no object"
        masks = torch.nn.functional.interpolate(out.masks_queries_logits, size=(HEIGHT, WIDTH), mode="bilinear",
                                                align_corners=False).sigmoid()
        semantic = torch.einsum("bqc,bqhw->bchw", classes, masks)
        return values[:65][semantic.argmax(1)]

    with torch.no_grad():
        rows["Mask2Former + argmax + lookup"] = (median_ms(mask2former_heuristic, max(5, args.repeats // 4)), mask2former)

    print(f"{WIDTH}x{HEIGHT}, batch 1, median of {args.repeats} runs after warm-up, on {platform.machine()} "
          f"({os.cpu_count()} cores, torch {torch.__version__}, {torch.get_num_threads()} threads)")
    print(f"{'model':34s} {'params (M)':>10s} {'ms':>8s} {'fps':>7s}")
    for name, (ms, model) in rows.items():
        params = f"{sum(p.numel() for p in model.parameters()) / 1e6:.1f}" if model is not None else "-"
        print(f"{name:34s} {params:>10s} {ms:8.1f} {1000 / ms:7.1f}")
    onnx = rows["estimator, ONNX Runtime fp32"][0]
    int8 = rows["estimator, ONNX Runtime int8"][0]
    baseline = rows["Mask2Former + argmax + lookup"][0]
    print(f"ratio Mask2Former baseline / estimator ONNX fp32: {baseline / onnx:.1f}x; / int8: {baseline / int8:.1f}x")
    print(f"ratio Segformer baseline / estimator ONNX fp32: {rows['Segformer-b0 + argmax + lookup'][0] / onnx:.1f}x")


if __name__ == "__main__":
    main()
