"""`egotrav evaluate`: scores against a labelled set, per image and in all, with a readable report.

Writes metrics.json (the set; with --group-by also each group), per_image.csv and report.md with
pictures of the best and the worst images (image, human label, prediction).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.evaluate.metrics import IGNORE, NON_TRAVERSABLE, TRAVERSABLE, Counts
from egotrav.files import write_text
from egotrav.io.dataset import write_png
from egotrav.io.video import IMAGE_SUFFIXES
from egotrav.results import StageReport

SHOWN = 3  # best and worst images pictured in the report


class Scores(StageReport):
    """The paper's scores of a set of images (see egotrav.evaluate.metrics): NaN where a ratio has no pixel to
    count (null in JSON), the images and pixels scored, and the pixels predicted traversable."""

    precision: float | None
    recall: float | None
    iou: float | None
    rmse: float | None
    precision_traversable: float | None
    precision_non_traversable: float | None
    recall_traversable: float | None
    recall_non_traversable: float | None
    images: int
    pixels: int
    predicted_traversable: int


class EvaluateReport(Scores):
    """metrics.json: the scores of the whole set, and (with --group-by only) each group's."""

    groups: dict[str, Scores] = {}


def labelled_pairs(data: Path) -> list[tuple[str, Path, Path]]:
    images, labels = Path(data) / "images", Path(data) / "labels"
    if not Path(data).is_dir():
        raise InputError(f"labelled set {data} does not exist")
    if not images.is_dir() or not labels.is_dir():
        raise InputError(f"{data} is not a labelled set (images/ and labels/)")
    pairs = [
        (p.stem, p, labels / f"{p.stem}.png") for p in sorted(images.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES
    ]
    pairs = [pair for pair in pairs if pair[2].is_file()]
    if not pairs:
        raise InputError(f"no image in {images} has a label in {labels}")
    return pairs


def run_evaluate(
    data: Path,
    out: Path,
    model: Path | None = None,
    predictions: Path | None = None,
    threshold: float = 0.5,
    group_by: Path | None = None,
    semantic_model: str | None = None,
    values: str = "ade20k",
    runtime=None,
) -> EvaluateReport:
    """Score a model (run, model folder, ONNX, or `heuristic` with a semantic model and a value table),
    saved prediction PNGs (matched by stem), or any `runtime` with a `predict(frame_bgr)` method."""
    if (model is None) + (predictions is None) + (runtime is None) != 2:
        raise InputError("evaluate needs a MODEL or --predictions DIR, not both")
    if model is not None:
        runtime = model_runtime(model, semantic_model, values)
    groups = _read_groups(group_by) if group_by else {}
    out = Path(out)
    (out / "pictures").mkdir(parents=True, exist_ok=True)
    total, rows, pictures = Counts(), [], {}
    by_group: dict[str, Counts] = {}
    for stem, image_path, label_path in labelled_pairs(data):
        image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{image_path} is not a readable image")
        label = read_human_label(label_path)
        prediction = runtime.predict(image) if runtime is not None else _saved_prediction(stem, predictions)
        if prediction.shape != label.shape:
            raise InputError(f"the prediction for {stem} is {prediction.shape[::-1]} but its label {label.shape[::-1]}")
        counts = Counts().add(prediction, label, threshold)
        total += counts
        group = groups.get(stem)
        if group is not None:
            by_group.setdefault(group, Counts())
            by_group[group] += counts
        rows.append(
            {
                "image": stem,
                "group": group or "",
                **{k: counts.summary()[k] for k in ("iou", "precision", "recall", "rmse")},
            }
        )
        pictures[stem] = _picture(image, label, prediction, threshold)
    scores = total.summary()
    if by_group:
        scores["groups"] = {name: counts.summary() for name, counts in sorted(by_group.items())}
    summary = EvaluateReport(**scores)
    summary.write(out / "metrics.json")
    _write_per_image(out / "per_image.csv", rows)
    ranked = sorted(rows, key=lambda r: (np.nan_to_num(r["iou"], nan=-1.0), r["image"]))
    shown = {r["image"] for r in ranked[:SHOWN] + ranked[-SHOWN:]}
    for stem in shown:
        write_png(out / "pictures" / f"{stem}.png", pictures[stem])
    write_text(
        out / "report.md", _report(summary, ranked, model or predictions or type(runtime).__name__, data, threshold)
    )
    return summary


def _saved_prediction(stem: str, predictions: Path | None) -> np.ndarray:
    """The prediction PNG of `stem` in the folder `predictions`, as probabilities."""
    assert predictions is not None  # one of model, predictions and runtime is given (run_evaluate checks)
    saved = cv2.imread(str(Path(predictions) / f"{stem}.png"), cv2.IMREAD_GRAYSCALE)
    if saved is None:
        raise InputError(f"no prediction {stem}.png in {predictions}")
    return saved.astype(np.float32) / 255


def _write_per_image(path: Path, rows: list[dict]) -> None:
    table = io.StringIO()
    writer = csv.DictWriter(table, ["image", "group", "iou", "precision", "recall", "rmse"])
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, table.getvalue())


def read_human_label(path: Path) -> np.ndarray:
    """A binary human label (0 non-traversable, 255 traversable, 128 ignore), or one sentence: a colour image,
    or other values (a class-index image wants `egotrav labels convert` first), would be scored wrongly."""
    label = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if label is None:
        raise InputError(f"{path} is not a readable label image")
    if label.ndim != 2 or label.dtype != np.uint8:
        raise InputError(
            f"{path} is a {label.dtype} image with {1 if label.ndim == 2 else label.shape[2]} channels; "
            "labels are single-channel 8-bit (0, 255, 128 = ignore)"
        )
    found = set(np.unique(label).tolist()) - {NON_TRAVERSABLE, TRAVERSABLE, IGNORE}
    if found:
        shown = ", ".join(map(str, sorted(found)[:6])) + (" ..." if len(found) > 6 else "")
        raise InputError(
            f"{path} holds the values {shown} besides 0, 255 and 128: class-index labels need "
            "`egotrav labels convert` first"
        )
    return label


def model_runtime(model: Path | str, semantic_model: str | None = None, values: str = "ade20k"):
    """What predicts for MODEL: a run, model folder or ONNX file, an autoencoder folder (egotrav benchmark's),
    or `heuristic` (a semantic model + values)."""
    if str(model) == "heuristic":
        from egotrav.model.baselines import HeuristicBaseline

        if semantic_model is None:
            raise InputError("the heuristic baseline needs --semantic-model (a Segformer or Mask2Former id or folder)")
        return HeuristicBaseline(semantic_model, values)
    if (Path(model) / "autoencoder.json").is_file():
        from egotrav.model.autoencoder import AutoencoderRuntime

        return AutoencoderRuntime(Path(model))
    from egotrav.deploy.runtime import TraversabilityRuntime

    return TraversabilityRuntime(model)


def _read_groups(path: Path) -> dict[str, str]:
    if not Path(path).is_file():
        raise InputError(f"group file {path} does not exist")
    groups = {}
    for line in Path(path).read_text().splitlines():
        parts = line.replace(",", " ").split()
        if len(parts) >= 2 and not line.startswith("#"):
            groups[parts[0]] = parts[1]
    return groups


def _picture(image: np.ndarray, label: np.ndarray, prediction: np.ndarray, threshold: float) -> np.ndarray:
    """Image | human label (green traversable, grey ignored) | prediction (heat, with the threshold contour)."""
    truth = image.copy()
    truth[label == TRAVERSABLE] = (0.4 * truth[label == TRAVERSABLE] + [0, 150, 0]).astype(np.uint8)
    truth[label == IGNORE] = 128
    heat = cv2.applyColorMap(np.round(255 * np.clip(prediction, 0, 1)).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    predicted = cv2.addWeighted(image, 0.45, heat, 0.55, 0)
    contours, _ = cv2.findContours(
        (prediction >= threshold).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    cv2.drawContours(predicted, contours, -1, (255, 255, 255), 1)
    return np.concatenate([image, truth, predicted], axis=1)


def _report(summary: EvaluateReport, ranked: list[dict], source, data: Path, threshold: float) -> str:
    def number(value):
        return "-" if value != value else f"{value:.3f}"

    lines = [
        f"# Evaluation of {source}",
        "",
        f"Labelled set: `{data}`, {summary.images} images, "
        f"{summary.pixels} pixels scored; traversable at or above {threshold}.",
        "",
        "| set | precision (trav. / non-trav.) | recall (trav. / non-trav.) | IoU | RMSE |",
        "| --- | --- | --- | --- | --- |",
    ]
    blocks: list[tuple[str, Scores]] = [("all", summary), *summary.groups.items()]
    for name, s in blocks:
        lines.append(
            f"| {name} | {number(s.precision)} ({number(s.precision_traversable)} / "
            f"{number(s.precision_non_traversable)}) | {number(s.recall)} ({number(s.recall_traversable)} / "
            f"{number(s.recall_non_traversable)}) | {number(s.iou)} | {number(s.rmse)} |"
        )
    lines += [
        "",
        "Precision and recall are the mean of the two classes, as in the paper; IoU is the traversable class's.",
        "",
        "## Worst images",
        "",
    ]
    for row in ranked[:SHOWN]:
        lines += [
            f"IoU {number(row['iou'])}: `{row['image']}` (image, human label, prediction)",
            "",
            f"![{row['image']}](pictures/{row['image']}.png)",
            "",
        ]
    lines += ["## Best images", ""]
    for row in reversed(ranked[-SHOWN:]):
        lines += [
            f"IoU {number(row['iou'])}: `{row['image']}`",
            "",
            f"![{row['image']}](pictures/{row['image']}.png)",
            "",
        ]
    return "\n".join(lines)
