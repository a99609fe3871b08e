"""A label's confidence in [0, 1], from signals the annotation already has, so a user can find and drop the
labels that are likely wrong without hand-labelling frames.

Signals, each in [0, 1] and recorded on its own in the manifest (`confidence_signals`):

- `prompt_agreement`: the frame is segmented again from each leave-one-out subset of its prompts, and the
  signal is the mean IoU of those masks with the label's mask. One prompt on a shrub, a car or a planter
  gives a mask the other prompts do not, so the subsets disagree.
- `footstep_coverage`: the share of the frame's in-view footsteps (the whole projected track, not only the
  prompts) that the final label marks traversable. A mask that floods elsewhere, or a refinement that cut
  away where the walker went, leaves footsteps outside.
- `colour_consistency`: the share of the label's pixels whose colour (CIE Lab) lies within a few standard
  deviations of the colours under the footsteps. A mask that swallows a planter, a car or the grass beside
  the path takes in colours the walked surface does not have.

- `footstep_visibility`: the share of the frame's in-view footsteps that are not hidden behind something
  (annotate/scene.py; needs the scene's points). Hidden footsteps are not prompts, but a track that goes
  behind things says the frame is cluttered where the walker went.
- `on_ground`: the share of the label's pixels whose line of sight meets the ground plane (the local
  ground under the footsteps, from the poses) within `ground_max_distance_m`. A label on trees, a wall or
  the sky lies above the horizon, however much its colour matches the footsteps' (a wrong pose puts the
  footsteps on a hedge, and the hedge's colour then looks like the walked surface).
- `neighbour_agreement`: the label carried into the nearest earlier and later samples through the ground
  plane (a homography of the fitted ground, from the poses), scored as the IoU with their own labels over
  the ground both see, and averaged over those neighbours: a label that disagrees with most of the labels
  around it is the odd one out. Computed once every sample is written (`neighbour_agreements`).

The confidence is their weighted mean, with the weights of `ConfidenceConfig`; a weight of 0 leaves a
signal out, and the two costly ones (prompt_agreement, neighbour_agreement) are then not computed. A signal
listed in `caps` bounds the confidence from above instead: `on_ground` is the most of the label that can be
path at all, however well the other signals agree.
"""

from __future__ import annotations

import cv2
import numpy as np

from egotrav.camera import CameraModel
from egotrav.config import ConfidenceConfig
from egotrav.geometry import invert_pose, transform_points


def prompt_subsets(prompts: np.ndarray) -> list[np.ndarray]:
    """Every leave-one-out subset of the prompts (none for fewer than two)."""
    if len(prompts) < 2:
        return []
    return [np.delete(prompts, i, axis=0) for i in range(len(prompts))]


def mask_agreement(mask: np.ndarray, others: list[np.ndarray | None]) -> float | None:
    """Mean IoU of `mask` with each of `others` (a subset that gave no mask counts 0); None without others."""
    if not others:
        return None
    scores = []
    for other in others:
        if other is None:
            scores.append(0.0)
            continue
        union = (mask | other).sum()
        scores.append(float((mask & other).sum() / union) if union else 0.0)
    return float(np.mean(scores))


def footstep_coverage(values: np.ndarray, pixels: np.ndarray) -> float | None:
    """Share of the footstep pixels where the label is above 0; None without footsteps."""
    if len(pixels) == 0:
        return None
    height, width = values.shape
    u = np.clip(np.round(pixels[:, 0]).astype(int), 0, width - 1)
    v = np.clip(np.round(pixels[:, 1]).astype(int), 0, height - 1)
    return float((values[v, u] > 0).mean())


def colour_consistency(
    image: np.ndarray, values: np.ndarray, pixels: np.ndarray, config: ConfidenceConfig
) -> float | None:
    """Share of the label's pixels (value above 0) whose Lab colour is within `config.colour_sigmas` standard
    deviations (per channel, at least `config.colour_min_spread`) of the mean colour under the footsteps
    (disks of `config.colour_sample_radius` of the image width around each)."""
    inside = values > 0
    if len(pixels) == 0 or not inside.any():
        return None
    lab = cv2.cvtColor(image, cv2.COLOR_BGR2LAB).astype(np.float32)
    walked = np.zeros(inside.shape, np.uint8)
    radius = max(1, round(config.colour_sample_radius * inside.shape[1]))
    for u, v in np.round(pixels).astype(int):
        cv2.circle(walked, (int(u), int(v)), radius, 1, -1)
    samples = lab[walked > 0]
    if len(samples) == 0:
        return None
    spread = np.maximum(samples.std(axis=0), config.colour_min_spread)
    distance = np.abs((lab[inside] - samples.mean(axis=0)) / spread).max(axis=1)
    return float((distance <= config.colour_sigmas).mean())


def combine(signals: dict[str, float | None], config: ConfidenceConfig) -> float | None:
    """The weighted mean of the signals that were measured, at most each measured signal of `config.caps`;
    None when none was."""
    weights = config.weights()
    present = {name: value for name, value in signals.items() if value is not None and weights.get(name, 0) > 0}
    if not present:
        return None
    total = sum(weights[name] for name in present)
    score = sum(weights[name] * value for name, value in present.items()) / total
    caps = [cap for name in config.caps if (cap := signals.get(name)) is not None]
    return float(min([score, *caps]))


def visibility(visible: int, hidden: int) -> float | None:
    """Share of the in-view footsteps that are not hidden; None without footsteps."""
    return visible / (visible + hidden) if visible + hidden else None


def _ground_rays(
    shape: tuple[int, int],
    world_from_camera: np.ndarray,
    camera: CameraModel,
    up: np.ndarray,
    ground: float,
    max_distance: float,
):
    """A grid of pixels (160 columns) and, for each, where its line of sight meets the plane
    {x . up = ground} and whether it does so in front of the camera within `max_distance`."""
    height, width = shape
    stride = max(1, width // 160)
    v, u = np.mgrid[0:height:stride, 0:width:stride]
    directions = camera.unproject(np.stack([u.ravel(), v.ravel()], axis=1).astype(float)) @ world_from_camera[:3, :3].T
    centre = world_from_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = (ground - centre @ up) / (directions @ up)
    seen = (directions @ up < 0) & (reach > 0) & (reach * np.linalg.norm(directions, axis=1) <= max_distance)
    return v.ravel(), u.ravel(), centre + np.where(seen, reach, 0)[:, None] * directions, seen


def on_ground(
    values: np.ndarray,
    world_from_camera: np.ndarray,
    camera: CameraModel,
    up: np.ndarray,
    ground: float,
    config: ConfidenceConfig,
) -> float | None:
    """Share of the label's grid pixels (value above 0) that look at the ground plane within
    `config.ground_max_distance_m`; None for an empty label."""
    v, u, _, seen = _ground_rays(values.shape, world_from_camera, camera, up, ground, config.ground_max_distance_m)
    inside = values[v, u] > 0
    return float(seen[inside].mean()) if inside.any() else None


def ground_agreement(
    label: np.ndarray,
    world_from_camera: np.ndarray,
    other: np.ndarray,
    other_from_camera: np.ndarray,
    camera: CameraModel,
    up: np.ndarray,
    ground: float,
    config: ConfidenceConfig,
) -> float | None:
    """IoU of two frames' traversable pixels (label > 0) over the ground both see, nearer than
    `config.neighbour_max_distance_m`: a grid of `label`'s pixels is cast onto the plane {x . up = ground},
    which the other camera sees through a homography (its distortion included). None when that common
    ground holds too little traversable label to judge (fewer than `neighbour_min_pixels` of the grid)."""
    rays = _ground_rays(label.shape, world_from_camera, camera, up, ground, config.neighbour_max_distance_m)
    return _agreement(label, rays, other, other_from_camera, camera, config)


def _agreement(
    label: np.ndarray,
    rays,
    other: np.ndarray,
    other_from_camera: np.ndarray,
    camera: CameraModel,
    config: ConfidenceConfig,
) -> float | None:
    """ground_agreement with `label`'s grid already cast onto the ground (`rays`, from _ground_rays)."""
    v, u, points, seen = rays
    there, in_front = camera.project(transform_points(invert_pose(other_from_camera), points), min_depth=0.1)
    seen = seen & in_front & camera.in_image(there)
    if not seen.any():
        return None
    mine = label[v[seen], u[seen]] > 0
    theirs = other[np.round(there[seen, 1]).astype(int), np.round(there[seen, 0]).astype(int)] > 0
    union = (mine | theirs).sum()
    if union < config.neighbour_min_pixels:
        return None
    return float((mine & theirs).sum() / union)


def neighbour_agreements(
    records: list[dict], labels: dict, track, camera: CameraModel, config: ConfidenceConfig
) -> dict[str, float | None]:
    """`neighbour_agreement` per sample id: the mean ground agreement with the `config.neighbour_count`
    nearest earlier and later samples each that are between `neighbour_min_gap_s` and `neighbour_max_gap_s`
    away in time (a frame a few milliseconds away would agree with any label). `labels` maps an id to a
    function giving its label image; `records` need id, timestamp and ground_height."""
    ordered = sorted(records, key=lambda r: r["timestamp"])
    times = np.array([r["timestamp"] for r in ordered])
    poses = track.interpolate(times) if ordered else []
    results = {}
    for i, record in enumerate(ordered):
        gaps = np.abs(times - times[i])
        usable = (gaps >= config.neighbour_min_gap_s) & (gaps <= config.neighbour_max_gap_s)
        earlier, later = np.flatnonzero(usable[:i])[::-1], i + 1 + np.flatnonzero(usable[i + 1 :])
        neighbours = [*earlier[: config.neighbour_count], *later[: config.neighbour_count]]
        scores = []
        if neighbours:  # this sample's grid is cast onto its ground once, for all of its neighbours
            label = labels[record["id"]]()
            rays = _ground_rays(
                label.shape, poses[i], camera, track.up, record["ground_height"], config.neighbour_max_distance_m
            )
            for j in neighbours:
                score = _agreement(label, rays, labels[ordered[j]["id"]](), poses[j], camera, config)
                if score is not None:
                    scores.append(score)
        results[record["id"]] = float(np.mean(scores)) if scores else None
    return results
