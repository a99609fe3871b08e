"""Tiny random SAM, Mask2Former and Segformer models saved to a folder: the real loading path, no download."""

from pathlib import Path

import torch
from transformers import SamConfig, SamImageProcessor, SamModel, SamProcessor
from transformers.models.sam.configuration_sam import SamMaskDecoderConfig, SamPromptEncoderConfig, SamVisionConfig

from egotrav.model.baselines import save_random_semantic_model

MAPILLARY_NAMES = ["Road", "Sidewalk", "Lane Marking - Crosswalk", "Crosswalk - Plain", "Lane Marking - General",
                   "Service Lane", "Bike Lane", "Vegetation", "Sky"]


def save_tiny_sam(folder: Path) -> Path:
    vision = SamVisionConfig(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, mlp_dim=64, image_size=128,
                             patch_size=16, output_channels=32, global_attn_indexes=[1], window_size=4, num_pos_feats=16)
    prompt = SamPromptEncoderConfig(hidden_size=32, image_size=128, patch_size=16, mask_input_channels=4)
    decoder = SamMaskDecoderConfig(hidden_size=32, num_hidden_layers=2, num_attention_heads=2, mlp_dim=64,
                                   iou_head_hidden_dim=32)
    torch.manual_seed(0)
    SamModel(SamConfig(vision_config=vision.to_dict(), prompt_encoder_config=prompt.to_dict(),
                       mask_decoder_config=decoder.to_dict())).save_pretrained(folder)
    SamProcessor(SamImageProcessor(size={"longest_edge": 128}, pad_size={"height": 128, "width": 128})).save_pretrained(folder)
    return folder


def save_tiny_mask2former(folder: Path, names=MAPILLARY_NAMES) -> Path:
    return save_random_semantic_model("mask2former", folder, names, size="tiny")


def save_tiny_segformer(folder: Path, names) -> Path:
    return save_random_semantic_model("segformer", folder, names, size="tiny")
