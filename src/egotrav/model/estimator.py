"""The estimator of the paper's Section III-C: Segformer, a 1x1 convolution from its class logits to one
channel, and a sigmoid, upsampled to the input size. Saved and reloaded as a Hugging Face model folder
(config.json + model.safetensors), so `from_pretrained` restores it bit-exactly.

`init`: `scratch` (a random mit-b0, the offline default) or a Segformer checkpoint id or folder (the paper
used `nvidia/segformer-b0-finetuned-ade-512-512`). `adaptor`: `conv1x1` (the paper's) or `unet` (its
ablation: a small U-Net from the logits); `freeze_backbone` trains the adaptor alone (its other ablation).

`backbone="sam"` is the paper's MobileSAM ablation: a SAM ViT image encoder (transformers' SamVisionModel)
in place of Segformer, its 256-channel embedding at 1/16 of the input feeding the same adaptor. From
scratch it is sized like MobileSAM's 5.8 M-parameter encoder (6 layers of width 256); with `init` it takes
the vision encoder of any SAM-format checkpoint (SAM, SlimSAM, a converted MobileSAM). SAM's position
embeddings fix its input to a square, so frames are resized to that square and the output back.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from torch import nn
from transformers import (
    PretrainedConfig,
    PreTrainedModel,
    SamVisionConfig,
    SamVisionModel,
    SegformerConfig,
    SegformerForSemanticSegmentation,
)
from transformers.utils import logging as transformers_logging

from egotrav import weights
from egotrav.errors import InputError
from egotrav.model.preprocess import CHANNELS, IMAGE_MEAN, IMAGE_STD

ADE20K_CLASSES = 150
transformers_logging.disable_progress_bar()  # a progress bar per checkpoint write would swamp the epoch bar


class EstimatorConfig(PretrainedConfig):
    model_type = "egotrav-traversability"

    def __init__(
        self,
        segformer: dict | None = None,
        adaptor: str = "conv1x1",
        image_size: int = 512,
        backbone: str = "segformer",
        sam: dict | None = None,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.segformer = segformer or SegformerConfig(num_labels=ADE20K_CLASSES).to_dict()
        self.backbone = backbone
        self.sam = sam  # SamVisionConfig as a dict when backbone == "sam"
        self.adaptor = adaptor
        self.image_size = image_size  # the shorter side frames are resized to, as in training
        self.image_mean, self.image_std, self.channels = list(IMAGE_MEAN), list(IMAGE_STD), CHANNELS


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
        if config.backbone == "segformer":
            self.segformer = SegformerForSemanticSegmentation(SegformerConfig(**config.segformer))
            labels = self.segformer.config.num_labels
        elif config.backbone == "sam":
            self.sam = SamVisionModel(SamVisionConfig(**(config.sam or {})))
            labels = self.sam.config.output_channels
        else:
            raise InputError(f"--backbone must be segformer or sam, not {config.backbone!r}")
        if config.adaptor == "conv1x1":
            self.adaptor = nn.Conv2d(labels, 1, 1)
        elif config.adaptor == "unet":
            self.adaptor = UNetAdaptor(labels)
        else:
            raise InputError(f"--adaptor must be conv1x1 or unet, not {config.adaptor!r}")
        self.post_init()

    @property
    def backbone(self) -> nn.Module:
        """The pretrained part (Segformer or the SAM encoder), what `freeze_backbone` freezes."""
        return self.segformer if self.config.backbone == "segformer" else self.sam

    def _init_weights(self, module):
        """Keep Segformer's own initialisation; only the adaptor is new."""
        if isinstance(module, nn.Conv2d) and module.out_channels == 1:
            nn.init.normal_(module.weight, std=0.02)
            nn.init.zeros_(module.bias)

    def traversability_logits(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """The adaptor's logits (B x 1 x h x w) at the backbone's resolution, before upsampling and sigmoid:
        what the exported graph computes, so that a runtime resizes once, straight to the frame's size."""
        if self.config.backbone == "segformer":
            logits = self.segformer(pixel_values=pixel_values).logits  # at 1/4 of the input size
        else:
            side = self.sam.config.image_size
            square = nn.functional.interpolate(pixel_values, size=(side, side), mode="bilinear", align_corners=False)
            logits = self.sam(pixel_values=square).last_hidden_state  # 256 channels at 1/16 of the square
        return self.adaptor(logits)

    def forward(self, pixel_values: torch.Tensor) -> torch.Tensor:
        """Normalised images (B x 3 x H x W) to traversability in [0, 1] (B x 1 x H x W)."""
        upsampled = nn.functional.interpolate(
            self.traversability_logits(pixel_values), size=pixel_values.shape[-2:], mode="bilinear", align_corners=False
        )
        return torch.sigmoid(upsampled)


def mobilesam_sized(image_size: int) -> dict:
    """A SAM ViT encoder config with MobileSAM's encoder size (5.7 M parameters) for a square input."""
    side = max(64, 16 * round(image_size / 16))
    return SamVisionConfig(
        hidden_size=256,
        num_hidden_layers=6,
        num_attention_heads=8,
        mlp_dim=1024,
        image_size=side,
        patch_size=16,
        output_channels=256,
        window_size=8,
        global_attn_indexes=[1, 3, 5],
    ).to_dict()


def _sam_estimator(init: str, adaptor: str, image_size: int) -> TraversabilityEstimator:
    if init == "scratch":
        return TraversabilityEstimator(
            EstimatorConfig(backbone="sam", sam=mobilesam_sized(image_size), adaptor=adaptor, image_size=image_size)
        )
    from transformers import SamModel

    # Only the image encoder is used: a checkpoint without SAM's prompt encoder or mask decoder is fine.
    encoder = weights.load(
        SamModel,
        init,
        "SAM checkpoint for --init",
        may_lack=("prompt_encoder.", "mask_decoder.", "shared_image_embedding."),
    ).vision_encoder
    model = TraversabilityEstimator(
        EstimatorConfig(backbone="sam", sam=encoder.config.to_dict(), adaptor=adaptor, image_size=image_size)
    )
    model.sam.vision_encoder.load_state_dict(encoder.state_dict())
    return model


def create_estimator(
    init: str = "scratch",
    adaptor: str = "conv1x1",
    freeze_backbone: bool = False,
    image_size: int = 512,
    seed: int = 0,
    dropout: bool = True,
    backbone: str = "segformer",
    decoder_width: int | None = None,
) -> TraversabilityEstimator:
    """A new estimator: random mit-b0 (`scratch`) or a Segformer checkpoint's weights under the adaptor
    (or, with backbone="sam", a SAM ViT encoder). `decoder_width`: the Segformer decode head's hidden size
    (None: a checkpoint's own, mit-b0's 256 from scratch); a checkpoint whose head is another width gives
    its encoder only."""
    torch.manual_seed(seed)
    if backbone == "sam":
        model = _sam_estimator(init, adaptor, image_size)
        model.backbone.requires_grad_(not freeze_backbone)
        return model
    off = (
        {}
        if dropout
        else {
            "hidden_dropout_prob": 0.0,
            "attention_probs_dropout_prob": 0.0,
            "classifier_dropout_prob": 0.0,
            "drop_path_rate": 0.0,
        }
    )
    if init == "scratch":
        segformer = SegformerConfig(
            num_labels=ADE20K_CLASSES, decoder_hidden_size=decoder_width or 256, **off
        ).to_dict()
        model = TraversabilityEstimator(EstimatorConfig(segformer=segformer, adaptor=adaptor, image_size=image_size))
    else:
        # An encoder-only checkpoint (nvidia/mit-b0) is fine: the decode head is trained here either way.
        segformer = weights.load(
            SegformerForSemanticSegmentation, init, "Segformer for --init", may_lack=("decode_head.",)
        )
        width = decoder_width or segformer.config.decoder_hidden_size
        model = TraversabilityEstimator(
            EstimatorConfig(
                segformer={**segformer.config.to_dict(), "decoder_hidden_size": width, **off},
                adaptor=adaptor,
                image_size=image_size,
            )
        )
        if segformer.config.decoder_hidden_size == width:
            model.segformer.load_state_dict(segformer.state_dict())
        else:
            model.segformer.segformer.load_state_dict(segformer.segformer.state_dict())
    if freeze_backbone:
        model.backbone.requires_grad_(False)
    return model


def model_folder(path: Path) -> Path:
    """A run's best checkpoint (else its last), or the model folder itself."""
    if not path.exists():
        raise InputError(f"{path} does not exist")
    for candidate in (path / "best", path / "last", path):
        if (candidate / "config.json").is_file():
            if candidate.name == "last" and candidate.parent == path:
                print(
                    f"egotrav: {path} has no best/ checkpoint (no validation ran), so its last/ is used",
                    file=sys.stderr,
                )
            return candidate
    raise InputError(f"{path} is neither a training run nor a model folder (no config.json)")


def load_estimator(path: Path):
    """The trained estimator (in eval mode) of a run or model folder: safetensors only, every weight present,
    or one sentence."""
    return weights.load(TraversabilityEstimator, model_folder(path), "traversability estimator", own=True).eval()
