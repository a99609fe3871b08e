"""The label rule on hand-made masks: every branch, with the paper's urban and field settings."""

import numpy as np

from egotrav.annotate.refine import apply_rule
from egotrav.config import RefineConfig, load_profile


def scene():
    """A 10 x 10 view: sidewalk on the left (columns 0-3), road (4-9) with a crosswalk (rows 6-9, columns 4-9)."""
    road = np.zeros((10, 10), bool)
    road[:, 4:] = True
    crosswalk = np.zeros((10, 10), bool)
    crosswalk[6:, 4:] = True
    road &= ~crosswalk
    return {"road": road, "crosswalk": crosswalk}


def test_no_semantics_labels_the_prompt_mask():
    mask = np.zeros((10, 10), bool)
    mask[:, :4] = True
    label = apply_rule(mask, np.array([[1, 8]]), None, RefineConfig())
    assert label.rule == "prompt_mask" and np.array_equal(label.values, mask.astype(np.float32))


def test_sidewalk_walk_removes_the_road_sam_overgrew_into():
    mask = np.zeros((10, 10), bool)
    mask[:, :6] = True  # the prompt mask leaked two columns into the road
    label = apply_rule(mask, np.array([[1, 9], [2, 5], [1, 1]]), scene(), load_profile("urban").refine)
    assert label.rule == "refined" and label.footsteps_inside == 1.0
    assert label.values[:6, :4].min() == 1 and label.values[:6, 4:6].max() == 0
    assert label.values[6:, 4:].min() == 1  # the crosswalk is added


def test_crossing_on_the_road_gives_the_road_a_quarter():
    mask = np.zeros((10, 10), bool)
    mask[:, 2:8] = True
    footsteps = np.array([[5, 1], [5, 3], [6, 5]])  # on the road, above the crosswalk
    label = apply_rule(mask, footsteps, scene(), load_profile("urban").refine)
    assert label.rule == "walked_on_removed" and label.footsteps_inside == 0.0
    assert np.allclose(label.values[:6, 4:8], 0.25)  # road inside the mask
    assert label.values[:6, 2:4].min() == 1 and label.values[6:, 4:].min() == 1  # sidewalk part, crosswalk
    assert label.values[:, :2].max() == 0 and label.values[:6, 8:].max() == 0  # outside the mask


def test_field_profile_removes_vegetation_and_adds_nothing():
    refine = load_profile("field").refine
    assert refine.remove_roles == ["vegetation"] and refine.add_roles == []
    grass = np.zeros((10, 10), bool)
    grass[:, 5:] = True
    mask = np.ones((10, 10), bool)
    label = apply_rule(mask, np.array([[1, 9], [2, 2]]), {"vegetation": grass}, refine)
    assert label.rule == "refined" and label.values[:, 5:].max() == 0 and label.values[:, :5].min() == 1
