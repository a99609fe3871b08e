"""A campaign's record, DIR/campaign.json, and its page, DIR/report.html (and report.md), rewritten whole after
every stage, with a progress line on stderr per recording and overall.

campaign.json: {"recordings": [{"name", "path", "status": "labelled" | "left out", "reason", "poses":
"poses/NAME", "dataset": "datasets/NAME", "duration_s", "keyframes", "registered_fraction", "checks",
"failed_checks", "labels_written", "labels_skipped", "confidence_histogram", "seconds", "stages"}], "totals"}.
`stages` holds each stage's outcome and the fingerprint of what it was run with, which is how a rerun knows
what is done; `train` reads `status` and `dataset`.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from pathlib import Path
from typing import Literal

import numpy as np

from egotrav.campaign.plan import Planned
from egotrav.files import read_json, write_json
from egotrav.io.dataset import read_lines
from egotrav.page import write_report
from egotrav.results import StageReport

RECORD = "campaign.json"
#: The confidence histogram's bins: tenths of [0, 1].
CONFIDENCE_BINS = np.linspace(0.0, 1.0, 11)
NOT_DONE = "not labelled yet: the campaign stopped before it (run the same command again)"


class RecordingOutcome(StageReport):
    """One recording of campaign.json: where its outputs are, what its stages gave (a figure is absent until
    its stage has run), and `stages`, the record a rerun reads to know what is done."""

    name: str
    path: str
    status: Literal["labelled", "left out"]
    reason: str | None
    poses: str
    dataset: str
    settings: dict
    duration_s: float | None = None
    keyframes: int | None = None
    registered_fraction: float | None = None
    path_length_m: float | None = None
    scale_source: str | None = None
    checks: dict[str, bool | None] | None = None
    failed_checks: str | None = None
    labels_written: int | None = None
    labels_skipped: dict[str, int] = {}
    confidence_histogram: dict | None = None
    seconds: dict[str, float] = {}
    stages: dict[str, dict]


class ThisRun(StageReport):
    """This invocation's wall time, the part of it spent in (or waiting for) the stages, and the rest:
    egotrav's own overhead."""

    wall_s: float
    stages_s: float
    egotrav_s: float


class CampaignTotals(StageReport):
    recordings: int
    labelled: int
    left_out: int
    duration_s: float
    labelled_duration_s: float
    keyframes: int
    labels_written: int
    labels_skipped: dict[str, int]
    seconds_by_stage: dict[str, float]
    this_run: ThisRun


class CampaignReport(StageReport):
    """campaign.json, as `run_campaign` returns it."""

    recordings: list[RecordingOutcome]
    totals: CampaignTotals

    def left_out_sentence(self) -> str | None:
        """The recordings left out of the training set, each with its reason, in one sentence (None: none)."""
        left_out = [r for r in self.recordings if r.status != "labelled"]
        if not left_out:
            return None
        return f"{len(left_out)} of {len(self.recordings)} recordings left out of the training set: " + "; ".join(
            f"{r.name} ({r.reason})" for r in left_out
        )


class Book:
    """The campaign's record: what each recording's stages gave, written out after every change."""

    def __init__(self, out: Path, planned: list[Planned]):
        self.out, self.planned = Path(out), planned
        self.started = time.perf_counter()
        self.stage_seconds = 0.0  # time in (or waiting for) the stages: the rest of the wall time is egotrav's own
        earlier = read_json(self.out / RECORD, "campaign record") if (self.out / RECORD).is_file() else {}
        before = {r["name"]: r for r in earlier.get("recordings", []) if isinstance(r, dict) and "name" in r}
        self.entries = {}
        for item in planned:
            old = before.get(item.name, {})
            same = old.get("path") == str(item.path)
            self.entries[item.name] = {
                "name": item.name,
                "path": str(item.path),
                "status": "left out",
                "reason": NOT_DONE,
                "poses": f"poses/{item.name}",
                "dataset": f"datasets/{item.name}",
                "settings": item.settings.model_dump(mode="json", exclude_defaults=True),
                **({key: old[key] for key in FIGURES if key in old} if same else {}),
                "stages": old.get("stages", {}) if same else {},
            }

    def stage(self, name: str, stage: str) -> dict:
        return self.entries[name]["stages"].get(stage, {})

    def start(self, name: str, stage: str, fingerprint: str) -> None:
        entry = self.entries[name]
        entry["stages"][stage] = {"fingerprint": fingerprint, "finished": False}
        for key in STAGE_FIGURES[stage]:  # an earlier run's figures no longer hold
            entry.pop(key, None)
        entry.get("seconds", {}).pop(stage, None)
        self.say(f"{name}: {stage}")
        self.write()

    def record_poses(self, name: str, fingerprint: str, outcome: dict, in_driver: bool = True) -> None:
        """`in_driver`: the poses ran in this process (not in a Ray task), so their time is not egotrav's own."""
        entry, report = self.entries[name], outcome.get("report")
        state = _state(fingerprint, outcome)
        if report is not None:
            state["failed_checks"] = report.failed_checks
            entry.update(
                {
                    "duration_s": round(outcome["duration_s"], 3),
                    "keyframes": report.total_keyframes,
                    "registered_fraction": round(report.registered_keyframes / max(1, report.total_keyframes), 4),
                    "path_length_m": round(report.path_length_m, 3),
                    "scale_source": report.scale_source,
                    "checks": {name: check.passed for name, check in report.checks.items()},
                    "failed_checks": report.failed_checks,
                }
            )
        entry["stages"]["poses"] = state
        entry.setdefault("seconds", {})["poses"] = round(outcome["seconds"], 2)
        self.stage_seconds += outcome["seconds"] if in_driver else 0.0
        self.say(
            f"{name}: poses "
            + (
                f"left out: {state['error']}"
                if state["error"]
                else f"done in {outcome['seconds']:.0f} s, {entry['keyframes']} keyframes, "
                f"{entry['registered_fraction']:.0%} registered"
            )
        )
        self.write()

    def record_annotate(self, name: str, fingerprint: str, outcome: dict) -> None:
        entry = self.entries[name]
        entry["stages"]["annotate"] = state = _state(fingerprint, outcome)
        entry.setdefault("seconds", {})["annotate"] = round(outcome["seconds"], 2)
        self.stage_seconds += outcome["seconds"]
        entry.update(dataset_figures(self.out / entry["dataset"]))
        self.say(
            f"{name}: annotate "
            + (
                f"left out: {state['error']}"
                if state["error"]
                else f"done in {outcome['seconds']:.0f} s, {entry['labels_written']} labels"
            )
        )
        self.write()

    def say(self, text: str) -> None:
        done = sum(self._status(e)[0] != "running" for e in self.entries.values())
        print(f"egotrav campaign [{done}/{len(self.entries)}] {text}", file=sys.stderr, flush=True)

    def _status(self, entry: dict) -> tuple[str, str | None]:
        """labelled, left out (with the reason) or running (a stage to do or under way)."""
        poses, annotate = entry["stages"].get("poses", {}), entry["stages"].get("annotate", {})
        accepted = entry["settings"].get("accept_failed_checks", False)
        if poses.get("error") and poses.get("finished"):
            return "left out", poses["error"]
        if poses.get("finished") and poses.get("failed_checks") and not accepted:
            return "left out", poses["failed_checks"]
        if annotate.get("finished"):
            return ("left out", annotate["error"]) if annotate.get("error") else ("labelled", None)
        return "running", None

    def document(self) -> dict:
        recordings = []
        for entry in self.entries.values():
            status, reason = self._status(entry)
            recordings.append(
                {
                    **entry,
                    "status": "left out" if status == "running" else status,
                    "reason": NOT_DONE if status == "running" else reason,
                }
            )
        return {
            "recordings": recordings,
            "totals": totals(recordings, time.perf_counter() - self.started, self.stage_seconds),
        }

    def write(self) -> None:
        document = self.document()
        write_json(self.out / RECORD, document)
        write_report(page_blocks(document), self.out, f"egotrav campaign {self.out.name}")

    def finish(self) -> None:
        """The last write, and one line per recording left out."""
        self.write()
        document = self.document()
        total = document["totals"]
        self.say(
            f"{total['labelled']} labelled, {total['left_out']} left out, {total['labels_written']} labels; "
            f"{self.out / 'report.html'}"
        )


#: The figures each stage gives.
STAGE_FIGURES = {
    "poses": (
        "duration_s",
        "keyframes",
        "registered_fraction",
        "path_length_m",
        "scale_source",
        "checks",
        "failed_checks",
    ),
    "annotate": ("labels_written", "labels_skipped", "confidence_histogram"),
}
#: Per-recording figures kept from an earlier run of the same campaign when a stage is not run again.
FIGURES = (*STAGE_FIGURES["poses"], *STAGE_FIGURES["annotate"], "seconds")


def _state(fingerprint: str, outcome: dict) -> dict:
    """A stage's record: finished unless it failed in a way the same settings might not meet again."""
    error = outcome.get("error")
    return {"fingerprint": fingerprint, "finished": error is None or outcome.get("final", False), "error": error}


def dataset_figures(folder: Path) -> dict:
    """Labels written and skipped (by reason) and the histogram of the written labels' confidence."""
    records, skipped = read_lines(folder / "manifest.jsonl"), read_lines(folder / "skips.jsonl")
    scores = [r["confidence"] for r in records if r.get("confidence") is not None]
    counts, _ = np.histogram(scores, CONFIDENCE_BINS)
    return {
        "labels_written": len(records),
        "labels_skipped": dict(Counter(r.get("reason") for r in skipped)),
        "confidence_histogram": {
            "bins": CONFIDENCE_BINS.round(2).tolist(),
            "counts": counts.tolist(),
            "without_confidence": len(records) - len(scores),
        },
    }


def totals(recordings: list[dict], wall_s: float, stage_s: float) -> dict:
    labelled = [r for r in recordings if r["status"] == "labelled"]
    seconds: Counter = Counter()
    skipped: Counter = Counter()
    for r in recordings:
        seconds.update(r.get("seconds", {}))
        skipped.update(r.get("labels_skipped", {}))
    return {
        "recordings": len(recordings),
        "labelled": len(labelled),
        "left_out": len(recordings) - len(labelled),
        "duration_s": round(sum(r.get("duration_s", 0.0) for r in recordings), 3),
        "labelled_duration_s": round(sum(r.get("duration_s", 0.0) for r in labelled), 3),
        "keyframes": sum(r.get("keyframes", 0) for r in recordings),
        "labels_written": sum(r.get("labels_written", 0) for r in labelled),
        "labels_skipped": dict(skipped),
        "seconds_by_stage": {k: round(v, 2) for k, v in seconds.items()},
        "this_run": {
            "wall_s": round(wall_s, 2),
            "stages_s": round(stage_s, 2),
            "egotrav_s": round(wall_s - stage_s, 2),
        },
    }


def _sparkline(histogram: dict | None) -> str:
    if not histogram or not sum(histogram["counts"]):
        return "-"
    peak = max(histogram["counts"])
    return "".join(" ▁▂▃▄▅▆▇█"[round(8 * count / peak)] for count in histogram["counts"])


def page_blocks(document: dict) -> list[tuple]:
    """report.html's blocks (egotrav.page): totals, one table row per recording, then the reasons."""
    total = document["totals"]
    rows = [_table_row(r) for r in document["recordings"]]
    blocks = [
        ("h1", "Campaign"),
        (
            "p",
            f"{total['recordings']} recordings ({total['duration_s']:.0f} s of video): {total['labelled']} "
            f"labelled, {total['left_out']} left out of the training set; {total['keyframes']} keyframes, "
            f"{total['labels_written']} labels written. Seconds by stage: "
            + (", ".join(f"{k} {v:.0f}" for k, v in total["seconds_by_stage"].items()) or "none")
            + ".",
        ),
        (
            "table",
            [
                "recording",
                "status",
                "duration",
                "keyframes",
                "registered",
                "checks",
                "labels",
                "skipped",
                "confidence 0-1",
                "poses s",
                "annotate s",
            ],
            rows,
        ),
    ]
    left_out = [r for r in document["recordings"] if r["status"] == "left out"]
    if left_out:
        blocks += [("h2", "Left out"), ("table", ["recording", "reason"], [[r["name"], r["reason"]] for r in left_out])]
    blocks.append(
        (
            "p",
            "Each recording's poses are in `poses/NAME/`, its labels in `datasets/NAME/`; "
            "`campaign.json` holds every figure of this page.",
        )
    )
    return blocks


def _table_row(r: dict) -> list[str]:
    """One recording's row of report.html's table."""
    checks = r.get("checks")
    failed = [name for name, passed in (checks or {}).items() if passed is False]
    seconds = r.get("seconds", {})
    return [
        r["name"],
        r["status"],
        _figure(r.get("duration_s"), "{:.1f} s"),
        _figure(r.get("keyframes")),
        _figure(r.get("registered_fraction"), "{:.0%}"),
        "-" if checks is None else ("failed: " + ", ".join(failed) if failed else "passed"),
        _figure(r.get("labels_written")),
        ", ".join(f"{n} {reason}" for reason, n in r.get("labels_skipped", {}).items()) or "-",
        _sparkline(r.get("confidence_histogram")),
        _figure(seconds.get("poses"), "{:.0f}"),
        _figure(seconds.get("annotate"), "{:.0f}"),
    ]


def _figure(value, form: str = "{}") -> str:
    return "-" if value is None else form.format(value)
