"""Structure from motion on keyframes with COLMAP (pycolmap): SIFT, sequential matching, incremental or
global mapping.

Short walking clips need two things COLMAP's defaults do not give: a smaller initial triangulation angle
and model size, and intrinsics held fixed while the first views register. Refining a fisheye lens's
distortion from the first two views diverges (measured on the bundled GoPro walk: k1 ran to 3.4 and no
third view registered), so the map is built with the prior intrinsics and one final bundle adjustment
refines focal length and distortion over all views.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import shutil
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeGuard

import cv2  # noqa: F401  OpenCV's image libraries must load before pycolmap's: the other order crashes PNG writes
import numpy as np
import pycolmap

from egotrav.camera import CameraModel
from egotrav.config import PosesConfig
from egotrav.errors import InputError
from egotrav.logs import Progress, counting_log, output_to

# COLMAP's glog writes log files into the system temporary folder, never removed (its bundle adjustment
# turns logtostderr off again, so that flag is not enough): no severity goes to a file, and everything still
# goes to stderr, which `reconstruct` sends to work/colmap.log inside the output folder.
for _level in (pycolmap.logging.INFO, pycolmap.logging.WARNING, pycolmap.logging.ERROR, pycolmap.logging.FATAL):
    pycolmap.logging.set_log_destination(_level, "")
pycolmap.logging.logtostderr = True


#: Mapping and bundle adjustment run on one thread. On all threads, two runs of the bundled walk from the
#: same database (one beside two busy processes) gave trajectories 6e-14 apart in 317 of their values, so
#: trajectory.tum differed; on one thread they are byte-identical. Ceres adds up its threads' partial
#: results in the order they finish. Matching runs on one thread too: on all threads, the first of six
#: matchings of the walk's database in one process (beside two busy processes) gave other raw matches for 4
#: pairs (21 against 487 for one), and the five after it agreed; on one thread four of four agreed, and it
#: took 45 s instead of 41 s on a quiet 2-core machine. Extraction stays parallel: once images are
#: numbered by name, its results do not depend on which thread finishes first.
MAPPING_THREADS = 1


@dataclass(frozen=True)
class Refinement:
    """What refining an estimated camera did: the focal length's relative move and the reprojection gain."""

    focal_change: float
    error_gain: float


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
    mapper: str = "incremental"  # which COLMAP mapper made it: incremental or global
    mapper_reason: str = ""
    keyframe_retry: str | None = None  # why the keyframes were made denser and what the first ones gave
    refinement: Refinement | None = None  # None when the camera was given
    copied_pairs: int = 0  # matched pairs copied from an overlapping chunk (verified again if its lens differs)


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
        "SIMPLE_PINHOLE": (f, cx, cy),
        "PINHOLE": (f, f, cx, cy),
        "SIMPLE_RADIAL": (f, cx, cy, 0.0),
        "RADIAL": (f, cx, cy, 0.0, 0.0),
        "OPENCV": (f, f, cx, cy, 0.0, 0.0, 0.0, 0.0),
        "SIMPLE_RADIAL_FISHEYE": (f, cx, cy, 0.0),
        "RADIAL_FISHEYE": (f, cx, cy, 0.0, 0.0),
        "OPENCV_FISHEYE": (f, f, cx, cy, 0.0, 0.0, 0.0, 0.0),
    }
    if model not in params:
        raise InputError(f"camera model {model!r} is not supported; use one of {', '.join(params)}")
    return _params(params[model])


def egotrav_camera(camera: pycolmap.Camera) -> CameraModel:
    """An egotrav camera from a COLMAP one (the fisheye models are Kannala-Brandt, the others radial-tangential)."""
    name, p = camera.model.name, [float(v) for v in camera.params]
    width, height = int(camera.width), int(camera.height)
    if name in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL", "SIMPLE_RADIAL_FISHEYE", "RADIAL_FISHEYE"):
        f, cx, cy = p[:3]
        fx, fy, k = f, f, p[3:] + [0.0] * 4  # one focal length, then up to 4 radial terms
    elif name in ("PINHOLE", "OPENCV", "FULL_OPENCV", "OPENCV_FISHEYE"):
        fx, fy, cx, cy = p[:4]
        k = p[4:]
    else:
        raise InputError(f"COLMAP camera model {name} has no egotrav equivalent")
    if name in ("SIMPLE_PINHOLE", "PINHOLE"):
        return CameraModel(fx, fy, cx, cy, width=width, height=height)
    if name in ("SIMPLE_RADIAL", "RADIAL"):
        return CameraModel(fx, fy, cx, cy, "radtan", (k[0], k[1], 0.0, 0.0), width=width, height=height)
    if name in ("OPENCV", "FULL_OPENCV"):
        if name == "FULL_OPENCV" and any(p[9:]):
            raise InputError("the rational distortion terms k4..k6 of FULL_OPENCV are not supported")
        return CameraModel(fx, fy, cx, cy, "radtan", tuple(k[:5]), width=width, height=height)
    return CameraModel(fx, fy, cx, cy, "kannala_brandt", tuple(k[:4]), width=width, height=height)


def reconstruct(
    images: Path,
    names: list[str],
    work: Path,
    config: PosesConfig,
    width: int,
    height: int,
    calibration: CameraModel | None,
    badness: Callable[[SfmResult], float] | None,
    progress: Progress,
    denser: Callable[[], tuple[Path, list[str]]] | None = None,
    earlier: Path | None = None,
) -> SfmResult:
    """Run COLMAP on the keyframe images; with `calibration` the intrinsics stay fixed throughout.

    A reconstruction is acceptable when it registers `min_registered_fraction` of the keyframes and its
    `badness` (how far it disagrees with what else is known of the world's up: the recording's gravity, or a
    level track; in units of the allowed disagreement) is at most 1. Incremental mapping is seeded (a run
    repeats exactly) and retried with the next seed while not acceptable. Then, when no reconstruction
    registered enough keyframes and given `denser` (which chooses denser keyframes and returns their folder
    and names), the whole mapping runs once more on those before any other mapper is tried: keyframes too
    far apart is the cheaper thing to rule out (KITTI 06's 6 keyframes give the incremental mapper no
    initial pair; its 11 frames map). A reconstruction that registers enough but disagrees with the up is
    not retried denser: on the 4x walk's last chunk that took 1580 s of incremental mapping for a
    disagreement of 1.61 instead of 1.71, where the global mapper then gave 0.44 in 95 s. `config.mapper`
    "auto" then runs the global mapper (GLOMAP) and keeps the better reconstruction. The result says which
    mapper made it, why, and what the denser retry found. COLMAP's log goes to work/colmap.log. `earlier`: an
    overlapping chunk's finished database, whose features and matched pairs of the same keyframes are copied,
    not made again (see _copy_features and _copy_matches): the database is the same, in less time.
    """
    if len(names) < config.min_model_size:
        raise InputError(
            f"only {len(names)} keyframes: a reconstruction needs at least {config.min_model_size} "
            "(the clip is too short or the camera does not move)"
        )
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    log = work / "colmap.log"
    retry, mapped = None, work  # the folder of the mapping that counts
    with output_to(log), counting_log(log, progress):
        first = "global" if config.mapper == "global" else "incremental"  # "auto" starts incremental
        judge, tried, copied = _mappings(
            images, names, work, config, (width, height), calibration, badness, progress, first, earlier
        )
        if denser is not None and not any(judge.registers_enough(r) for r in tried.values()):
            before = _counts(tried, judge, len(names))
            images, names = denser()
            retry, mapped = f"{before}; retried on {len(names)} denser keyframes", work / "denser"
            judge, tried, _ = _mappings(
                images, names, mapped, config, (width, height), calibration, badness, progress, first
            )
        if config.mapper == "auto" and not judge.acceptable(tried["incremental"]):
            progress.phase("COLMAP global mapping")
            tried["global"] = _global(images, mapped, config, calibration, len(names))
    return dataclasses.replace(_best(tried, judge, len(names), config, retry), copied_pairs=copied)


def _best(tried: dict, judge, keyframes: int, config: PosesConfig, retry: str | None) -> SfmResult:
    """The best of the mappers' reconstructions (`tried`: None for one that failed), saying which and why."""
    done = {name: result for name, result in tried.items() if result is not None}
    if not done:
        raise InputError(
            f"COLMAP could not reconstruct the {keyframes} keyframes with the "
            f"{' or the '.join(tried)} mapper (too little motion or texture, or too dark)"
            + (f" ({retry})" if retry else "")
        )
    name = max(done, key=lambda n: judge.key(done[n]))
    if len(tried) == 1:
        why = (
            f"the {name} mapper was asked for"
            if config.mapper == name
            else "the incremental reconstruction was acceptable"
        )
    else:
        why = "the incremental reconstruction was not acceptable, so the global mapper ran too"
    return dataclasses.replace(
        done[name],
        mapper=name,
        keyframe_retry=retry,
        mapper_reason=f"{why} (registered and disagreement in units of its limit: {_counts(tried, judge, keyframes)})",
    )


def _mappings(
    images: Path,
    names: list[str],
    work: Path,
    config: PosesConfig,
    size: tuple[int, int],
    calibration: CameraModel | None,
    badness: Callable[[SfmResult], float] | None,
    progress: Progress,
    mapper: str,
    earlier: Path | None = None,
) -> tuple[_Judge, dict[str, SfmResult | None], int]:
    """Features, matches and `mapper` ("incremental" or "global") on one set of keyframes, in `work`; and the
    number of matched pairs copied from the `earlier` database."""
    work.mkdir(parents=True, exist_ok=True)
    judge = _Judge(math.ceil(config.min_registered_fraction * len(names)), badness)
    pycolmap.set_random_seed(0)  # matching's RANSAC draws random numbers too: a rerun must repeat
    progress.phase("COLMAP features", len(names))
    _features(images, names, work / "database.db", config, *size, calibration, earlier)
    progress.phase("COLMAP matching", len(names))
    copied = 0 if earlier is None else _copy_matches(earlier, work / "database.db")
    _matches(work / "database.db", config)
    if mapper == "incremental":
        progress.phase("COLMAP incremental mapping", len(names))
        made = _incremental(images, work, config, calibration, len(names), judge, progress)
        return judge, {"incremental": made}, copied
    progress.phase("COLMAP global mapping")
    return judge, {"global": _global(images, work, config, calibration, len(names))}, copied


def _counts(tried: dict[str, SfmResult | None], judge: _Judge, total: int) -> str:
    return "; ".join(
        f"{n} {r.registered if r else 0}/{total}, disagreement {'-' if r is None else f'{judge.badness(r):.2f}'}"
        for n, r in tried.items()
    )


class _Judge:
    """Ranks reconstructions: acceptable ones first (enough registered, badness at most 1), then by registered
    keyframes, then by lower badness."""

    def __init__(self, enough: int, badness: Callable[[SfmResult], float] | None):
        self.enough, self._badness = enough, badness
        # Each result judged, with its badness, found by identity. Not a dict by id(): a result made after
        # another was freed can get its id, and so its badness (under load, the global reconstruction of a
        # walk was once judged with a freed incremental one's, and the worse one kept).
        self._known: list[tuple[SfmResult, float]] = []

    def badness(self, result: SfmResult) -> float:
        for known, value in self._known:
            if known is result:
                return value
        value = 0.0 if self._badness is None else float(self._badness(result))
        self._known.append((result, value))
        return value

    def registers_enough(self, result: SfmResult | None) -> TypeGuard[SfmResult]:
        return result is not None and result.registered >= self.enough

    def acceptable(self, result: SfmResult | None) -> bool:
        return self.registers_enough(result) and self.badness(result) <= 1.0

    def key(self, result: SfmResult) -> tuple:
        return self.acceptable(result), result.registered, -self.badness(result)


def _features(
    images: Path,
    names: list[str],
    database: Path,
    config: PosesConfig,
    width: int,
    height: int,
    calibration: CameraModel | None,
    earlier: Path | None = None,
) -> None:
    """SIFT features of the keyframes into a new `database`, those the `earlier` database (an overlapping
    chunk's) has for the same names copied from it rather than extracted again; images numbered by name."""
    known = set()
    if earlier is not None:
        with sqlite3.connect(earlier) as db:
            known = {n for (n,) in db.execute("SELECT name FROM images JOIN descriptors USING (image_id)")}
    new = [name for name in names if name not in known]
    copied = [name for name in names if name in known] if new else []  # none new: nothing made the camera
    reader = pycolmap.ImageReaderOptions()
    if calibration is not None:
        reader.camera_model, reader.camera_params = colmap_camera(calibration)
    else:
        reader.camera_model = config.camera_model
        reader.camera_params = prior_camera(config.camera_model, width, height, config.focal_prior)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.use_gpu, extraction.num_threads = False, -1
    pycolmap.extract_features(
        database,
        images,
        image_names=new or names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )
    if earlier is not None and copied:
        _copy_features(earlier, database, copied)
    _number_images_by_name(database)


def _copy_features(earlier: Path, database: Path, names: list[str]) -> None:
    """The keypoints and descriptors of `names` from `earlier` into `database`, each image added as the
    extractor adds one (its camera, and a frame of its own with the same id in the one rig): extraction is the
    same on the same image file, so the database is the one extracting them all would have made."""
    with sqlite3.connect(database) as db:
        db.execute("ATTACH DATABASE ? AS earlier", (str(earlier),))
        (camera, rig, sensor_type), *others = db.execute(
            "SELECT camera_id, rig_id, sensor_type FROM images JOIN frame_data ON data_id = image_id "
            "JOIN frames USING (frame_id) GROUP BY camera_id, rig_id, sensor_type"
        ).fetchall()
        if others:
            raise RuntimeError(f"{database} has more than one camera, rig or sensor type")
        (last,) = db.execute("SELECT max(image_id) FROM images").fetchone()
        for image_id, name in enumerate(names, start=last + 1):
            (old,) = db.execute("SELECT image_id FROM earlier.images WHERE name = ?", (name,)).fetchone()
            db.execute("INSERT INTO images (image_id, name, camera_id) VALUES (?, ?, ?)", (image_id, name, camera))
            db.execute("INSERT INTO frames (frame_id, rig_id) VALUES (?, ?)", (image_id, rig))
            db.execute("INSERT INTO frame_data VALUES (?, ?, ?, ?)", (image_id, image_id, camera, sensor_type))
            for table, columns in (("keypoints", "rows, cols, data"), ("descriptors", "type, rows, cols, data")):
                db.execute(
                    f"INSERT INTO {table} (image_id, {columns}) SELECT ?, {columns} FROM earlier.{table} "
                    "WHERE image_id = ?",
                    (image_id, old),
                )


def _number_images_by_name(database: Path) -> None:
    """Renumber the database's images in name (time) order.

    COLMAP's extractor gives an image its id when its thread finishes, so under parallel extraction the ids
    follow the scheduler (measured on the bundled walk: two runs swapped the ids of two pairs of images),
    and matching and mapping visit images in id order: the same frames gave another trajectory. Each image
    has its own frame and one camera serves all, so the images' ids alone are permuted, with their
    keypoints and descriptors."""
    with sqlite3.connect(database) as db:
        rows = db.execute("SELECT image_id, name FROM images").fetchall()
        ids = sorted(image_id for image_id, _ in rows)
        new_id = {old: ids[rank] for rank, (old, _) in enumerate(sorted(rows, key=lambda row: row[1]))}
        shift = max(ids, default=0) + 1  # out of the way first, so no two rows share an id mid-way
        for table in ("images", "keypoints", "descriptors"):
            db.execute(f"UPDATE {table} SET image_id = image_id + ?", (shift,))
            db.executemany(
                f"UPDATE {table} SET image_id = ? WHERE image_id = ?",
                [(new, old + shift) for old, new in new_id.items()],
            )


#: COLMAP's pair id of images id1 < id2 (its kMaxNumImages).
_PAIR = 2147483647


def _copy_matches(earlier: Path, database: Path) -> int:
    """Copy into `database` the matches of every pair the `earlier` database (an overlapping chunk's, finished)
    already has, for images whose keypoints and descriptors are the same bytes in both (the same keyframe
    file and extraction), and their verified geometries where the lens is the same too; the matcher then
    skips those pairs, or only verifies them where the lens differs (the first chunk estimated its own).
    Matching is the costliest step before mapping and each pair's verification is seeded, so a copied pair is
    the one this chunk would have made. Returns the number of pairs copied."""
    with sqlite3.connect(database) as db:
        db.execute("ATTACH DATABASE ? AS earlier", (str(earlier),))
        same_lens = db.execute(
            "SELECT count(*) = 0 FROM earlier.cameras oc JOIN cameras nc "
            "WHERE (oc.model, oc.width, oc.height, oc.params, oc.prior_focal_length) "
            "!= (nc.model, nc.width, nc.height, nc.params, nc.prior_focal_length)"
        ).fetchone()[0]
        new_id = dict(
            db.execute(
                "SELECT old.image_id, new.image_id FROM earlier.images old JOIN images new ON old.name = new.name "
                "JOIN earlier.keypoints ok ON ok.image_id = old.image_id "
                "JOIN keypoints nk ON nk.image_id = new.image_id "
                "JOIN earlier.descriptors od ON od.image_id = old.image_id "
                "JOIN descriptors nd ON nd.image_id = new.image_id "
                "WHERE ok.data = nk.data AND od.data = nd.data AND od.type = nd.type"
            ).fetchall()
        )
        pairs = {}  # earlier pair id -> this database's, where both images are the same and keep their order
        for (pair_id,) in db.execute("SELECT pair_id FROM earlier.matches"):
            first, second = new_id.get(pair_id // _PAIR), new_id.get(pair_id % _PAIR)
            if first is not None and second is not None and first < second:
                pairs[pair_id] = first * _PAIR + second
        db.execute("CREATE TEMP TABLE copied (old INTEGER PRIMARY KEY, new INTEGER)")
        db.executemany("INSERT INTO copied VALUES (?, ?)", pairs.items())
        tables = [("matches", "rows, cols, data")]
        if same_lens:
            tables.append(("two_view_geometries", "rows, cols, data, config, F, E, H, qvec, tvec, camera1, camera2"))
        for table, columns in tables:  # in SQL: the earlier chunk's blobs never pass through Python
            db.execute(
                f"INSERT INTO {table} (pair_id, {columns}) SELECT copied.new, {columns} "
                f"FROM earlier.{table} JOIN copied ON pair_id = copied.old"
            )
    return len(pairs)


def _matches(database: Path, config: PosesConfig) -> None:
    pairing = pycolmap.SequentialPairingOptions()
    pairing.overlap, pairing.quadratic_overlap = config.sequential_overlap, False
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu, matching.num_threads = False, MAPPING_THREADS
    # Each pair's geometric verification seeds its own RANSAC: by default a worker thread's first draw seeds
    # it from the clock, and the inliers (and everything after them) then differ from run to run.
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = 0
    pycolmap.match_sequential(
        database,
        matching_options=matching,
        pairing_options=pairing,
        verification_options=verification,
        device=pycolmap.Device.cpu,
    )


def _incremental(
    images: Path,
    work: Path,
    config: PosesConfig,
    calibration: CameraModel | None,
    total: int,
    judge: _Judge,
    progress: Progress,
) -> SfmResult | None:
    """Seeded incremental mappings, retried with the next seed while not acceptable: the best of them."""
    best: SfmResult | None = None
    for seed in range(config.mapping_attempts):
        pycolmap.set_random_seed(seed)
        mapping = incremental_options(config, seed)
        output = work / f"incremental_{seed}"
        output.mkdir()
        registered = itertools.count(3)  # the initial pair registers two images before the first callback
        models = pycolmap.incremental_mapping(
            work / "database.db",
            images,
            output,
            mapping,
            next_image_callback=lambda counter=registered: progress.update(next(counter)),
        )
        if not models:
            continue
        reconstruction = max(models.values(), key=lambda r: r.num_reg_images())
        refinement = _refine_intrinsics(reconstruction, calibration)
        result = _result(reconstruction, total, config, seed + 1, refinement)
        if best is None or judge.key(result) > judge.key(best):
            best = result
        if judge.acceptable(result):
            break
    return best


def incremental_options(config: PosesConfig, seed: int) -> pycolmap.IncrementalPipelineOptions:
    """COLMAP's incremental mapping as egotrav runs it: seeded, on MAPPING_THREADS, a short clip's initial
    pair and model size, and the intrinsics held while mapping (see the module's docstring)."""
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.random_seed, mapping.num_threads = seed, MAPPING_THREADS
    mapping.min_model_size = config.min_model_size
    mapping.mapper.init_min_tri_angle = config.init_min_tri_angle
    mapping.ba_refine_focal_length = mapping.ba_refine_extra_params = mapping.ba_refine_principal_point = False
    return mapping


def _global(
    images: Path, work: Path, config: PosesConfig, calibration: CameraModel | None, total: int
) -> SfmResult | None:
    """One seeded global mapping (GLOMAP: rotation averaging, then positions and points at once)."""
    pycolmap.set_random_seed(0)
    mapping = pycolmap.GlobalPipelineOptions()
    mapping.random_seed, mapping.num_threads = 0, MAPPING_THREADS
    mapping.mapper.random_seed, mapping.mapper.num_threads = 0, MAPPING_THREADS
    mapping.min_model_size = config.min_model_size
    adjustment = mapping.mapper.bundle_adjustment
    adjustment.refine_focal_length = adjustment.refine_extra_params = adjustment.refine_principal_point = False
    output = work / "global"
    output.mkdir()
    models = pycolmap.global_mapping(work / "database.db", images, output, mapping)
    if not models:
        return None
    reconstruction = max(models.values(), key=lambda r: r.num_reg_images())
    refinement = _refine_intrinsics(reconstruction, calibration)
    return _result(reconstruction, total, config, 1, refinement)


def _refine_intrinsics(reconstruction: pycolmap.Reconstruction, calibration: CameraModel | None) -> Refinement | None:
    """With an estimated camera, one bundle adjustment over all views refines focal length and distortion;
    returns how far the focal length moved from its prior and how much the fit gained."""
    if calibration is not None:
        return None
    prior_focal = float(next(iter(reconstruction.cameras.values())).params[0])
    prior_error = reconstruction.compute_mean_reprojection_error()
    adjustment = pycolmap.BundleAdjustmentOptions()
    adjustment.ceres.solver_options.num_threads = MAPPING_THREADS
    adjustment.refine_focal_length, adjustment.refine_extra_params = True, True
    adjustment.refine_principal_point = False
    pycolmap.bundle_adjustment(reconstruction, adjustment)
    focal = float(next(iter(reconstruction.cameras.values())).params[0])
    error = reconstruction.compute_mean_reprojection_error()
    return Refinement(abs(focal / prior_focal - 1), 1 - error / prior_error if prior_error > 0 else 0.0)


def _result(
    reconstruction: pycolmap.Reconstruction,
    total: int,
    config: PosesConfig,
    attempts: int,
    refinement: Refinement | None,
) -> SfmResult:
    images = sorted(reconstruction.images.values(), key=lambda image: image.name)
    camera = egotrav_camera(next(iter(reconstruction.cameras.values())))
    assert camera.width is not None and camera.height is not None  # egotrav_camera always gives the size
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
    bottom = (1 - config.ground_image_fraction) * camera.height
    half_band = config.ground_image_width_fraction * camera.width / 2
    for image in images:
        for point in image.points2D:
            if point.has_point3D() and point.xy[1] >= bottom and abs(point.xy[0] - camera.width / 2) <= half_band:
                ground[position[point.point3D_id]] = True
    return SfmResult(
        [i.name for i in images],
        np.array(poses),
        camera,
        points,
        colors,
        ground,
        float(reconstruction.compute_mean_reprojection_error()),
        len(images),
        total,
        attempts,
        refinement=refinement,
    )
