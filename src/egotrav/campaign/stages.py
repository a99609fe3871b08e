"""The two stages a campaign runs per recording, through the stages' own entry points: the one place that
knows their names and arguments (so a renamed entry point is adapted here alone)."""

from __future__ import annotations

from pathlib import Path

from egotrav.annotate.pipeline import AnnotateReport, run_annotate
from egotrav.campaign.plan import Settings
from egotrav.config import load_profile, with_values
from egotrav.io.posed import PosedRecording
from egotrav.io.poses_report import PosesReport
from egotrav.io.recording import Recording
from egotrav.poses.pipeline import run_poses


def duration(path: Path, settings: Settings) -> float:
    """The recording's length in seconds (first to last frame), from its clock alone."""
    times = recording(path, settings).frames().timestamps()
    return float(times[-1] - times[0]) if len(times) else 0.0


def recording(path: Path, settings: Settings) -> Recording:
    return Recording(
        path=path,
        times=settings.times,
        fps=settings.fps,
        image_topic=settings.image_topic,
        imu_topic=settings.imu_topic,
    )


def poses(
    path: Path, settings: Settings, out: Path, backend: str = "local", ray_address: str | None = None
) -> PosesReport:
    """`egotrav poses` of one recording into `out` (its finished chunks are not mapped again); the report."""
    config = section(
        settings.profile, "poses", keyframes_per_second=settings.keyframes_per_second, mapper=settings.mapper
    )
    return run_poses(
        recording(path, settings),
        out,
        config,
        calib=settings.calib,
        calib_format=settings.calib_format,
        camera_index=settings.camera,
        height=settings.height,
        scale=settings.scale,
        backend=backend,
        ray_address=ray_address,
    )


def annotate(
    name: str, settings: Settings, poses_folder: Path, out: Path, backend: str = "local", fresh: bool = False
) -> AnnotateReport:
    """`egotrav annotate --poses poses_folder --out out` (resuming what a killed run left unless `fresh`)."""
    posed = PosedRecording.open(poses=poses_folder, accept_failed_checks=settings.accept_failed_checks)
    profile = load_profile(settings.profile)
    profile = profile.model_copy(
        update={
            "prompt": section(settings.profile, "prompt", model=settings.prompt_model),
            "refine": section(
                settings.profile, "refine", semantic_model=settings.semantic_model, class_map=settings.class_map
            ),
        }
    )
    return run_annotate(
        posed,
        out,
        profile,
        select=settings.select,
        overlays=out / "overlays" if settings.overlays else None,
        backend=backend,
        fresh=fresh,
        recording_name=name,
    )  # metadata.jsonl's `recording` column: the campaign's name for it


def section(profile: str, stage: str, **given):
    """A stage's config from the profile, with the plan's values that are set (not None) in its place."""
    return with_values(getattr(load_profile(profile), stage), **given)
