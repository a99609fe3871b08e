"""Shared fixtures: paths to the bundled sample data (data/, see data/README.md)."""

import os
from pathlib import Path

# Tests never touch the network: Hugging Face loaders must fail at once on anything not on disk.
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["TRANSFORMERS_OFFLINE"] = "1"

import pytest

from egotrav.io.dataset import DatasetWriter
from egotrav.synthetic import SyntheticWalk

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def gopro_video() -> Path:
    return DATA / "gopro_max_walk" / "max-heromode.mp4"


@pytest.fixture(scope="session")
def kitti_dir() -> Path:
    return DATA / "kitti06"


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    """Eight frames of the synthetic walk with their exact traversability as labels."""
    root = tmp_path_factory.mktemp("dataset")
    walk = SyntheticWalk(duration=1.6, fps=5.0, width=128, height=96)
    writer = DatasetWriter(root)
    for index, t in enumerate(walk.frame_times):
        frame = walk.render(t)
        writer.add(f"frame_{index:06d}", frame.rgb, frame.traversability, {"frame": index, "timestamp": float(t)})
    return root
