"""Structure from motion on keyframes with COLMAP (pycolmap): SIFT, sequential matching, incremental mapping.

Short walking clips need two things COLMAP's defaults do not give: a smaller initial triangulation angle
and model size, and intrinsics held fixed while the first views register. Refining a fisheye lens's
distortion from the first two views diverges (measured on the bundled GoPro walk: k1 ran to 3.4 and no
third view registered), so the map is built with the prior intrinsics and one final bundle adjustment
refines focal length and distortion over all views.
"""

from __future__ import annotations

import cv2  # noqa: F401  OpenCV's image libraries must load before pycolmap's: the other order crashes PNG writes

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pycolmap

from egotrav.camera import CameraModel
from egotrav.config import PosesConfig
from egotrav.errors import InputError
from egotrav.logs import output_to

@dataclass(frozen=True)
class SfmResult:
    names: list[str]  # registered keyframe image names, in time order
    world_from_camera: np.ndarray  # len(names) x 4 x 4, COLMAP's arbitrary world and scale
    camera: CameraModel
    points: np.ndarray  # N x 3
    colors: np.ndarray  # N x 3 uint8 RGB
    ground_candidate: np.ndarray  # N bool: seen in the bottom part of some image
    reprojection_error: float
    registered: int
    total: int
    attempts: int = 1  # mappings run, each with the next random seed


def colmap_camera(camera: CameraModel) -> tuple[str, str]:
    """COLMAP model name and parameter string for an egotrav camera."""
    f = (camera.fx, camera.fy, camera.cx, camera.cy)
    if camera.model == "pinhole":
        return "PINHOLE", _params(f)
    if camera.model == "kannala_brandt":
        return "OPENCV_FISHEYE", _params((*f, *camera.distortion))
    k = tuple(camera.distortion) + (0.0,) * (5 - len(camera.distortion))
    return "FULL_OPENCV", _params((*f, *k[:4], k[4], 0.0, 0.0, 0.0))


def _params(values) -> str:
    return ",".join(repr(float(v)) for v in values)


def prior_camera(model: str, width: int, height: int, focal_fraction: float) -> str:
    """Starting parameters for an estimated camera: focal from the prior, centred, no distortion."""
    f, cx, cy = focal_fraction * width, width / 2, height / 2
    params = {
        "SIMPLE_PINHOLE": (f, cx, cy), "PINHOLE": (f, f, cx, cy), "SIMPLE_RADIAL": (f, cx, cy, 0.0),
        "RADIAL": (f, cx, cy, 0.0, 0.0), "OPENCV": (f, f, cx, cy, 0.0, 0.0, 0.0, 0.0),
        "SIMPLE_RADIAL_FISHEYE": (f, cx, cy, 0.0), "RADIAL_FISHEYE": (f, cx, cy, 0.0, 0.0),
        "OPENCV_FISHEYE": (f, f, cx, cy, 0.0, 0.0, 0.0, 0.0),
    }
    if model not in params:
        raise InputError(f"camera model {model!r} is not supported; use one of {', '.join(params)}")
    return _params(params[model])


def egotrav_camera(camera: pycolmap.Camera) -> CameraModel:
    """An egotrav camera from a COLMAP one (the fisheye models are Kannala-Brandt, the others radial-tangential)."""
    name, p = camera.model.name, [float(v) for v in camera.params]
    size = {"width": int(camera.width), "height": int(camera.height)}
    if name == "SIMPLE_PINHOLE":
        return CameraModel(p[0], p[0], p[1], p[2], **size)
    if name == "PINHOLE":
        return CameraModel(*p, **size)
    if name in ("SIMPLE_RADIAL", "RADIAL"):
        k = p[3:] + [0.0] * (5 - len(p))
        return CameraModel(p[0], p[0], p[1], p[2], "radtan", (k[0], k[1], 0.0, 0.0), **size)
    if name in ("OPENCV", "FULL_OPENCV"):
        if name == "FULL_OPENCV" and any(p[9:]):
            raise InputError("the rational distortion terms k4..k6 of FULL_OPENCV are not supported")
        return CameraModel(*p[:4], "radtan", tuple(p[4:9]), **size)
    if name in ("SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE"):
        k = p[3:] + [0.0] * (7 - len(p))
        return CameraModel(p[0], p[0], p[1], p[2], "kannala_brandt", tuple(k[:4]), **size)
    if name == "OPENCV_FISHEYE":
        return CameraModel(*p[:4], "kannala_brandt", tuple(p[4:8]), **size)
    raise InputError(f"COLMAP camera model {name} has no egotrav equivalent")


def reconstruct(images: Path, names: list[str], work: Path, config: PosesConfig, width: int, height: int,
                calibration: CameraModel | None = None,
                disagreement: Callable[[SfmResult], float] | None = None) -> SfmResult:
    """Run COLMAP on the keyframe images; with `calibration` the intrinsics stay fixed throughout.

    Mapping is seeded, so a run repeats exactly. With `disagreement` (a reconstruction's mean angle in
    degrees against independent gravity data), mapping is retried with the next seed while that exceeds
    `max_gravity_spread_deg`, and the most consistent model is kept. COLMAP's log goes to work/colmap.log.
    """
    if len(names) < config.min_model_size:
        raise InputError(f"only {len(names)} keyframes: a reconstruction needs at least {config.min_model_size} "
                         "(the clip is too short or the camera does not move)")
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    best: tuple[float, SfmResult] | None = None
    with output_to(work / "colmap.log"):
        _features_and_matches(images, names, work / "database.db", config, width, height, calibration)
        for seed in range(config.mapping_attempts):
            model = _map(images, work, config, calibration, seed)
            if model is None:
                continue
            result = _result(model, len(names), config.ground_image_fraction, seed + 1)
            score = disagreement(result) if disagreement is not None else 0.0
            if best is None or score < best[0]:
                best = (score, result)
            if score <= config.max_gravity_spread_deg:
                break
    if best is None:
        raise InputError(f"COLMAP could not reconstruct the {len(names)} keyframes (too little motion or texture, "
                         "or too dark)")
    return best[1]


def _features_and_matches(images: Path, names: list[str], database: Path, config: PosesConfig, width: int,
                          height: int, calibration: CameraModel | None) -> None:
    reader = pycolmap.ImageReaderOptions()
    if calibration is not None:
        reader.camera_model, reader.camera_params = colmap_camera(calibration)
    else:
        reader.camera_model = config.camera_model
        reader.camera_params = prior_camera(config.camera_model, width, height, config.focal_prior)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.use_gpu, extraction.num_threads = False, -1
    pycolmap.extract_features(database, images, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
    pairing = pycolmap.SequentialPairingOptions()
    pairing.overlap, pairing.quadratic_overlap = config.sequential_overlap, False
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    pycolmap.match_sequential(database, matching_options=matching, pairing_options=pairing, device=pycolmap.Device.cpu)


def _map(images: Path, work: Path, config: PosesConfig, calibration: CameraModel | None,
         seed: int) -> pycolmap.Reconstruction | None:
    """One seeded incremental mapping with the intrinsics fixed, then (if estimated) a refining adjustment."""
    pycolmap.set_random_seed(seed)
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.random_seed = seed
    mapping.min_model_size = config.min_model_size
    mapping.mapper.init_min_tri_angle = config.init_min_tri_angle
    mapping.ba_refine_focal_length = mapping.ba_refine_extra_params = mapping.ba_refine_principal_point = False
    output = work / f"sparse_{seed}"
    output.mkdir()
    models = pycolmap.incremental_mapping(work / "database.db", images, output, mapping)
    if not models:
        return None
    reconstruction = max(models.values(), key=lambda r: r.num_reg_images())
    if calibration is None:
        adjustment = pycolmap.BundleAdjustmentOptions()
        adjustment.refine_focal_length, adjustment.refine_extra_params = True, True
        adjustment.refine_principal_point = False
        pycolmap.bundle_adjustment(reconstruction, adjustment)
    return reconstruction


def _result(reconstruction: pycolmap.Reconstruction, total: int, ground_fraction: float, attempts: int) -> SfmResult:
    images = sorted(reconstruction.images.values(), key=lambda image: image.name)
    camera = egotrav_camera(next(iter(reconstruction.cameras.values())))
    poses = []
    for image in images:
        pose = np.eye(4)
        pose[:3, :] = image.cam_from_world().inverse().matrix()
        poses.append(pose)
    ids = list(reconstruction.points3D.keys())
    position = {point_id: i for i, point_id in enumerate(ids)}
    points = np.array([reconstruction.points3D[i].xyz for i in ids]).reshape(-1, 3)
    colors = np.array([reconstruction.points3D[i].color for i in ids], dtype=np.uint8).reshape(-1, 3)
    ground = np.zeros(len(ids), dtype=bool)
    bottom = (1 - ground_fraction) * camera.height
    for image in images:
        for point in image.points2D:
            if point.has_point3D() and point.xy[1] >= bottom:
                ground[position[point.point3D_id]] = True
    return SfmResult([i.name for i in images], np.array(poses), camera, points, colors, ground,
                     float(reconstruction.compute_mean_reprojection_error()), len(images), total, attempts)
