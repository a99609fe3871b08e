import cv2
import numpy as np
import pytest

from egotrav.annotate.footsteps import footsteps_in_frame
from egotrav.annotate.prompt import (
    extended_track,
    ClassicalSegmenter,
    area_filter,
    largest_contour,
    load_segmenter,
    parse_points,
    prompts_inside,
    segment,
)
from egotrav.config import FootstepsConfig, PromptConfig
from egotrav.errors import InputError
from egotrav.synthetic import SyntheticWalk


def iou(mask, truth, ignore=None):
    valid = np.ones_like(truth) if ignore is None else ~ignore
    return (mask & truth & valid).sum() / ((mask | truth) & valid).sum()


def test_classical_segmenter_finds_the_synthetic_sidewalk_from_footsteps():
    walk = SyntheticWalk(duration=3.0, width=424, height=318)
    t = walk.frame_times[10]
    frame = walk.render(t)
    steps = footsteps_in_frame(walk.trajectory(), walk.camera, 10, t, FootstepsConfig(height=walk.camera_height))
    mask = segment(ClassicalSegmenter(PromptConfig()), frame.rgb, steps.prompts, PromptConfig())
    assert iou(mask, frame.traversability > 0.5) > 0.95


@pytest.mark.parametrize("frame", ["frame_060", "frame_200"])
def test_classical_segmenter_against_the_gopro_hand_labels(data_dir, frame):
    image = cv2.imread(str(data_dir / f"gopro_max_walk/labels/images/{frame}.png"))
    label = cv2.imread(str(data_dir / f"gopro_max_walk/labels/labels/{frame}.png"), cv2.IMREAD_GRAYSCALE)
    mask = segment(ClassicalSegmenter(PromptConfig()), image, prompts_inside(label == 255), PromptConfig())
    assert iou(mask, label == 255, label == 128) > 0.85


def test_segmentation_repeats_exactly(data_dir):
    image = cv2.imread(str(data_dir / "gopro_max_walk/labels/images/frame_060.png"))
    points = np.array([[380.0, 470.0], [395.0, 350.0], [388.0, 410.0]])
    segmenter = ClassicalSegmenter(PromptConfig())
    first, second = segmenter.propose(image, points), segmenter.propose(image, points)
    assert all(np.array_equal(a, b) for a, b in zip(first, second))


def test_area_filter_takes_the_first_large_enough_proposal():
    small, large = np.zeros((10, 10), bool), np.zeros((10, 10), bool)
    small[0, 0] = True
    large[:5] = True
    assert area_filter([small, large], 0.1) is large
    assert area_filter([small], 0.1) is None


def test_contour_filter_keeps_the_largest_piece_and_fills_holes_on_request():
    mask = np.zeros((40, 40), bool)
    mask[5:30, 5:30] = True
    mask[12:16, 12:16] = False  # a manhole
    mask[35:38, 35:38] = True  # a separate speck
    filled = largest_contour(mask, fill_holes=True)
    assert filled[13, 13] and not filled[36, 36] and filled.sum() == 25 * 25
    kept = largest_contour(mask, fill_holes=False)
    assert not kept[13, 13] and kept.sum() == 25 * 25 - 16


def test_bad_prompts_get_one_sentence():
    with pytest.raises(InputError, match="--points"):
        parse_points("10,20;30")
    with pytest.raises(InputError, match="outside the 64x48 image"):
        ClassicalSegmenter(PromptConfig()).propose(np.zeros((48, 64), np.uint8), np.array([[70.0, 10.0]]))
    with pytest.raises(InputError, match="no SAM model"):
        load_segmenter(PromptConfig(model="/nonexistent/sam-folder"))
    assert parse_points("1,2; 3.5,4").tolist() == [[1, 2], [3.5, 4]]


def test_the_track_goes_on_past_its_last_footstep_until_it_leaves_the_view():
    from egotrav.camera import CameraModel

    camera = CameraModel(100.0, 100.0, 79.5, 59.5, width=160, height=120)
    ground = np.array([[0.0, 1.0, z] for z in (1.0, 1.5, 2.0, 2.5)])  # a level track 1 m below the camera
    pixels, _ = camera.project(ground)
    longer, depths = extended_track(pixels, ground[:, 2], camera, (120, 160), length_m=4.0)
    assert len(longer) == len(pixels) + 16 and np.allclose(longer[:4], pixels)
    assert np.allclose(depths[4:], 2.5 + 0.25 * np.arange(1, 17)) and np.allclose(longer[4:, 0], 79.5)
    assert np.all(np.diff(longer[:, 1]) < 0)  # further along, higher in the image
    same, _ = extended_track(pixels, ground[:, 2], camera, (120, 160), length_m=0.0)
    assert len(same) == 4
    low, _ = extended_track(pixels, ground[:, 2], camera, (80, 160), length_m=4.0)
    assert len(low) == 4  # in a frame 80 rows high the next point (v = 96) is already out of view
