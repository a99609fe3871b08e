"""`egotrav benchmark`: the paper's comparison table (Table I) on one annotated dataset and one human-labelled set
(not to be confused with benchmarks/, the scripts that measure egotrav's own speed).

Every row is trained or run by egotrav itself and scored by `evaluate` on the same labels; its time is the
median of repeated forward passes on one frame of the configured size, on the machine it runs on. Rows
that want pretrained weights take them from the config; offline, without them, a row runs from scratch
or with random weights and its note says so, so no number in the table pretends to be what it is not.

Each row's result is written to rows/<row>/result.json as soon as it is done, with a fingerprint of the
settings; a rerun with the same settings skips the rows already done (`--fresh` reruns them), so a killed
benchmark resumes where it stopped, and a changed config never reuses a stale row.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from egotrav.config import BENCHMARK_ROWS, BenchmarkConfig, dump_config, read_yaml, require_same_settings
from egotrav.errors import InputError
from egotrav.evaluate.report import labelled_pairs, run_evaluate
from egotrav.files import write_text
from egotrav.io.dataset import DatasetReader, DatasetWriter, write_sample
from egotrav.io.lock import exclusive
from egotrav.results import StageReport

#: --quick: optimiser steps per trained row (and for the autoencoder), training size and timing repeats
#: (CI-sized). Steps, not seconds, so every machine trains the same rows.
QUICK_TRAIN = {"steps": 8, "time_budget_s": None, "image_size": 96, "epochs": 1000, "batch_size": 8, "lr": 1e-3}
QUICK_REPEATS = 2


@dataclass(frozen=True)
class Row:
    """One line of Table I: how the model is made and what labels it learns from."""

    name: str
    method: str  # the method as the paper's table names it
    kind: str  # train | autoencoder | heuristic
    labels: str = "area"  # area (the dataset's labels) | points (footstep discs) | masks (before refinement)
    changes: dict = field(default_factory=dict)  # TrainConfig fields this row sets


ROWS = {
    row.name: row
    for row in (
        Row("ours", "[Segformer + 1x1 conv] + Area labels", "train"),
        Row("point_labels", "[Segformer + 1x1 conv] + Point labels", "train", labels="points"),
        Row("autoencoder", "Autoencoder", "autoencoder"),
        Row("segformer_heuristic", "Segformer + Heuristic", "heuristic"),
        Row("mask2former_heuristic", "Mask2Former + Heuristic", "heuristic"),
        Row("no_refinement", "[Segformer + 1x1 conv] + Area labels (w/o refinement)", "train", labels="masks"),
        Row("scratch", "[Segformer (scratch) + 1x1 conv] + Area labels", "train", changes={"init": "scratch"}),
        Row(
            "frozen_conv1x1",
            "[Segformer (freeze) + 1x1 conv] + Area labels",
            "train",
            changes={"freeze_backbone": True},
        ),
        Row(
            "frozen_unet",
            "[Segformer (freeze) + U-Net] + Area labels",
            "train",
            changes={"freeze_backbone": True, "adaptor": "unet"},
        ),
        Row("mobilesam", "[MobileSAM] + Area labels", "train", changes={"backbone": "sam"}),
    )
}
assert tuple(ROWS) == BENCHMARK_ROWS


class BenchmarkRow(StageReport):
    """One row's result (rows/<row>/result.json and a row of table.json): its scores as `evaluate` gives them
    (null where a ratio has no pixel), time and size; or why it was not run. `config` fingerprints the
    settings it was made with, so a changed config runs it again."""

    row: str
    method: str
    skipped: str | None = None
    precision: float | None = None
    recall: float | None = None
    iou: float | None = None
    rmse: float | None = None
    precision_traversable: float | None = None
    precision_non_traversable: float | None = None
    recall_traversable: float | None = None
    recall_non_traversable: float | None = None
    images: int | None = None
    pixels: int | None = None
    predicted_traversable: int | None = None
    time_ms: float | None = None
    parameters_m: float | None = None
    epochs: int | None = None
    steps: int | None = None
    note: str = ""
    same_as: str | None = None
    wall_s: float | None = None
    config: str | None = None


class BenchmarkTable(StageReport):
    """table.json: what the rows were trained and scored on, on which machine, and the rows in order."""

    machine: str
    quick: bool
    dataset: str
    labelled: str
    train_samples: int
    labelled_images: int
    training: dict
    latency_frame: str
    rows: list[BenchmarkRow]


def load_benchmark_config(path: Path) -> BenchmarkConfig:
    """The YAML config, its relative paths taken from the file's folder."""
    path = Path(path)
    config = read_yaml(path, BenchmarkConfig, "benchmark config")
    unknown = [name for name in config.rows if name not in ROWS]
    if unknown:
        raise InputError(f"unknown benchmark rows {', '.join(unknown)}; choose from {', '.join(ROWS)}")
    base = path.resolve().parent
    return config.model_copy(update={"dataset": base / config.dataset, "labelled": base / config.labelled})


def semantic_overrides(models: list[str]) -> dict:
    """`--semantic-model` values to the config field of their architecture (read from their config.json)."""
    from transformers import AutoConfig

    fields = {"segformer": "segformer_semantic", "mask2former": "mask2former_semantic"}
    updates = {}
    for model in models:
        try:
            kind = AutoConfig.from_pretrained(model).model_type
        except (OSError, ValueError):
            raise InputError(
                f"no semantic model {model!r}: give a Hugging Face id (with network access) or a local model folder"
            ) from None
        if kind not in fields:
            raise InputError(f"{model} is a {kind} model; the heuristic rows take a segformer or a mask2former")
        updates[fields[kind]] = model
    return updates


def median_ms(run, repeats: int, warmup: int = 1) -> float:
    """Median wall time of `run()` in milliseconds, after warm-up calls."""
    for _ in range(warmup):
        run()
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return 1000 * statistics.median(times)


def run_benchmark(config: BenchmarkConfig, out: Path, quick: bool = False, fresh: bool = False) -> BenchmarkTable:
    """Run the configured rows (skipping those done unless `fresh`); write table.md and table.json."""
    if quick:
        config = config.model_copy(
            update={
                "train": config.train.model_copy(update=QUICK_TRAIN),
                "latency_repeats": min(config.latency_repeats, QUICK_REPEATS),
                "autoencoder": config.autoencoder.model_copy(update={"steps": None}),
            }
        )
    DatasetReader(config.dataset)  # one sentence now if the dataset is not one
    labelled_pairs(config.labelled)  # one sentence now if the labelled set is not one
    out = Path(out)
    with exclusive(out, "this benchmark"):
        return _run_rows(config, out, quick, fresh)


def _run_rows(config: BenchmarkConfig, out: Path, quick: bool, fresh: bool) -> BenchmarkTable:
    dump_config(config, out / "config.yaml")
    bench = _Bench(config, out, quick)
    fingerprint = hashlib.sha256(config.model_dump_json(exclude={"rows"}).encode()).hexdigest()[:16]
    results: dict[str, BenchmarkRow] = {}
    for name in config.rows:
        done = out / "rows" / name / "result.json"
        saved = _saved_row(done) if done.is_file() and not fresh else None
        if saved is not None and saved.config == fingerprint:  # done with these settings: resume past it
            results[name] = saved
            continue
        row = ROWS[name]
        started = time.perf_counter()
        twin = bench.identical_to(row)
        if twin is not None and twin[0] in results:
            made = {
                **results[twin[0]].to_json(),
                "row": name,
                "method": row.method,
                "note": twin[1],
                "same_as": twin[0],
            }
        else:
            made = {"row": name, "method": row.method, **bench.run(row)}
        result = BenchmarkRow.from_json(
            {**made, "wall_s": round(time.perf_counter() - started, 1), "config": fingerprint}
        )
        done.parent.mkdir(parents=True, exist_ok=True)  # a row that reuses another's made no folder of its own
        result.write(done)
        results[name] = result
    table = BenchmarkTable(
        machine=f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}",
        quick=quick,
        dataset=_shown(config.dataset),
        labelled=_shown(config.labelled),
        train_samples=bench.samples,
        labelled_images=len(labelled_pairs(config.labelled)),
        training={
            key: getattr(config.train, key)
            for key in ("steps", "epochs", "batch_size", "time_budget_s", "image_size", "loss")
        },
        latency_frame=f"{config.latency_width}x{config.latency_height}",
        rows=[results[name] for name in config.rows],
    )
    table.write(out / "table.json")
    write_text(out / "table.md", markdown_table(table))
    return table


def _saved_row(path: Path) -> BenchmarkRow | None:
    """A finished row's result, or None (the row runs again) when the file is damaged or from another version."""
    try:
        return BenchmarkRow.from_json(json.loads(path.read_text()))
    except (json.JSONDecodeError, UnicodeDecodeError, OSError, InputError):
        return None


def _shown(path: Path) -> str:
    """A path as the user would type it: relative to the working folder when inside it."""
    resolved = Path(path).resolve()
    try:
        return str(resolved.relative_to(Path.cwd()))
    except ValueError:
        return str(resolved)


def _same(settings, run: Path) -> bool:
    try:
        from egotrav.train.loop import RESUMABLE_CHANGES

        require_same_settings(settings, run / "config.yaml", "training run", RESUMABLE_CHANGES)
    except InputError:
        return False
    return True


def _cut_short(stopped_by: str, steps: int, settings) -> list[str]:
    """A note when the time budget, not the steps, ended a row's training: its model then depends on the
    machine's speed."""
    if stopped_by != "time_budget":
        return []
    return [f"the time budget of {settings.time_budget_s:g} s cut training short after {steps} steps"]


class _Bench:
    """What the rows share: the config, the output folder, the derived label sets and the timing frame."""

    def __init__(self, config: BenchmarkConfig, out: Path, quick: bool):
        self.config, self.out, self.quick = config, out, quick
        self.dataset = DatasetReader(config.dataset)
        self.records = self.dataset.records
        self.samples = len(self.records)
        first = cv2.imread(str(labelled_pairs(config.labelled)[0][1]), cv2.IMREAD_COLOR)
        self.frame = cv2.resize(first, (config.latency_width, config.latency_height), interpolation=cv2.INTER_AREA)

    def identical_to(self, row: Row) -> tuple[str, str] | None:
        """A row whose model would be the same as another's with this config: (that row, why)."""
        if row.name == "scratch" and self.config.init == "scratch":
            return "ours", "identical to 'ours': no pretrained init given, so 'ours' is from scratch too"
        refined = {record.get("models", {}).get("semantic", "none") for record in self.records}
        if row.name == "no_refinement" and refined == {"none"}:
            return "ours", "identical to 'ours': the dataset was annotated without a semantic model (no refinement)"
        return None

    def run(self, row: Row) -> dict:
        folder = self.out / "rows" / row.name
        if row.kind == "train":
            return self._trained(row, folder)
        if row.kind == "autoencoder":
            return self._autoencoder(folder)
        return self._heuristic(row, folder)

    def _scores(self, runtime, folder: Path) -> dict:
        """The row's scores, as the keys of its row (NaN kept: the table prints it as such)."""
        report = run_evaluate(
            self.config.labelled, folder / "eval", runtime=runtime, threshold=self.config.evaluate.threshold
        )
        return report.model_dump(exclude_unset=True)

    def _trained(self, row: Row, folder: Path) -> dict:
        from egotrav.deploy.runtime import TraversabilityRuntime
        from egotrav.model.preprocess import preprocess
        from egotrav.train.loop import run_train

        if row.labels == "masks" and any(sample.mask is None for sample in self.dataset.samples):
            return {"skipped": "the dataset lacks prompt masks in masks/ (made before egotrav annotate kept them)"}
        changes = dict(row.changes)
        init = self.config.sam_init if row.name == "mobilesam" else changes.pop("init", self.config.init)
        settings = self.config.train.model_copy(update={**changes, "init": init})
        dataset = self._labels(row.labels)
        # A row killed during its training continues where it stopped; any other run folder starts over.
        resumable = (folder / "run" / "last" / "training_state.json").is_file() and _same(settings, folder / "run")
        training = run_train([dataset], folder / "run", settings, resume=resumable, fresh=not resumable)
        runtime = TraversabilityRuntime(folder / "run")
        model = runtime.model
        assert model is not None  # a run folder loads the PyTorch module
        pixels = torch.from_numpy(preprocess(self.frame, min(self.frame.shape[:2])))[None]
        with torch.no_grad():
            ms = median_ms(lambda: model(pixel_values=pixels), self.config.latency_repeats)
        notes = []
        if init == "scratch" and row.name != "scratch":
            notes.append("backbone from scratch: no pretrained init given")
        if row.changes.get("freeze_backbone") and init == "scratch":
            notes.append("so the frozen backbone is random")
        if row.name == "mobilesam":
            notes.append(f"the SAM encoder sees each frame resized to a {model.sam.config.image_size} px square")
        return {
            **self._scores(runtime, folder),
            "time_ms": round(ms, 1),
            "parameters_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
            "epochs": training.epochs_run,
            "steps": training.steps,
            "note": "; ".join([*notes, *_cut_short(training.stopped_by, training.steps, settings)]),
        }

    def _autoencoder(self, folder: Path) -> dict:
        from egotrav.model.autoencoder import AutoencoderRuntime
        from egotrav.train.autoencoder import train_autoencoder
        from egotrav.train.data import list_samples

        settings, autoencoder = self.config.train, self.config.autoencoder
        samples = list_samples([Path(self.config.dataset)])[0]
        training = train_autoencoder(samples, folder / "model", autoencoder, settings)
        runtime = AutoencoderRuntime(folder / "model")
        frame = torch.from_numpy(cv2.cvtColor(self.frame, cv2.COLOR_BGR2RGB)).permute(2, 0, 1).float()[None] / 255
        with torch.no_grad():
            ms = median_ms(lambda: runtime.model(frame), self.config.latency_repeats)
        return {
            **self._scores(runtime, folder),
            "time_ms": round(ms, 1),
            "parameters_m": round(training.parameters / 1e6, 2),
            "epochs": training.epochs,
            "steps": training.steps,
            "note": "; ".join(
                [
                    f"reconstruction MSE < {autoencoder.threshold} is traversable",
                    *_cut_short(training.stopped_by, training.steps, settings),
                ]
            ),
        }

    def _heuristic(self, row: Row, folder: Path) -> dict:
        from egotrav.model.baselines import (
            CLASS_COUNTS,
            HeuristicBaseline,
            save_random_semantic_model,
            value_table_classes,
        )

        kind = "segformer" if row.name == "segformer_heuristic" else "mask2former"
        values = self.config.segformer_values if kind == "segformer" else self.config.mask2former_values
        model = self.config.segformer_semantic if kind == "segformer" else self.config.mask2former_semantic
        note = f"value table {values} (the paper's footnote)"
        if model is None:
            size = "tiny" if self.quick else "paper"
            model = str(
                save_random_semantic_model(
                    kind, folder / "random_model", value_table_classes(values, CLASS_COUNTS[kind]), size
                )
            )
            note = (
                f"random weights ({size} architecture; no semantic model given): its time and size are "
                "measured, its scores are chance"
            )
        baseline = HeuristicBaseline(model, values)
        ms = median_ms(lambda: baseline.predict(self.frame), self.config.latency_repeats)
        parameters = sum(p.numel() for p in baseline.segmenter.model.parameters())
        return {
            **self._scores(baseline, folder),
            "time_ms": round(ms, 1),
            "parameters_m": round(parameters / 1e6, 2),
            "note": note,
        }

    def _labels(self, kind: str) -> Path:
        """The dataset a row learns from: the annotated one, or one derived from it (built once)."""
        if kind == "area":
            return Path(self.config.dataset)
        destination = self.out / "datasets" / kind
        writer = DatasetWriter(destination)
        radius = self.config.point_radius_px
        for sample in self.dataset.samples:
            if sample.id in writer.done:
                continue
            image = cv2.imread(str(sample.image), cv2.IMREAD_COLOR)
            if kind == "points":  # Wellhausen et al.: each footstep a disc, the rest not traversable
                label = np.zeros(image.shape[:2], np.uint8)
                for u, v in sample.record.get("footsteps", []):
                    cv2.circle(label, (round(u), round(v)), radius, 255, -1)
            else:
                label = cv2.imread(str(sample.mask), cv2.IMREAD_GRAYSCALE)
            write_sample(destination, sample.id, image, label.astype(np.float32) / 255)
            writer.commit(
                sample.id, {**{k: v for k, v in sample.record.items() if k != "id"}, "rule": f"benchmark {kind}"}
            )
        return destination


def _training_length(training: dict) -> str:
    """How long each row trained, as the table's settings say: steps, else epochs; and the cap, if any."""
    batch = f" of {training['batch_size']}" if "batch_size" in training else ""
    length = f"{training['steps']} optimiser steps{batch}" if training.get("steps") else f"{training['epochs']} epochs"
    if training.get("time_budget_s") is not None:
        length += f" (capped at {training['time_budget_s']:g} s)"
    return length


def markdown_table(table: BenchmarkTable) -> str:
    """The paper's layout: time, parameters, precision and recall (traversable / non-traversable), IoU, RMSE."""

    def number(value) -> str:
        return "-" if value is None or (isinstance(value, float) and not np.isfinite(value)) else f"{value:.3f}"

    def pair(row: BenchmarkRow, key: str) -> str:
        traversable, non_traversable = (
            number(getattr(row, f"{key}_{kind}")) for kind in ("traversable", "non_traversable")
        )
        return f"{number(getattr(row, key))} ({traversable} / {non_traversable})"

    lines = [
        "# Semantic traversability: the paper's Table I, measured by egotrav",
        "",
        f"Trained on `{table.dataset}` ({table.train_samples} automatically labelled samples), scored on "
        f"`{table.labelled}` ({table.labelled_images} human-labelled images). Machine: {table.machine}. "
        f"Training per row: {_training_length(table.training)} at {table.training['image_size']} px, "
        f"loss {table.training['loss']}{' (--quick)' if table.quick else ''}. Time: median ms of one "
        f"{table.latency_frame} frame on this machine.",
        "",
        "| Method | Time (ms) | Params (M) | Precision (trav. / non-trav.) | Recall (trav. / non-trav.) "
        "| IoU | RMSE | Note |",
        "| --- | ---: | ---: | --- | --- | ---: | ---: | --- |",
    ]
    for row in table.rows:
        if row.skipped is not None or row.time_ms is None or row.parameters_m is None:
            lines.append(f"| {row.method} | - | - | - | - | - | - | not run: {row.skipped} |")
            continue
        lines.append(
            f"| {row.method} | {row.time_ms:.1f} | {row.parameters_m:.2f} | {pair(row, 'precision')} | "
            f"{pair(row, 'recall')} | {number(row.iou)} | {number(row.rmse)} | {row.note} |"
        )
    return "\n".join(lines) + "\n"
