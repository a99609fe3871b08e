"""Training on a tiny synthetic dataset: repeatable, resumable, reloadable, and the same under DDP."""

import csv
import os
import subprocess
import sys

import torch

from egotrav.config import TrainConfig
from egotrav.model.estimator import TraversabilityEstimator, create_estimator
from egotrav.train.loop import global_batches, train

SMALL = dict(batch_size=4, lr=1e-3, image_size=64, val_fraction=0.25, loss="bce")


def losses(run):
    with (run / "metrics.csv").open() as stream:
        return [(row["train_loss"], row["val_loss"]) for row in csv.DictReader(stream)]


def weights(folder):
    return TraversabilityEstimator.from_pretrained(folder).state_dict()


def same(a, b, atol=0.0):
    return all(torch.allclose(a[k], b[k], atol=atol, rtol=0) for k in a)


def test_two_runs_with_one_seed_are_identical(synthetic_dataset, tmp_path):
    config = TrainConfig(epochs=2, **SMALL)
    train([synthetic_dataset], tmp_path / "a", config)
    train([synthetic_dataset], tmp_path / "b", config)
    assert losses(tmp_path / "a") == losses(tmp_path / "b")
    assert same(weights(tmp_path / "a" / "last"), weights(tmp_path / "b" / "last"))
    assert (tmp_path / "a" / "split.json").read_text() == (tmp_path / "b" / "split.json").read_text()
    assert {"config.json", "model.safetensors"} <= {p.name for p in (tmp_path / "a" / "best").iterdir()}
    assert list((tmp_path / "a" / "tensorboard").iterdir())


def test_resume_continues_with_the_same_data_order(synthetic_dataset, tmp_path):
    train([synthetic_dataset], tmp_path / "whole", TrainConfig(epochs=3, **SMALL))
    train([synthetic_dataset], tmp_path / "parts", TrainConfig(epochs=1, **SMALL))
    train([synthetic_dataset], tmp_path / "parts", TrainConfig(epochs=3, **SMALL), resume=True)
    assert losses(tmp_path / "parts") == losses(tmp_path / "whole")
    assert same(weights(tmp_path / "parts" / "last"), weights(tmp_path / "whole" / "last"))


def test_global_batches_split_evenly():
    order = list(range(10))
    assert global_batches(order, 4, 0, 1) == [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert global_batches(order, 4, 1, 2) == [[2, 3], [6, 7]]
    assert global_batches([3, 1], 4, 0, 1) == [[3, 1]]


# Two processes of two samples each against one process taking the same global batch of four as two
# micro-batches of two: Segformer's batch norm then sees the same statistics (CPU has no SyncBatchNorm).
DDP_SCRIPT = """
import sys
from pathlib import Path
from egotrav.config import TrainConfig
from egotrav.train.loop import train
train([Path(sys.argv[1])], Path(sys.argv[2]), TrainConfig(epochs=2, augment=False, dropout=False, batch_size=4,
      micro_batch_size=int(sys.argv[3]), lr=1e-3, image_size=64, val_fraction=0.25, loss="bce"))
"""


def test_two_gloo_processes_stay_in_sync_with_one(synthetic_dataset, tmp_path):
    script = tmp_path / "ddp.py"
    script.write_text(DDP_SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, str(script), str(synthetic_dataset), str(tmp_path / "one"), "2"], check=True, env=env)
    launched = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                               str(script), str(synthetic_dataset), str(tmp_path / "two"), "2"], env=env,
                              capture_output=True, text=True)
    assert launched.returncode == 0, launched.stderr[-2000:]
    one, two = (dict(TraversabilityEstimator.from_pretrained(tmp_path / run / "last").named_parameters())
                for run in ("one", "two"))
    # Every weight agrees (batch norm's running statistics do not: each process keeps its own share's).
    assert same({k: v.detach() for k, v in one.items()}, {k: v.detach() for k, v in two.items()}, atol=1e-6)
    one = {k: v.detach() for k, v in one.items()}
    start = {k: v.detach() for k, v in create_estimator(image_size=64, dropout=False).named_parameters()}
    assert not same(one, start, atol=1e-3)  # it did train
    train_losses = [[float(row[0]) for row in losses(tmp_path / run)] for run in ("one", "two")]
    assert len(train_losses[0]) == 2 and max(abs(a - b) for a, b in zip(*train_losses)) < 1e-5
