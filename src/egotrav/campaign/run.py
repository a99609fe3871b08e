"""Each recording of a campaign through its stages: poses, then annotation, in this process or on Ray.

A stage's outcome is recorded in DIR/campaign.json (written whole after every stage) with a fingerprint of
what it was run with, so the same command after a kill at any moment redoes nothing that finished: a
recorded stage with the same fingerprint is kept, an interrupted poses run resumes its finished chunks and an
interrupted annotation resumes its dataset (the stages' own resume). A stage whose settings changed starts
over. A bad recording (one sentence from its stage) or failed self-checks leave that recording out, with its
reason, and the campaign goes on with the others; a recording is `labelled` only once its annotation
finished, so a killed campaign's folder never offers an unfinished dataset to training.

With `backend` "ray" one driver (this process) sends every recording's poses as a Ray task of one CPU (a long
recording's chunks become tasks of their own) and annotates each recording, on Ray actors, as soon as its
poses are done; both stages are the same functions as locally, so the labels are the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import sys
import time
from pathlib import Path

from egotrav.campaign import stages
from egotrav.campaign.plan import Planned, read_plan
from egotrav.campaign.report import Book, CampaignReport
from egotrav.config import load_profile
from egotrav.errors import Failed, InputError
from egotrav.io.lock import claimed
from egotrav.processes import in_own_process

BACKENDS = ("local", "ray")
#: The plan keys that change a recording's poses (with the profile's poses section); the others change its labels.
POSES_KEYS = (
    "times",
    "fps",
    "image_topic",
    "imu_topic",
    "calib",
    "calib_format",
    "camera",
    "height",
    "scale",
    "keyframes_per_second",
    "mapper",
)
#: Tests set this to NAME:STAGE (killed when the stage returns, before it is recorded) or NAME:STAGE:recorded
#: (killed right after it is recorded), to check that a kill -9 there loses and duplicates nothing; or to
#: NAME:poses:process (the process making the poses killed as it starts).
KILL_POINT = "EGOTRAV_CAMPAIGN_KILL"


def run_campaign(plan: Path, out: Path, backend: str = "local", ray_address: str | None = None) -> CampaignReport:
    """Every recording of `plan` into `out` (poses/NAME/, datasets/NAME/, campaign.json, report.html); returns
    campaign.json's content. Bad plans are one sentence before anything is written."""
    if backend not in BACKENDS:
        raise InputError(f"--backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
    if ray_address is not None and backend != "ray":
        raise InputError("--ray-address is the cluster of --backend ray: give --backend ray too")
    planned = read_plan(plan)
    for item in planned:  # a profile that does not exist is the plan's mistake, told before any work
        stages.section(item.settings.profile, "poses")
    out = Path(out)
    with claimed(out, "this campaign", keep_written=True):
        book = Book(out, planned)
        book.write()
        if backend == "local":
            for item in planned:
                job = _poses_job(book, item)
                if job is not None:
                    _poses_done(book, item, job, _poses_apart(item, out))
                _annotate(book, item, "local")
        else:
            _on_ray(book, planned, ray_address)
        book.finish()
    return CampaignReport.from_json(book.document(), "campaign record")


def _on_ray(book: Book, planned: list[Planned], address: str | None) -> None:
    """Poses of every recording as Ray tasks at once; each recording's annotation (on Ray actors, from this
    driver) as soon as its poses are done, while the other poses go on."""
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_calls=1)(_poses)  # a fresh worker per recording: see _poses_apart
        pending, ready = {}, []
        for item in planned:
            job = _poses_job(book, item)
            if job is None:
                ready.append(item)
            else:
                pending[task.remote(item, book.out, "ray", address)] = (item, job)
        for item in ready:
            _annotate(book, item, "ray")
        while pending:
            waited = time.perf_counter()
            (finished,), _ = ray.wait(list(pending), num_returns=1)
            book.stage_seconds += time.perf_counter() - waited  # the driver waiting on stages is not egotrav's time
            item, job = pending.pop(finished)
            try:
                outcome = ray.get(finished)
            except ray.exceptions.RayError as error:  # a lost worker: tried again by the next run
                outcome = {"seconds": 0.0, "error": f"Ray: {error}", "final": False}
            _poses_done(book, item, job, outcome, in_driver=False)
            _annotate(book, item, "ray")
    finally:
        if started_here:
            ray.shutdown()


def _poses_job(book: Book, item: Planned) -> str | None:
    """The fingerprint of the poses to make for `item`, recorded as started; None when they are done."""
    fingerprint = _fingerprint(item, POSES_KEYS, "poses")
    state = book.stage(item.name, "poses")
    folder = book.out / "poses" / item.name
    if state.get("fingerprint") == fingerprint and state.get("finished"):
        return None
    if state.get("fingerprint") not in (None, fingerprint):
        shutil.rmtree(folder, ignore_errors=True)  # made with other settings: its chunks are not these
    book.start(item.name, "poses", fingerprint)
    return fingerprint


def _poses(item: Planned, out: Path, backend: str, address: str | None) -> dict:
    """One recording's duration and poses, as an outcome (never an exception, so a Ray task returns it too):
    {"seconds", "duration_s", "report"} or {"seconds", "error", "final"} (final: bad input that the same
    settings would meet again, so it is not retried)."""
    started = time.perf_counter()
    _kill_point(item.name, "poses:process")
    try:
        length = stages.duration(item.path, item.settings)
        report = stages.poses(item.path, item.settings, out / "poses" / item.name, backend, address)
    except (InputError, Failed) as error:
        return {"seconds": time.perf_counter() - started, "error": str(error), "final": True}
    except Exception as error:  # noqa: BLE001 - one recording's failure never stops the others
        return {"seconds": time.perf_counter() - started, "error": f"{type(error).__name__}: {error}", "final": False}
    return {"seconds": time.perf_counter() - started, "duration_s": length, "report": report}


def _poses_apart(item: Planned, out: Path) -> dict:
    """_poses in a process of its own (see egotrav.processes): COLMAP keeps memory a process gave it, so a
    campaign of many recordings would otherwise grow with each one. A process that dies (out of memory,
    killed) is an outcome like any other failure, tried again by the next run."""
    started = time.perf_counter()
    try:
        return in_own_process(f"making {item.name}'s poses", _poses, item, out, "local", None)
    except InputError as error:
        return {"seconds": time.perf_counter() - started, "error": str(error), "final": False}


def _poses_done(book: Book, item: Planned, fingerprint: str, outcome: dict, in_driver: bool = True) -> None:
    _kill_point(item.name, "poses")
    book.record_poses(item.name, fingerprint, outcome, in_driver)
    _kill_point(item.name, "poses:recorded")


def _annotate(book: Book, item: Planned, backend: str) -> None:
    """One recording's labels, unless its poses failed (a bad recording, or self-checks not accepted) or its
    labels are already done with the same settings; an interrupted dataset is resumed."""
    poses = book.stage(item.name, "poses")
    if not poses.get("finished") or poses.get("error"):
        return
    failed = poses.get("failed_checks")
    if failed and not item.settings.accept_failed_checks:
        return
    fingerprint = _fingerprint(item, (), poses["fingerprint"])
    state = book.stage(item.name, "annotate")
    if state.get("fingerprint") == fingerprint and state.get("finished"):
        return
    fresh = state.get("fingerprint") not in (None, fingerprint)  # other settings or other poses: start over
    book.start(item.name, "annotate", fingerprint)
    started = time.perf_counter()
    outcome: dict[str, object]
    try:
        summary = stages.annotate(
            item.name,
            item.settings,
            book.out / "poses" / item.name,
            book.out / "datasets" / item.name,
            backend,
            fresh=fresh,
        )
        outcome = {"summary": summary}
    except (InputError, Failed) as error:
        outcome = {"error": str(error), "final": True}
    except Exception as error:  # noqa: BLE001 - one recording's failure never stops the others
        outcome = {"error": f"{type(error).__name__}: {error}", "final": False}
    outcome["seconds"] = time.perf_counter() - started
    _kill_point(item.name, "annotate")
    book.record_annotate(item.name, fingerprint, outcome)
    _kill_point(item.name, "annotate:recorded")


def _fingerprint(item: Planned, keys: tuple[str, ...], base: str) -> str:
    """What a stage's result depends on: the recording's file (size and time) and the settings in `keys`
    (all of them when empty) with the profile's sections, on top of `base` (the stage before's fingerprint)."""
    settings = item.settings.model_dump(mode="json")
    chosen = {k: settings[k] for k in keys} if keys else settings
    profile = load_profile(item.settings.profile).model_dump(mode="json")
    profile = {"poses": profile["poses"]} if keys else profile
    text = json.dumps({"base": base, "file": _stamp(item.path), "settings": chosen, "profile": profile}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _stamp(path: Path) -> list:
    """Size and modification time of a recording (of each file at a folder's top level)."""
    if not path.exists():
        return []
    files = sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path]
    return [[p.name, p.stat().st_size, p.stat().st_mtime_ns] for p in files]


def _kill_point(name: str, stage: str) -> None:
    if os.environ.get(KILL_POINT) == f"{name}:{stage}":
        sys.stderr.flush()
        os.kill(os.getpid(), signal.SIGKILL)
