"""Shared fixtures: paths to the bundled sample data (data/, see data/README.md)."""

from pathlib import Path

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
