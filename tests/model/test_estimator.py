import pytest
import torch

from egotrav.errors import InputError
from egotrav.model.estimator import TraversabilityEstimator, create_estimator


def test_scratch_estimator_is_mit_b0_sized_and_outputs_probabilities():
    model = create_estimator().eval()
    assert 3.6e6 < sum(p.numel() for p in model.parameters()) < 3.9e6  # the paper's 3.7 M
    with torch.no_grad():
        out = model(torch.randn(2, 3, 64, 96))
    assert out.shape == (2, 1, 64, 96) and 0 <= out.min() and out.max() <= 1


def test_a_narrower_decoder_is_smaller_and_keeps_a_checkpoints_encoder(tmp_path):
    from tests.annotate.tiny_models import save_tiny_segformer

    wide, narrow = create_estimator(), create_estimator(decoder_width=64)
    assert narrow.segformer.decode_head.linear_fuse.out_channels == 64
    assert sum(p.numel() for p in narrow.parameters()) < sum(p.numel() for p in wide.parameters())
    folder = save_tiny_segformer(tmp_path / "segformer", ["road", "sidewalk"])
    model = create_estimator(init=str(folder), decoder_width=4)
    from transformers import SegformerForSemanticSegmentation

    source = SegformerForSemanticSegmentation.from_pretrained(folder).segformer.state_dict()
    assert all(torch.equal(model.segformer.segformer.state_dict()[k], v) for k, v in source.items())
    assert model.segformer.decode_head.linear_fuse.out_channels == 4


def test_unet_adaptor_and_frozen_backbone():
    model = create_estimator(adaptor="unet", freeze_backbone=True)
    assert not any(p.requires_grad for p in model.segformer.parameters())
    assert all(p.requires_grad for p in model.adaptor.parameters())
    assert model(torch.randn(1, 3, 64, 64)).shape == (1, 1, 64, 64)
    with pytest.raises(InputError, match="--adaptor"):
        create_estimator(adaptor="mlp")


def test_init_from_a_segformer_folder_takes_its_weights(tmp_path):
    from tests.annotate.tiny_models import save_tiny_segformer

    folder = save_tiny_segformer(tmp_path / "segformer", ["road", "sidewalk", "grass"])
    model = create_estimator(init=str(folder))
    from transformers import SegformerForSemanticSegmentation

    source = SegformerForSemanticSegmentation.from_pretrained(folder).state_dict()
    assert all(torch.equal(model.segformer.state_dict()[k], v) for k, v in source.items())
    assert model.adaptor.in_channels == 3
    model.save_pretrained(tmp_path / "saved")
    again = TraversabilityEstimator.from_pretrained(tmp_path / "saved")
    assert all(torch.equal(again.state_dict()[k], v) for k, v in model.state_dict().items())
    with pytest.raises(InputError, match="no Segformer"):
        create_estimator(init=str(tmp_path / "nothing"))


def test_sam_backbone_is_mobilesam_sized_and_any_aspect_works(tmp_path):
    model = create_estimator(backbone="sam", image_size=64, freeze_backbone=True).eval()
    encoder = sum(p.numel() for p in model.backbone.parameters())
    assert 5.0e6 < encoder < 6.5e6  # MobileSAM's image encoder has 5.8 M
    assert not any(p.requires_grad for p in model.backbone.parameters())
    with torch.no_grad():
        out = model(torch.randn(1, 3, 48, 80))
    assert out.shape == (1, 1, 48, 80) and 0 <= out.min() and out.max() <= 1
    model.save_pretrained(tmp_path / "saved")
    again = TraversabilityEstimator.from_pretrained(tmp_path / "saved")
    assert all(torch.equal(again.state_dict()[k], v) for k, v in model.state_dict().items())


def test_sam_backbone_takes_a_sam_checkpoint_encoder(tmp_path):
    from tests.annotate.tiny_models import save_tiny_sam

    folder = save_tiny_sam(tmp_path / "sam")
    model = create_estimator(init=str(folder), backbone="sam")
    from transformers import SamModel

    source = SamModel.from_pretrained(folder).vision_encoder.state_dict()
    assert all(torch.equal(model.sam.vision_encoder.state_dict()[k], v) for k, v in source.items())
    with pytest.raises(InputError, match="no SAM checkpoint"):
        create_estimator(init=str(tmp_path / "nothing"), backbone="sam")
