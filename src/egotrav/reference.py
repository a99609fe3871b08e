"""The docs/stages/ pages: one per stage, its config fields generated from the pydantic models in
egotrav.config (so a page cannot drift from the code; a test regenerates them and compares), with a
worked example on the bundled data.

    .venv/bin/python -m egotrav.reference docs/stages      # or: make docs
"""

from __future__ import annotations

import sys
import typing
from pathlib import Path

from pydantic import BaseModel
from pydantic_core import PydanticUndefined

from egotrav import config

#: (file, title, what the stage does, profile section(s) and their models, worked example)
PAGES: list[tuple[str, str, str, list, str]] = [
    (
        "telemetry.md",
        "Telemetry: `egotrav telemetry`",
        "A GoPro MP4's GPMF track (py-gpmf-parser) as CSV in OpenCV camera axes: IMU (m/s², rad/s), GPS, "
        "gravity, orientation and the stabilisation's image orientation, with a summary and a plot; or a ROS "
        "bag's IMU topic. No config section: everything it reads is in the file.",
        [],
        "egotrav telemetry data/gopro_max_walk/max-heromode.mp4 --out out/telemetry",
    ),
    (
        "poses.md",
        "Poses: `egotrav poses`",
        "Keyframes from a raw video, COLMAP structure from motion with the camera estimated when no calibration "
        "is given, the up direction (GoPro gravity, or the ground plane) and metric scale from every source it "
        "has: camera height, IMU, GPS. Writes `trajectory.tum`, `camera.yaml`, `points.ply`, `poses.json`, "
        "`trajectory.png`.",
        [("poses", config.PosesConfig)],
        "egotrav poses data/gopro_max_walk/max-heromode.mp4 --out out/poses\n"
        "egotrav poses my_phone_walk.mp4 --out out/poses --height 1.45   # no IMU: scale from the camera height",
    ),
    (
        "footsteps.md",
        "Footsteps: `egotrav footsteps`",
        "The walker's future camera positions over the horizon, moved down by the camera height and projected "
        "into every frame (the paper's eq. 1-2); farthest point sampling picks the prompts.",
        [("footsteps", config.FootstepsConfig)],
        "egotrav footsteps data/kitti06/image_0 --trajectory data/kitti06/poses.txt \\\n"
        "    --trajectory-format kitti --times data/kitti06/times.txt --calib data/kitti06/calib.txt \\\n"
        "    --height 1.65 --up 0,-1,0 --out out/footsteps.jsonl --overlays",
    ),
    (
        "annotate.md",
        "Automatic labels: `egotrav annotate`",
        "Footsteps prompt a segmenter (SAM, or the offline classical one); the area and largest-contour filters "
        "keep one mask; a semantic model (Mask2Former or Segformer) adds crosswalks and removes the road; the "
        "label rule gives 1, or 0.25 where the walker had to use the road. A resumable dataset folder with "
        "overlays; `--backend ray` spreads it over workers.",
        [
            ("footsteps", config.FootstepsConfig),
            ("prompt", config.PromptConfig),
            ("scene", config.SceneConfig),
            ("refine", config.RefineConfig),
            ("confidence", config.ConfidenceConfig),
        ],
        "egotrav annotate --poses out/poses --out out/dataset --overlays\n"
        "egotrav annotate --poses out/poses --out out/dataset_sam --prompt-model facebook/sam-vit-huge \\\n"
        "    --semantic-model facebook/mask2former-swin-large-mapillary-vistas-semantic --class-map mapillary",
    ),
    (
        "train.md",
        "Training: `egotrav train`",
        "Segformer (mit-b0, 3.7 M parameters) plus a 1x1 convolution and a sigmoid, trained end to end on the "
        "automatic labels; seeded, resumable, data parallel under torchrun.",
        [("train", config.TrainConfig)],
        "egotrav train out/dataset --out out/run --time-budget 120 --image-size 240 --lr 1e-3 --batch-size 8\n"
        "egotrav train out/dataset --out out/run --init nvidia/segformer-b0-finetuned-ade-512-512   # the paper's",
    ),
    (
        "evaluate.md",
        "Evaluation: `egotrav labels convert`, `egotrav predict`, `egotrav evaluate`, `egotrav export`",
        "Human class-index labels to the binary evaluation format through a class map; per-pixel predictions "
        "as PNGs; the paper's metrics (precision and recall of both classes and their mean, IoU, RMSE) per set, "
        "per image and per group, with pictures of the best and worst images; ONNX export (fp32 or int8). "
        "Their few settings are flags: `--threshold`, `--group-by`, `--classes`, `--int8`.",
        [("evaluate", config.EvaluateConfig)],
        "egotrav labels convert data/camvid out/camvid_eval --classes camvid\n"
        "egotrav predict out/run data/camvid/images --out out/predictions\n"
        "egotrav evaluate out/run --data out/camvid_eval --out out/eval\n"
        "egotrav evaluate --predictions out/predictions --data out/camvid_eval --out out/eval_saved\n"
        "egotrav export out/run --out out/model.onnx",
    ),
    (
        "map.md",
        "Grid map: `egotrav map`",
        "RGB-D frames through the camera model into a robot-centric 2.5D grid: elevation, counts, semantic "
        "traversability (from `--model` or `--traversability` images) and geometric traversability from slope, "
        "step and roughness over the robot's footprint.",
        [("map", config.MapConfig)],
        "egotrav map data/kitti_depth --calib data/kitti_depth/intrinsics.txt --depth-scale 256 \\\n"
        "    --traversability data/kitti_depth/traversability --up ground --size 30 --resolution 0.1 --out out/map",
    ),
    (
        "navigate.md",
        "Paths: `egotrav navigate`",
        "OMPL's RRT* on a saved map; a motion costs its length plus the integrals of (1 - geometric) and "
        "(1 - semantic) traversability along it, cells below the geometric limit are obstacles.",
        [("plan", config.PlanConfig)],
        "egotrav navigate --map out/map --goal 14,8 --out out/plan\n"
        "egotrav navigate --map out/map --ahead 4 --yaw 0 --out out/plan",
    ),
    (
        "demo.md",
        "The demo: `egotrav demo`",
        "Every stage on the bundled samples with one report to read (report.html); a rerun reuses the stages a "
        "previous run finished. Its settings are the bundled samples' own (their cameras and scenes), not a "
        "profile section; `--time-budget` sets the training time.",
        [(None, config.DemoConfig)],
        "egotrav demo --out out/demo --time-budget 120",
    ),
    (
        "benchmark.md",
        "Comparison table: `egotrav benchmark`",
        "The paper's Table I: the estimator, point labels, the autoencoder, the two heuristic baselines and the "
        "five ablations, each trained or run on one dataset and scored on one human-labelled set. Its config is "
        "a file of its own (not a profile section); relative paths start at the file's folder.",
        [(None, config.BenchmarkConfig)],
        "egotrav benchmark --config data/benchmark/benchmark.yaml --out out/benchmark --quick",
    ),
]


def _default(field) -> str:
    if field.default is PydanticUndefined and field.default_factory is None:
        return "required"
    value = field.default_factory() if field.default_factory is not None else field.default
    if isinstance(value, BaseModel):
        return f"{type(value).__name__}'s defaults"
    return f"`{value}`"


def _type_name(annotation) -> str:
    """A field's type as a reader wants it: its choices for a Literal, else the type's name."""
    if typing.get_origin(annotation) is typing.Literal:
        return " \\| ".join(str(choice) for choice in typing.get_args(annotation))
    return getattr(annotation, "__name__", None) or str(annotation).replace("typing.", "")


def field_table(model: type[BaseModel]) -> list[str]:
    """A Markdown table of a config model's fields: name, type, default, meaning."""
    lines = ["| field | type | default | meaning |", "| --- | --- | --- | --- |"]
    for name, field in model.model_fields.items():
        kind = _type_name(field.annotation)
        meaning = (field.description or "").replace("|", "\\|")
        lines.append(f"| `{name}` | {kind} | {_default(field)} | {meaning} |")
    return lines


def page(title: str, summary: str, sections: list, example: str) -> str:
    lines = [
        f"# {title}",
        "",
        "<!-- generated by `python -m egotrav.reference docs/stages`: edit egotrav/config.py "
        "or egotrav/reference.py, not this file -->",
        "",
        summary,
        "",
    ]
    for section, model in sections:
        heading = f"Config section `{section}`" if section else "Config file"
        lines += [f"## {heading}: {model.__name__}", "", (model.__doc__ or "").strip().splitlines()[0], ""]
        lines += field_table(model) + [""]
    if any(section for section, _ in sections):
        lines += [
            "Set these in a profile (`configs/urban.yaml`, `configs/field.yaml`, or your own YAML passed "
            "with `--profile`); a command's flags override the profile field by field, and each command "
            "writes its resolved config beside its outputs.",
            "",
        ]
    lines += ["## Worked example", "", "```sh", example, "```", ""]
    return "\n".join(lines)


def write_pages(folder: Path) -> list[Path]:
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name, title, summary, sections, example in PAGES:
        (folder / name).write_text(page(title, summary, sections, example))
        written.append(folder / name)
    index = [
        "# egotrav stages",
        "",
        *[f"- [{title.split(':')[0]}]({name}): {title.split(': ')[1]}" for name, title, *_ in PAGES],
        "",
    ]
    (folder / "README.md").write_text("\n".join(index))
    return written + [folder / "README.md"]


if __name__ == "__main__":
    for path in write_pages(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/stages")):
        print(path)
