"""How data/benchmark/dataset was made: the GoPro walk's automatic labels at half size, for `egotrav benchmark`.

    egotrav poses data/gopro_max_walk/max-heromode.mp4 --out out/poses
    egotrav annotate --frames data/gopro_max_walk/max-heromode.mp4 --poses out/poses --out out/annotated
    .venv/bin/python benchmarks/make_benchmark_sample.py out/annotated data/benchmark/dataset

Keeps 16 keyframes spread over the walk, none within 1 s of the two hand-labelled frames (60, 200), so
the benchmark scores frames no row trained on; images, labels, masks and footsteps are halved (424x240).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from egotrav.io.dataset import DatasetWriter, write_png

HAND_LABELLED = (60, 200)
FPS = 30000 / 1001
KEEP = 16


def main(source: Path, destination: Path) -> None:
    records = [json.loads(line) for line in (source / "manifest.jsonl").read_text().splitlines()]
    records = [r for r in records if all(abs(r["frame"] - f) / FPS > 1.0 for f in HAND_LABELLED)]
    chosen = [records[i] for i in np.linspace(0, len(records) - 1, KEEP).round().astype(int)]
    writer = DatasetWriter(destination)
    (destination / "masks").mkdir(exist_ok=True)
    for record in chosen:
        name = f"{record['id']}.png"
        image = cv2.imread(str(source / "images" / name))
        half = (image.shape[1] // 2, image.shape[0] // 2)
        write_png(destination / "images" / name, cv2.resize(image, half, interpolation=cv2.INTER_AREA))
        for folder in ("labels", "masks"):
            picture = cv2.imread(str(source / folder / name), cv2.IMREAD_GRAYSCALE)
            write_png(destination / folder / name, cv2.resize(picture, half, interpolation=cv2.INTER_NEAREST))
        halved = {key: (np.round(np.asarray(record[key]) / 2, 2).tolist() if key in ("footsteps", "prompts") else value)
                  for key, value in record.items() if key != "id"}
        writer.commit(record["id"], {**halved, "source": "data/gopro_max_walk/max-heromode.mp4 (halved)"})


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
