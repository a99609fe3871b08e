"""The hand-off of `egotrav poses`: poses.json (PosesReport) with its self-checks, read back for the verbs that
use a poses folder (footsteps, annotate, map), which refuse a folder whose checks failed unless told to accept it.

Each check compares one measured number with its limit from the `poses` config section; a check that
cannot be measured for a recording (gravity spread without gravity data) is recorded as not measured.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, PrivateAttr, ValidationError, field_serializer

from egotrav.config import PosesConfig
from egotrav.errors import InputError
from egotrav.io.recording import Recording
from egotrav.results import StageReport

REPORT = "poses.json"


class Check(BaseModel):
    """One self-check: the measured value, its limit in words, whether it passed (None: not measured)."""

    value: float | None
    limit: str
    passed: bool | None
    unit: str = ""

    def sentence(self, name: str) -> str:
        return f"{name} {self.value:.3g}{self.unit} (limit {self.limit})"


def evaluate_checks(measured: dict[str, float | None], config: PosesConfig) -> dict[str, Check]:
    """The checks of a reconstruction from its measured numbers (None where not measured); `refinement_gain`
    in `measured` is the camera_estimate check's second number."""
    low, high = config.camera_height_range_m
    limits = {
        "registered_fraction": (
            lambda v: v >= config.min_registered_fraction,
            f">= {config.min_registered_fraction}",
            "",
        ),
        "reprojection_error": (
            lambda v: v <= config.max_reprojection_error_px,
            f"<= {config.max_reprojection_error_px} px",
            " px",
        ),
        "gravity_spread": (
            lambda v: v <= config.max_gravity_spread_deg,
            f"<= {config.max_gravity_spread_deg} deg",
            " deg",
        ),
        "ground_vs_up": (lambda v: v <= config.max_ground_tilt_deg, f"<= {config.max_ground_tilt_deg} deg", " deg"),
        "camera_height": (lambda v: low <= v <= high, f"{low}-{high} m", " m"),
        "scale_sources": (lambda v: v <= config.scale_tolerance, f"<= {config.scale_tolerance}", ""),
        "track_level": (lambda v: v <= config.max_track_slope_deg, f"<= {config.max_track_slope_deg} deg", " deg"),
        "ground_support": (lambda v: v >= config.min_ground_support, f">= {config.min_ground_support}", ""),
        "step_consistency": (lambda v: v <= config.max_step_ratio, f"<= {config.max_step_ratio}", ""),
        "height_along_track": (lambda v: v <= config.max_height_spread, f"<= {config.max_height_spread}", ""),
        "height_excursion": (lambda v: v <= config.max_height_excursion, f"<= {config.max_height_excursion}", ""),
        "camera_estimate": (
            lambda v: (
                v <= config.max_focal_change or (measured.get("refinement_gain") or 0.0) >= config.min_refinement_gain
            ),
            f"focal within {config.max_focal_change} of its prior, unless the fit gains {config.min_refinement_gain}",
            "",
        ),
        "imu_vs_video": (
            lambda v: v <= config.max_imu_rotation_residual_deg,
            f"<= {config.max_imu_rotation_residual_deg} deg",
            " deg",
        ),
    }
    checks = {}
    for name, (passes, limit, unit) in limits.items():
        value = measured.get(name)
        checks[name] = Check(
            value=None if value is None else round(float(value), 4),
            limit=limit,
            passed=None if value is None else bool(passes(value)),
            unit=unit,
        )
    return checks


def failed_sentence(checks: dict[str, Check], folder: Path, consequence: str) -> str | None:
    """One sentence naming every failed check and what follows from it, or None when all passed."""
    failed = [check.sentence(name) for name, check in checks.items() if check.passed is False]
    if not failed:
        return None
    how_many = f"{len(failed)} self-check{'s' * (len(failed) > 1)}"
    return f"the poses in {folder} failed {how_many}: {'; '.join(failed)} ({consequence})"


class PosesReport(StageReport):
    """poses.json: what `egotrav poses` measured and checked, and where a poses folder's files are. A recording
    mapped whole has the scale, camera and mapping entries; one mapped in chunks lists its `chunks` (each a
    poses folder of its own) and `junctions` instead. `read(folder)` remembers the folder it was read from."""

    model_config = ConfigDict(frozen=True, extra="ignore")

    recording: Recording | None = None
    chunk_seconds: float | None = None
    chunk_overlap_seconds: float | None = None
    chunks: list[dict] = []  # a recording mapped in chunks: each one's folder (a poses folder) and time span
    junctions: list[dict] = []
    gravity_spread_deg: float | None = None
    gravity_source: str = ""
    gravity_vs_ground_deg: float | None = None
    scale_source: str
    scale_m_per_unit: float | None = None
    scale_estimates_m_per_unit: dict[str, float] = {}
    path_length_m_by_source: dict[str, float] = {}
    scale_sources_consistent: bool | None = None
    camera_height_m: float
    camera_height_given_m: float | None = None
    camera_height_for_footsteps_m: float | None = None
    path_length_m: float = 0.0
    gps_path_length_m: float | None = None
    reprojection_error_px: float | None = None
    mapper: str = ""
    mapper_reason: str | None = None
    mapping_attempts: int | None = None
    matched_pairs_copied: int = 0  # from the chunk before (same keyframe bytes; verified again if its lens differs)
    keyframe_retry: dict | None = None
    keyframes_per_second: float | None = None
    registered_keyframes: int = 0
    total_keyframes: int = 0
    imu: str = ""
    camera: dict = {}
    camera_source: str | None = None
    points: int | None = None
    ground_inliers: int | None = None
    ground_candidates: int | None = None
    checks: dict[str, Check] = {}
    seconds: float = 0.0
    seconds_by_step: dict[str, float] = {}
    warning: str | None = None
    failed_checks: str | None = None
    _folder: Path | None = PrivateAttr(None)

    @field_serializer("recording")
    def _clock_only(self, recording: Recording | None):
        return None if recording is None else recording.model_dump(mode="json", exclude_defaults=True)

    @property
    def folder(self) -> Path:
        if self._folder is None:
            raise ValueError("this poses report was not read from a folder")
        return self._folder

    @property
    def trajectory(self) -> Path:
        return self.folder / "trajectory.tum"

    @property
    def calibration(self) -> Path:
        return self.folder / "camera.yaml"

    @property
    def footsteps_height(self) -> float:
        """The camera height the footsteps use: the one given when it set the scale, else the measured one."""
        given = self.camera_height_given_m
        return given if self.scale_source == "height" and given is not None else self.camera_height_m

    def chunk_results(self) -> list[PosesReport]:
        """The chunks of a folder mapped in chunks, each a poses folder of its own, in time order (none for
        one mapped whole)."""
        return [PosesReport.read(self.folder / chunk["folder"]) for chunk in self.chunks]

    def write(self, folder: str | Path) -> Path:
        return super().write(Path(folder) / REPORT)

    @classmethod
    def read(cls, folder: str | Path, what: str = "poses report") -> PosesReport:
        """The report of the poses folder `folder` (StageReport.read takes the file itself)."""
        folder = Path(folder)
        report = folder / REPORT
        if not (report.is_file() and (folder / "trajectory.tum").is_file() and (folder / "camera.yaml").is_file()):
            raise InputError(
                f"{folder} is not an `egotrav poses` folder (no poses.json, trajectory.tum and camera.yaml)"
            )
        try:
            result = cls.model_validate(json.loads(report.read_text()))
        except (json.JSONDecodeError, ValidationError, TypeError, UnicodeDecodeError):
            raise InputError(f"{report} is not a {what} egotrav can read (damaged, or from another tool)") from None
        result._folder = folder
        return result

    def summary(self) -> dict[str, str]:
        """The lines a person reads after `egotrav poses`."""
        checks = ", ".join(
            f"{name} {'ok' if c.passed else 'FAILED'}" for name, c in self.checks.items() if c.passed is not None
        )
        return {
            "registered keyframes": f"{self.registered_keyframes} of {self.total_keyframes} ({self.mapper} mapper)",
            "path length": f"{self.path_length_m:.2f} m (scale from {self.scale_source})",
            **{f"  with scale from {k}": f"{v:.2f} m" for k, v in self.path_length_m_by_source.items()},
            "camera height": f"{self.camera_height_m:.2f} m",
            "up from": self.gravity_source,
            "reprojection error": f"{self.reprojection_error_px:.2f} px",
            "checks": checks,
            "seconds": f"{self.seconds:.0f}",
        }

    def applied_to(self, given: Recording | None) -> Recording:
        """The recording a later verb reads: the frames given (this folder's own when none; for the same source,
        the clock it remembers fills what the flags left out), with this folder's trajectory and calibration."""
        remembered = self.recording
        if given is None:
            if remembered is None:
                raise InputError(f"{self.folder} does not say which recording it was made from: give the recording")
            base = remembered
        elif remembered is not None and given.same_source(remembered):
            clock = ("times", "fps", "image_topic", "imu_topic")
            base = given.model_copy(update={k: getattr(remembered, k) for k in clock if getattr(given, k) is None})
        else:
            if remembered is not None and remembered.path.exists():
                _require_same_clock(given, remembered, self.folder)
            base = given
        points = self.folder / "points.ply"
        return base.model_copy(
            update={
                "trajectory": self.trajectory,
                "trajectory_format": "tum",
                "calibration": self.calibration,
                "calibration_format": "orbslam3",
                "points": base.points or (points if points.is_file() else None),
            }
        )

    def require_passed(self, accept_failed: bool) -> None:
        """One sentence when a check failed and the user did not accept that."""
        sentence = failed_sentence(self.checks, self.folder, "pass --accept-failed-checks to use them anyway")
        if sentence is not None and not accept_failed:
            raise InputError(sentence)


def _require_same_clock(given: Recording, remembered: Recording, folder: Path) -> None:
    """Other frames than those the poses were made from (an image folder extracted from the same video, a
    re-encoded copy) are fine when they keep the same clock; frames on another clock would be matched to the
    wrong poses by their timestamps, so they are one sentence."""
    ours, theirs = given.frames().timestamps(), remembered.frames().timestamps()
    spacing = float(np.median(np.diff(theirs))) if len(theirs) > 1 else 1.0
    if len(ours) != len(theirs) or np.abs(np.asarray(ours) - np.asarray(theirs)).max() > spacing / 2:
        raise InputError(
            f"{folder} was made from {remembered.path} ({len(theirs)} frames), and {given.path} "
            f"({len(ours)} frames) does not keep its clock, so its frames would meet the wrong poses: "
            "give that recording (or leave RECORDING out)"
        )
