import numpy as np
import pytest

from egotrav.io.dataset import DatasetWriter
from egotrav.synthetic import SyntheticWalk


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
