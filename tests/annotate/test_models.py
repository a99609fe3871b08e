"""SAM and the semantic refiners through the same `--prompt-model DIR` / `--semantic-model DIR` path a user takes."""

import json

import cv2
import numpy as np
import pytest

from egotrav.annotate.pipeline import run_annotate
from egotrav.io.posed import PosedRecording
from egotrav.io.recording import Recording
from egotrav.annotate.prompt import SamSegmenter, load_segmenter
from egotrav.annotate.semantic import SemanticSegmenter, load_semantic, read_class_map
from egotrav.config import PromptConfig, load_profile
from egotrav.errors import InputError
from egotrav.synthetic import SyntheticWalk

from .tiny_models import save_tiny_mask2former, save_tiny_sam, save_tiny_segformer


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    return {"sam": save_tiny_sam(root / "sam"), "mask2former": save_tiny_mask2former(root / "m2f"),
            "segformer": save_tiny_segformer(root / "segformer", ["road", "sidewalk", "grass", "tree", "sky"])}


def test_sam_gives_three_image_sized_proposals(models):
    segmenter = load_segmenter(PromptConfig(model=str(models["sam"])))
    assert isinstance(segmenter, SamSegmenter)
    proposals = segmenter.propose(np.zeros((120, 160, 3), np.uint8), np.array([[80.0, 100.0], [70.0, 60.0]]))
    assert len(proposals) == 3 and all(p.shape == (120, 160) and p.dtype == bool for p in proposals)
    with pytest.raises(InputError, match="outside"):
        segmenter.propose(np.zeros((120, 160, 3), np.uint8), np.array([[200.0, 10.0]]))


def test_semantic_models_load_and_map_classes_to_roles(models):
    mask2former = load_semantic(str(models["mask2former"]))
    assert isinstance(mask2former, SemanticSegmenter)
    # auto: the Mapillary map, each of its names found among the tiny model's classes (tiny_models.MAPILLARY_NAMES)
    assert mask2former.role_ids == {"crosswalk": [2, 3], "road": [0, 4, 5, 6], "vegetation": [7]}
    roles = mask2former.roles(np.zeros((48, 64, 3), np.uint8))
    assert set(roles) == {"crosswalk", "road", "vegetation"} and roles["road"].shape == (48, 64)
    segformer = SemanticSegmenter(str(models["segformer"]))  # ADE20K-style names
    assert segformer.role_ids["vegetation"] == [3] and segformer.classes(np.zeros((48, 64, 3), np.uint8)).shape == (48, 64)
    assert load_semantic("none") is None


def test_class_maps_and_their_errors(tmp_path):
    assert read_class_map("cityscapes")["road"] == ["road"]
    assert read_class_map("auto", ["Road", "Lane Marking - Crosswalk"])["crosswalk"][0] == "Lane Marking - Crosswalk"
    with pytest.raises(InputError, match="matches the model"):
        read_class_map("auto", ["cat", "dog"])
    with pytest.raises(InputError, match="does not exist"):
        read_class_map("mars")
    with pytest.raises(InputError, match="no model"):
        load_semantic(str(tmp_path / "nothing"))


def test_annotate_with_sam_and_mask2former(models, tmp_path):
    folder = SyntheticWalk(duration=2.0, fps=2.0).write(tmp_path / "walk")
    base = load_profile("urban")
    profile = base.model_copy(update={
        "footsteps": base.footsteps.model_copy(update={"height": 1.36}),
        "prompt": base.prompt.model_copy(update={"model": str(models["sam"]), "min_area_fraction": 0.0}),
        "refine": base.refine.model_copy(update={"semantic_model": str(models["mask2former"])}),
    })
    recording = Recording(path=folder / "images", times=folder / "times.txt", trajectory=folder / "trajectory.tum",
                          calibration=folder / "camera.yaml")
    summary = run_annotate(PosedRecording.open(recording), tmp_path / "data", profile, select="all", overlays=tmp_path / "data" / "overlays")
    records = [json.loads(line) for line in (tmp_path / "data/manifest.jsonl").read_text().splitlines()]
    assert summary.selected == 4 and len(records) == summary.written >= 1
    assert records[0]["models"] == {"prompt": str(models["sam"]), "semantic": str(models["mask2former"])}
    assert records[0]["rule"] in ("refined", "walked_on_removed")
    overlay = cv2.imread(str(tmp_path / "data/overlays" / f"{records[0]['id']}.png"))
    assert overlay.shape[1] == 4 * 320  # footsteps, prompt mask, semantic roles, label


def test_the_prompt_verb_takes_a_model_folder(models, tmp_path):
    from ..test_cli import egotrav

    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8))
    (tmp_path / "any_area.yaml").write_text("prompt:\n  min_area_fraction: 0.0\n")  # a random model's masks are small
    result = egotrav("prompt", image, "--points", "80,100;70,60", "--prompt-model", models["sam"],
                     "--profile", tmp_path / "any_area.yaml", "--out", tmp_path / "mask.png")
    assert result.returncode == 0, result.stderr
    assert cv2.imread(str(tmp_path / "mask.png"), cv2.IMREAD_GRAYSCALE).shape == (120, 160)
