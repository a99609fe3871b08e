"""Shared fixtures: paths to the bundled sample data (data/, see data/README.md)."""

import os
from pathlib import Path

# Tests never touch the network: Hugging Face loaders must fail at once on anything not on disk.
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ["TRANSFORMERS_OFFLINE"] = "1"

import pytest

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
