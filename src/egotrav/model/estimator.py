"""The estimator of the paper's Section III-C: Segformer, a 1x1 convolution from its class logits to one
channel, and a sigmoid, upsampled to the input size. Saved and reloaded as a Hugging Face model folder
(config.json + model.safetensors), so `from_pretrained` restores it bit-exactly.

`init`: `scratch` (a random mit-b0, the offline default) or a Segformer checkpoint id or folder (the paper
used `nvidia/segformer-b0-finetuned-ade-512-512`). `adaptor`: `conv1x1` (the paper's) or `unet` (its
ablation: a small U-Net from the logits); `freeze_backbone` trains the adaptor alone (its other ablation).
"""

from __future__ import annotations

import torch
from torch import nn
from transformers import PretrainedConfig, PreTrainedModel, SegformerConfig, SegformerForSemanticSegmentation
from transformers.utils import logging as transformers_logging

from egotrav.errors import InputError

#: Segformer's own input normalisation (ImageNet statistics), kept with the model for the runtime.
IMAGE_MEAN = (0.485, 0.456, 0.406)
IMAGE_STD = (0.229, 0.224, 0.225)
ADE20K_CLASSES = 150
transformers_logging.disable_progress_bar()  # a progress bar per checkpoint write would swamp the epoch bar


class EstimatorConfig(PretrainedConfig):
    model_type = "egotrav-traversability"

    def __init__(self, segformer: dict | None = None, adaptor: str = "conv1x1", image_size: int = 512, **kwargs):
        super().__init__(**kwargs)
        self.segformer = segformer or SegformerConfig(num_labels=ADE20K_CLASSES).to_dict()
        self.adaptor = adaptor
        self.image_size = image_size  # the shorter side frames are resized to, as in training
        self.image_mean, self.image_std = list(IMAGE_MEAN), list(IMAGE_STD)


class UNetAdaptor(nn.Module):
    """A two-level U-Net from the class logits to one channel (the paper's adaptor ablation)."""

    def __init__(self, channels: int, width: int = 32):
        super().__init__()

        def block(c_in, c_out):
            return nn.Sequential(nn.Conv2d(c_in, c_out, 3, padding=1), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))

        self.down1, self.down2 = block(channels, width), block(width, 2 * width)
        self.up = block(3 * width, width)
        self.head = nn.Conv2d(width, 1, 1)

    def forward(self, logits: torch.Tensor) -> torch.Tensor:
        skip = self.down1(logits)
        deep = self.down2(nn.functional.max_pool2d(skip, 2))
        deep = nn.functional.interpolate(deep, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        return self.head(self.up(torch.cat([skip, deep], dim=1)))


class TraversabilityEstimator(PreTrainedModel):
    config_class = EstimatorConfig
    main_input_name = "pixel_values"

    def __init__(self, config: EstimatorConfig):
        super().__init__(config)
        self.segformer = SegformerForSemanticSegmentation(SegformerConfig(**config.segformer))
        labels = self.segformer.config.num_labels
        if config.adaptor == "conv1x1":
            self.adaptor = nn.Conv2d(labels, 1, 1)
        elif config.adaptor == "unet":
            self.adaptor = UNetAdaptor(labels)
        else:
            raise InputError(f"--adaptor must be conv1x1 or unet, not {config.adaptor!r}")
        self.post_init()

    def _init_weights(self, module):
        """Keep Segformer's own initialisation; only the adaptor is new."""
        if isinstance(module, nn.Conv2d) and module.out_channels == 1:
            nn.init.normal_(module.weight, std=0.02)
            nn.init.zeros_(module.bias)

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """Normalised images (B x 3 x H x W) to traversability in [0, 1] (B x 1 x H x W)."""
        logits = self.segformer(pixel_values=pixel_values).logits  # at 1/4 of the input size
        upsampled = nn.functional.interpolate(self.adaptor(logits), size=pixel_values.shape[-2:], mode="bilinear",
                                              align_corners=False)
        return torch.sigmoid(upsampled)


def create_estimator(init: str = "scratch", adaptor: str = "conv1x1", freeze_backbone: bool = False,
                     image_size: int = 512, seed: int = 0, dropout: bool = True) -> TraversabilityEstimator:
    """A new estimator: random mit-b0 (`scratch`) or a Segformer checkpoint's weights under the adaptor."""
    torch.manual_seed(seed)
    off = {} if dropout else {"hidden_dropout_prob": 0.0, "attention_probs_dropout_prob": 0.0,
                              "classifier_dropout_prob": 0.0, "drop_path_rate": 0.0}
    if init == "scratch":
        segformer = SegformerConfig(num_labels=ADE20K_CLASSES, **off).to_dict()
        model = TraversabilityEstimator(EstimatorConfig(segformer=segformer, adaptor=adaptor, image_size=image_size))
    else:
        try:
            segformer = SegformerForSemanticSegmentation.from_pretrained(init)
        except OSError:
            raise InputError(f"no Segformer {init!r}: give a Hugging Face model id (with network access), a "
                             "local model folder, or scratch") from None
        model = TraversabilityEstimator(EstimatorConfig(segformer={**segformer.config.to_dict(), **off},
                                                        adaptor=adaptor, image_size=image_size))
        model.segformer.load_state_dict(segformer.state_dict())
    if freeze_backbone:
        for parameter in model.segformer.parameters():
            parameter.requires_grad_(False)
    return model
