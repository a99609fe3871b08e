"""The verbs that score estimators against human labels: labels convert (a class-index label set to the
evaluation's binary labels), evaluate, and benchmark (the paper's Table I). They are registered on the
`egotrav` app by egotrav.cli."""

from __future__ import annotations

import typer
from rich.console import Console

from egotrav import cli_options as opt
from egotrav.cli_shared import stage_config, table
from egotrav.io.lock import claimed

labels_app = typer.Typer(no_args_is_help=True, help="Human label sets: conversion to the binary evaluation format.")


@labels_app.command("convert")
def labels_convert(source: opt.LabelsSource, destination: opt.LabelsDestination, classes: opt.Classes) -> None:
    """Convert class-index labels (CamVid, RELLIS, Cityscapes...) to traversable / non-traversable / ignore."""
    from egotrav.evaluate.labels import run_labels_convert

    with claimed(destination, "these labels"):
        summary = run_labels_convert(source, destination, classes)
    table(f"labels -> {destination}", summary)


def evaluate(
    data: opt.LabelledSet,
    out: opt.EvaluateOut,
    model: opt.EvaluatedModel = None,
    predictions: opt.Predictions = None,
    threshold: opt.Threshold = None,
    group_by: opt.GroupBy = None,
    semantic_model: opt.HeuristicModel = None,
    values: opt.HeuristicValues = "ade20k",
    profile: opt.Profile = "urban",
) -> None:
    """Score an estimator (or the `heuristic` baseline) or saved predictions against human labels, with a report."""
    from egotrav.evaluate.report import run_evaluate

    config = stage_config(profile, "evaluate", threshold=threshold)
    with claimed(out, "this evaluation"):
        summary = run_evaluate(
            data,
            out,
            model=model,
            predictions=predictions,
            threshold=config.threshold,
            group_by=group_by,
            semantic_model=semantic_model,
            values=values,
        )
    table(f"evaluate -> {out}", summary.model_dump(exclude={"groups"}))  # NaN printed as nan, as always


def benchmark(
    config: opt.BenchmarkConfig,
    out: opt.BenchmarkOut,
    quick: opt.Quick = False,
    init: opt.BenchmarkInit = None,
    semantic_model: opt.BenchmarkSemanticModels = None,
    fresh: opt.BenchmarkFresh = False,
) -> None:
    """The paper's Table I: ours, point labels, autoencoder, heuristics and ablations on one dataset."""
    from egotrav.experiments.paper_table import load_benchmark_config, run_benchmark, semantic_overrides

    settings = load_benchmark_config(config)
    updates = {"init": init} if init else {}
    settings = settings.model_copy(update={**updates, **semantic_overrides(semantic_model or [])})
    table = run_benchmark(settings, out, quick=quick, fresh=fresh)
    Console().print((out / "table.md").read_text())
    Console().print(f"table: {out / 'table.md'} ({len(table.rows)} rows)")
