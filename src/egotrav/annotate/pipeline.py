"""`egotrav annotate`: footsteps -> prompts -> mask -> label for the selected frames, into a dataset folder.

A Labeller holds the models and turns frames into sample files; the driver owns the manifest. Locally one
Labeller runs in-process; with `--backend ray` each worker is a Ray actor with its own model copy (GPUs
assigned by Ray), labelling contiguous chunks of frames, and the driver records the chunks in frame order,
so both backends write the same dataset. Resumable: the dataset writer knows which samples are done
(written or skipped with a reason), so the same command started again after a kill finishes the rest.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import re
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from egotrav.annotate import confidence, scene
from egotrav.annotate.footsteps import PoseChunks, Posed, footsteps_in_frame, for_poses, pose_chunks
from egotrav.annotate.prompt import extended_track, filter_proposals, load_segmenter, walked_corridor
from egotrav.annotate.refine import apply_rule
from egotrav.annotate.semantic import load_semantic
from egotrav.config import Profile, dump_config, require_same_settings
from egotrav.errors import InputError
from egotrav.io.dataset import SAMPLE_ID, DatasetWriter, clear_dataset, write_png, write_sample
from egotrav.io.depth import read_depth
from egotrav.io.lock import exclusive
from egotrav.io.posed import PosedRecording
from egotrav.io.recording import Recording
from egotrav.io.video import ImageFolderFrames
from egotrav.logs import Progress
from egotrav.results import StageReport

BACKENDS = ("local", "ray")
#: Profile sections that do not change labels: a dataset resumed with other values of these is still one set.
UNRELATED_SECTIONS = ("name", "poses", "train", "evaluate", "map", "plan")
#: Frames per Ray task: small enough to balance workers, large enough that decoding up to a chunk is cheap.
CHUNKS_PER_WORKER = 4


def select_frames(how: str, frame_times: np.ndarray, keyframe_times: np.ndarray) -> set[int]:
    """Frame indices to label: `keyframes` (the trajectory's own, as in the paper), `all`, `every:N`, `list:FILE`
    (a list naming a frame the recording does not have is one sentence)."""
    if how == "keyframes":
        spacing = np.median(np.diff(frame_times)) if len(frame_times) > 1 else 1.0
        nearest = np.abs(frame_times[None, :] - keyframe_times[:, None]).argmin(axis=1)
        close = np.abs(frame_times[nearest] - keyframe_times) < spacing / 2
        return set(nearest[close].tolist())
    if how == "all":
        return set(range(len(frame_times)))
    kind, _, value = how.partition(":")
    if kind == "every" and value.isdigit() and int(value) > 0:
        return set(range(0, len(frame_times), int(value)))
    if kind == "list":
        if not value:
            raise InputError("--select list:FILE needs the file's name after list:")
        path = Path(value)
        if not path.is_file():
            raise InputError(f"frame list {path} does not exist")
        try:
            listed = {int(line.split()[0]) for line in path.read_text().splitlines() if line.strip()}
        except (ValueError, UnicodeDecodeError):
            raise InputError(f"{path} must hold one frame index per line") from None
        outside = sorted(i for i in listed if not 0 <= i < len(frame_times))
        if outside:
            raise InputError(
                f"{path} names frame {outside[0]}, but the recording has frames 0 to {len(frame_times) - 1}"
            )
        if not listed:
            raise InputError(f"{path} names no frame")
        return listed
    raise InputError(f"--select must be keyframes, all, every:N or list:FILE, not {how!r}")


class Labeller:
    """Turns frames into sample files (image, label, overlay) and outcomes for the manifest; owns the models.
    Each frame's geometry (footsteps, scene points, ground) comes from one chunk of `chunks` when the poses
    were mapped in chunks, else from `track`, `camera` and `points`."""

    def __init__(
        self,
        out: Path,
        profile: Profile,
        track,
        camera,
        overlays: Path | None,
        source_name: str,
        points: np.ndarray | None = None,
        depth_files: list[Path] | None = None,
        chunks: PoseChunks | None = None,
    ):
        self.out, self.profile = Path(out), profile
        self.chunks = chunks or PoseChunks([Posed(track, camera, profile.footsteps, points)])
        self.overlays, self.source_name, self.depth_files = overlays, source_name, depth_files
        self.segmenter = load_segmenter(profile.prompt)
        self.semantic = load_semantic(profile.refine.semantic_model, profile.refine.class_map)
        self.seconds: defaultdict[str, float] = defaultdict(float)  # each step's time, for benchmarks/annotate.py

    @contextlib.contextmanager
    def _step(self, name: str):
        started = time.perf_counter()
        yield
        self.seconds[name] += time.perf_counter() - started

    def label(self, frame) -> dict:
        """One frame: {"id", "skip" (a reason, or None for a written sample), "record"}."""
        return self.label_batch([frame])[0]

    def label_batch(self, frames: list) -> list[dict]:
        """Outcomes for several frames; the prompt model sees them as one batch (one forward pass for SAM)."""
        outcomes, pending = [], []
        prompt = self.profile.prompt
        for frame in frames:
            record = {"source": self.source_name, "frame": frame.index, "timestamp": frame.timestamp}
            outcome = {"id": f"frame_{frame.index:06d}", "skip": None, "record": record}
            outcomes.append(outcome)
            if frame.image is None:
                outcome["skip"] = "decode error"
                continue
            posed = self.chunks.at(frame.timestamp)
            if posed is None:
                outcome["skip"] = "no pose"
                continue
            with self._step("footsteps"):
                steps = footsteps_in_frame(posed.track, posed.camera, frame.index, frame.timestamp, posed.config)
                shape = frame.image.shape[:2]
                hidden = self._hide(frame, steps, posed)
                if isinstance(hidden, str):
                    outcome["skip"] = hidden
                    continue
                steps, view, checked = hidden
                record.update(
                    {
                        "footsteps": np.round(steps.pixels, 2).tolist(),
                        "prompts": np.round(steps.prompts, 2).tolist(),
                        "occluded": np.round(steps.occluded, 2).tolist() if checked else None,
                        "ground_height": round(steps.ground, 4) if np.isfinite(steps.ground) else None,
                    }
                )
                track = extended_track(steps.pixels, steps.depths, posed.camera, shape, prompt.corridor_extension_m)
                corridor = walked_corridor(shape, *track, posed.camera.fx, prompt.corridor_width_m)
            if len(steps.prompts) == 0:
                outcome["skip"] = "every footstep in view is hidden" if len(steps.occluded) else "no footsteps in view"
                continue
            pending.append((frame, outcome, steps, corridor, view, posed))
        if not pending:
            return outcomes
        # One batch for the prompt model: each frame's prompts, then (for the prompt_agreement signal) each
        # leave-one-out subset of them; SAM embeds each frame once for all of its prompt sets.
        jobs = [(k, p[2].prompts) for k, p in enumerate(pending)]
        if self.profile.confidence.prompt_agreement > 0:
            jobs += [(k, subset) for k, p in enumerate(pending) for subset in confidence.prompt_subsets(p[2].prompts)]
        with self._step("prompt model"):
            proposals = self.segmenter.propose_batch(
                [pending[k][0].image for k, _ in jobs], [s for _, s in jobs], [pending[k][3] for k, _ in jobs]
            )
        subsets: list[list[np.ndarray | None]] = [[] for _ in pending]
        for (k, _), candidates in zip(jobs[len(pending) :], proposals[len(pending) :], strict=True):
            subsets[k].append(filter_proposals(candidates, self.profile.prompt))
        for (frame, outcome, steps, _, view, posed), candidates, others in zip(
            pending, proposals[: len(pending)], subsets, strict=True
        ):
            self._finish(frame, outcome, steps, view, posed, candidates, others)
        return outcomes

    def _hide(self, frame, steps, posed: Posed):
        """The footsteps less those the scene's points or the frame's depth image show something in front of:
        (steps, the points in view or None, whether any check ran), or the skip reason of a frame whose depth
        image cannot be read or is not of the frame's size (the first was checked before the run started)."""
        config, view, checked = self.profile.scene, None, False
        if posed.points is not None and np.isfinite(steps.ground):
            view = scene.points_in_view(
                posed.points,
                posed.track.interpolate([frame.timestamp])[0],
                posed.camera,
                posed.track.up,
                steps.ground,
                config,
            )
            hidden = scene.hidden_footsteps(steps.pixels, steps.depths, view, frame.image.shape[1], config)
            steps, checked = steps.without(hidden, self.profile.footsteps.prompts), True
        if self.depth_files is not None:
            try:
                depth = read_depth(self.depth_files[frame.index], config.depth_scale)
            except InputError:
                return "depth image unreadable"
            if depth.shape != frame.image.shape[:2]:
                return "depth image of another size"
            hidden = scene.hidden_by_depth(steps.pixels, steps.depths, depth, config)
            steps, checked = steps.without(hidden, self.profile.footsteps.prompts), True
        return steps, view, checked

    def _finish(
        self, frame, outcome: dict, steps, view, posed: Posed, proposals: list[np.ndarray], others: list
    ) -> None:
        """Filters, the off-ground cut, semantic refinement, the label rule, the confidence and the sample's
        files for one segmented frame (`view`: the scene's points in it, or None; `posed`: its chunk's poses;
        `others`: the masks of its prompt subsets)."""
        footsteps, prompt, record = self.profile.footsteps, self.profile.prompt, outcome["record"]
        with self._step("filters"):
            mask = filter_proposals(proposals, prompt)
            if mask is not None and view is not None and self.profile.scene.off_ground:
                off_ground = scene.off_ground_mask(view, mask.shape, self.profile.scene)
                record["off_ground_fraction"] = round(float((mask & off_ground).sum() / max(1, mask.sum())), 4)
                mask = mask & ~off_ground
                if mask.sum() <= prompt.min_area_fraction * mask.size:
                    mask = None
        if mask is None:
            outcome["skip"] = "mask below the area threshold"
            return
        with self._step("semantic model"):
            roles = self.semantic.roles(frame.image) if self.semantic is not None else None
        with self._step("rules"):
            label = apply_rule(mask, steps.pixels, roles, self.profile.refine)
            record.update(
                {"rule": label.rule, "models": {"prompt": prompt.model, "semantic": self.profile.refine.semantic_model}}
            )
            signals = self._signals(frame, steps, posed, mask, label.values, others, record["occluded"] is not None)
            score = confidence.combine(signals, self.profile.confidence)
            record.update(
                {
                    "confidence": None if score is None else round(score, 4),
                    "confidence_signals": {k: None if v is None else round(v, 4) for k, v in signals.items()},
                }
            )
        with self._step("writing"):
            write_sample(self.out, outcome["id"], frame.image, label.values)
            # The prompt mask before refinement: the labels of the paper's "without refinement" ablation.
            (self.out / "masks").mkdir(exist_ok=True)
            write_png(self.out / "masks" / f"{outcome['id']}.png", (mask > 0).astype(np.uint8) * 255)
            if self.overlays is not None:
                from egotrav.viz import draw_annotation

                self.overlays.mkdir(parents=True, exist_ok=True)
                write_png(
                    self.overlays / f"{outcome['id']}.png",
                    draw_annotation(frame.image, steps, mask, label.values, footsteps.horizon, roles),
                )

    def _signals(
        self, frame, steps, posed: Posed, mask: np.ndarray, values: np.ndarray, others: list, occlusion_checked: bool
    ) -> dict:
        """The confidence signals of one label (see egotrav.annotate.confidence); neighbour_agreement is filled
        in once every sample is written."""
        config = self.profile.confidence
        on_ground = None
        if np.isfinite(steps.ground):
            camera_pose = posed.track.interpolate([frame.timestamp])[0]
            on_ground = confidence.on_ground(values, camera_pose, posed.camera, posed.track.up, steps.ground, config)
        return {
            "prompt_agreement": confidence.mask_agreement(mask, others),
            "footstep_coverage": confidence.footstep_coverage(values, steps.pixels),
            "colour_consistency": confidence.colour_consistency(frame.image, values, steps.pixels, config),
            "footstep_visibility": confidence.visibility(len(steps.pixels), len(steps.occluded))
            if occlusion_checked
            else None,
            "on_ground": on_ground,
            "neighbour_agreement": None,
        }

    def label_frames(self, frames, wanted: set[int]):
        """Outcome lists, one per batch of `prompt.batch_size` wanted frames of an iterable of frames."""
        batch = []
        for frame in frames:
            if frame.index in wanted:
                batch.append(frame)
            if len(batch) == self.profile.prompt.batch_size or (batch and frame.index >= max(wanted)):
                yield self.label_batch(batch)
                batch = []
            if frame.index >= max(wanted):
                break
        if batch:
            yield self.label_batch(batch)

    def label_chunk(self, recording: Recording, indices: list[int]) -> list[dict]:
        """Label the given frame indices of the recording, whose frames this worker opens itself."""
        source = recording.frames(tolerant=True)
        return [outcome for batch in self.label_frames(source, set(indices)) for outcome in batch]


def _commit(writer: DatasetWriter, outcome: dict, counts: Counter, stamp: dict) -> None:
    """Record an outcome with what every record of the dataset carries (`stamp`: its recording, its scene inputs)."""
    outcome["record"].update(stamp)
    if outcome["skip"] is None:
        writer.commit(outcome["id"], outcome["record"])
    else:
        writer.skip(outcome["id"], outcome["skip"], outcome["record"])
    counts[outcome["skip"] or "written"] += 1


class AnnotateReport(StageReport):
    """What the annotate stage did: frames selected, those done by an earlier run, each outcome of this run's
    frames ("written", or a skip reason) with its count, the world's up, the backend and the seconds. Its
    JSON has the outcomes among the other keys, as the summary always had."""

    selected: int
    done_before: int
    outcomes: dict[str, int]
    up: str
    backend: str
    seconds: float

    @property
    def written(self) -> int:
        return self.outcomes.get("written", 0)

    @property
    def skipped(self) -> dict[str, int]:
        return {reason: count for reason, count in self.outcomes.items() if reason != "written"}

    def to_json(self) -> dict:
        return {
            "selected": self.selected,
            "done_before": self.done_before,
            **self.outcomes,
            "up": self.up,
            "backend": self.backend,
            "seconds": self.seconds,
        }

    @classmethod
    def from_json(cls, values: dict, what: str = "annotate summary") -> AnnotateReport:
        fixed = ("selected", "done_before", "up", "backend", "seconds")
        return super().from_json(
            {**{k: values.get(k) for k in fixed}, "outcomes": {k: v for k, v in values.items() if k not in fixed}}, what
        )


def run_annotate(
    posed: PosedRecording,
    out: Path,
    profile: Profile,
    *,
    select: str = "keyframes",
    overlays: Path | None = None,
    backend: str = "local",
    workers: int = 1,
    fresh: bool = False,
    recording_name: str | None = None,
) -> AnnotateReport:
    """Label the selected frames of the posed recording into the dataset folder `out`, resuming what a
    previous run with the same settings left; `overlays` is where pictures go.

    One writer per dataset (a lock); resuming with other settings would mix two label sets under one
    config.yaml, so it is refused unless `fresh` starts the dataset over. Every record names its recording
    (`recording_name`, else the recording's own name, e.g. GX0042 for a GoPro recording's chapters): the
    dataset's `recording` column, by which a dataset of many walks is filtered and split."""
    started = time.perf_counter()
    _check_options(backend, workers, recording_name)
    name = recording_name if recording_name is not None else posed.recording.name
    profile = profile.model_copy(update={"footsteps": for_poses(profile.footsteps, posed)})
    source = posed.source
    if isinstance(source, ImageFolderFrames):
        source.tolerant = True  # an unreadable image becomes a recorded skip, not the end of the run
    depth_files = depth_images(posed.depth, source, profile.scene.depth_scale) if posed.depth is not None else None
    chunks = pose_chunks(posed, profile.footsteps)
    chosen = select_frames(select, source.timestamps(), posed.track.timestamps)
    with exclusive(out, "this dataset"):
        if fresh:
            clear_dataset(out)
        require_same_settings(profile, Path(out) / "config.yaml", "dataset", free=UNRELATED_SECTIONS)
        labeller_args = _labeller_args(out, profile, posed, overlays, depth_files, chunks)
        # The models load (and their weights are checked) before the dataset gets a file.
        labeller = Labeller(*labeller_args) if backend == "local" else None
        writer = DatasetWriter(out)
        stamp = {"recording": name, "scene_inputs": _same_inputs(writer, out, scene_inputs(posed.recording), name)}
        dump_config(profile, Path(out) / "config.yaml")
        remaining = sorted(i for i in chosen if f"frame_{i:06d}" not in writer.done)
        if labeller is not None:
            batches = labeller.label_frames(source, set(remaining)) if remaining else ()
        else:
            batches = _ray_chunks(remaining, workers, labeller_args, posed.recording) if remaining else ()
        counts = _record(batches, writer, stamp, len(remaining))
        if profile.confidence.neighbour_agreement > 0:
            add_neighbour_agreement(writer, chunks, profile)
    _require_a_sample(remaining, counts, out)
    return AnnotateReport(
        selected=len(chosen),
        done_before=len(chosen) - len(remaining),
        outcomes=dict(counts),
        up=posed.up,
        backend=backend,
        seconds=round(time.perf_counter() - started, 2),
    )


def _labeller_args(
    out: Path, profile: Profile, posed: PosedRecording, overlays: Path | None, depth_files, chunks: PoseChunks
) -> tuple:
    """What a Labeller is made from, in this process or in each Ray actor."""
    return (
        out,
        profile,
        posed.track,
        posed.camera,
        overlays,
        str(posed.recording.path),
        posed.points,
        depth_files,
        chunks,
    )


def _require_a_sample(remaining: list[int], counts: Counter, out: Path) -> None:
    """A run that had frames to label and wrote none of them is one sentence, with the skips' reasons."""
    if remaining and counts["written"] == 0:
        reasons = ", ".join(f"{count} {reason}" for reason, count in counts.items())
        raise InputError(
            f"none of the {len(remaining)} frames to label became a sample ({reasons}; each is in "
            f"{Path(out) / 'skips.jsonl'})"
        )


def _check_options(backend: str, workers: int, recording_name: str | None) -> None:
    if backend not in BACKENDS:
        raise InputError(f"the backend must be one of {', '.join(BACKENDS)}, not {backend!r}", "backend")
    if workers < 1:
        raise InputError(f"the workers must be at least 1, not {workers}", "workers")
    if recording_name is not None and not SAMPLE_ID.fullmatch(recording_name):
        raise InputError(
            f"a recording name must be a plain name (letters, digits, _ . -), not {recording_name!r}", "recording_name"
        )


def _same_inputs(writer: DatasetWriter, out: Path, inputs: dict, name: str) -> dict:
    """`inputs`, after refusing a dataset labelled with other scene inputs or of another recording: what the
    hidden-footstep checks saw is part of every label, so a dataset keeps one answer, and one recording."""
    earlier = {json.dumps(r.get("scene_inputs"), sort_keys=True) for r in writer.records + writer.skipped}
    if earlier - {json.dumps(inputs, sort_keys=True)}:
        raise InputError(
            f"{out} was labelled with other points or depth images (manifest scene_inputs) than "
            "these: resuming would mix two in one dataset; pass --fresh to start over, or use "
            "another folder"
        )
    others = {r["recording"] for r in writer.records + writer.skipped if r.get("recording") is not None} - {name}
    if others:
        raise InputError(
            f"{out} holds labels of the recording {sorted(others)[0]}, not {name}: resuming would "
            "mix two recordings in one dataset; pass --fresh to start over, or use another folder"
        )
    return inputs


def _record(batches, writer: DatasetWriter, stamp: dict, total: int) -> Counter:
    """Commit every outcome of the batches to the dataset, with progress; the count of each outcome."""
    counts: Counter = Counter()
    with Progress("annotate") as progress:
        progress.phase("frames", total)
        for outcomes in batches:
            for outcome in outcomes:
                _commit(writer, outcome, counts, stamp)
            progress.advance(len(outcomes))
    return counts


def depth_images(folder: Path, source, depth_scale: float) -> list[Path]:
    """The depth image of each frame, or one sentence: by name for an image folder whose images have the same
    names, else in natural order (2.png before 10.png), one per frame; the first image's size is checked now,
    the others as they are read."""
    if not Path(folder).is_dir():
        raise InputError(f"--depth {folder} is not a folder of depth images")
    files = sorted(
        (p for p in Path(folder).iterdir() if p.suffix.lower() in (".png", ".tif", ".tiff", ".npy")),
        key=lambda p: [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", p.stem)],
    )
    frames = len(source.timestamps())
    if len(files) != frames:
        raise InputError(
            f"--depth {folder} holds {len(files)} depth images for {frames} frames: it needs one per "
            "frame, in the frames' order"
        )
    by_name = {p.stem: p for p in files}
    if isinstance(source, ImageFolderFrames) and set(by_name) == {p.stem for p in source.files}:
        files = [by_name[p.stem] for p in source.files]
    height, width = read_depth(files[0], depth_scale).shape
    if (width, height) != (source.width, source.height):
        raise InputError(
            f"{files[0]} is {width}x{height}, but the frames are {source.width}x{source.height}: the "
            "depth must be aligned to them"
        )
    return files


def scene_inputs(recording: Recording) -> dict:
    """What the hidden-footstep checks read, by content (a file replaced under the same name is another input)."""
    points, folder = recording.points, recording.depth
    depth = sorted(Path(folder).iterdir()) if folder is not None else None
    return {
        "points": None
        if points is None
        else {"path": str(Path(points).resolve()), "sha256": hashlib.sha256(Path(points).read_bytes()).hexdigest()},
        "depth": None
        if folder is None or depth is None
        else {
            "path": str(Path(folder).resolve()),
            "files": len(depth),
            "bytes": sum(p.stat().st_size for p in depth if p.is_file()),
        },
    }


def add_neighbour_agreement(writer: DatasetWriter, chunks: PoseChunks, profile: Profile) -> None:
    """Fill in every sample's neighbour_agreement signal, and its confidence again, now that its neighbours'
    labels exist (all of them: a resumed run may have added neighbours). The manifest is rewritten whole.
    A sample is compared in the frame of the chunk its footsteps came from, with the samples that chunk covers."""
    from egotrav.io.dataset import read_label

    records = [r for r in writer.records if r.get("ground_height") is not None and "confidence_signals" in r]
    # Samples are visited in time order, so a small cache reads each label once.
    read = functools.lru_cache(maxsize=4 * profile.confidence.neighbour_count + 4)(
        lambda sample_id: read_label(writer.root / "labels" / f"{sample_id}.png")
    )
    labels = {r["id"]: functools.partial(read, r["id"]) for r in records}
    scores = {}
    for chunk in chunks.chunks:
        covered = [r for r in records if chunk.track.covers(r["timestamp"])]
        found = confidence.neighbour_agreements(covered, labels, chunk.track, chunk.camera, profile.confidence)
        scores.update({r["id"]: found[r["id"]] for r in covered if chunks.at(r["timestamp"]) is chunk})
    for record in records:
        signals = {**record["confidence_signals"], "neighbour_agreement": scores[record["id"]]}
        score = confidence.combine(signals, profile.confidence)
        record["confidence_signals"] = {k: None if v is None else round(v, 4) for k, v in signals.items()}
        record["confidence"] = None if score is None else round(score, 4)
    writer.rewrite()


def _ray_chunks(indices: list[int], workers: int, labeller_args: tuple, recording: Recording):
    """Outcomes of contiguous chunks of frames labelled by Ray actors, yielded in frame order."""
    import ray
    import torch

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(include_dashboard=False, log_to_driver=False)
    try:
        # A share of a GPU each, so that more workers than GPUs still start (they share the GPUs' memory).
        gpus = min(1.0, torch.cuda.device_count() / workers) if torch.cuda.is_available() else 0
        actors = [ray.remote(num_gpus=gpus)(Labeller).remote(*labeller_args) for _ in range(workers)]
        chunks = np.array_split(np.array(indices), min(len(indices), workers * CHUNKS_PER_WORKER))
        pending = [actors[i % workers].label_chunk.remote(recording, chunk.tolist()) for i, chunk in enumerate(chunks)]
        for result in pending:
            try:
                yield ray.get(result)
            except ray.exceptions.RayTaskError as error:  # a worker's bad input is still one sentence
                if isinstance(error.cause, InputError):
                    raise InputError(str(error.cause)) from None
                raise
    finally:
        if started_here:
            ray.shutdown()
