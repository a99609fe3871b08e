"""Training on a tiny synthetic dataset: repeatable, resumable after a kill at any moment, stopped by Ctrl-C,
reloadable, and the same under DDP."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from egotrav.config import TrainConfig
from egotrav.model.estimator import TraversabilityEstimator, create_estimator
from egotrav.train import loop
from egotrav.train.loop import global_batches, run_train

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
    run_train([synthetic_dataset], tmp_path / "a", config)
    run_train([synthetic_dataset], tmp_path / "b", config)
    assert losses(tmp_path / "a") == losses(tmp_path / "b")
    assert same(weights(tmp_path / "a" / "last"), weights(tmp_path / "b" / "last"))
    assert (tmp_path / "a" / "split.json").read_text() == (tmp_path / "b" / "split.json").read_text()
    assert {"config.json", "model.safetensors"} <= {p.name for p in (tmp_path / "a" / "best").iterdir()}
    assert list((tmp_path / "a" / "tensorboard").iterdir())


def test_resume_continues_with_the_same_data_order(synthetic_dataset, tmp_path):
    run_train([synthetic_dataset], tmp_path / "whole", TrainConfig(epochs=3, **SMALL))
    run_train([synthetic_dataset], tmp_path / "parts", TrainConfig(epochs=1, **SMALL))
    run_train([synthetic_dataset], tmp_path / "parts", TrainConfig(epochs=3, **SMALL), resume=True)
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
from egotrav.train.loop import run_train
run_train([Path(sys.argv[1])], Path(sys.argv[2]), TrainConfig(epochs=2, augment=False, dropout=False, batch_size=4,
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


# --- kills: a run stopped at any of these moments, then resumed, ends bit-identical to one never stopped ------

class Killed(BaseException):
    """What a SIGKILL leaves: nothing after this point runs (no except clause in the loop catches it)."""


#: Three batches of two per epoch (6 training samples), so a kill can land inside an epoch.
KILLABLE = TrainConfig(epochs=3, **{**SMALL, "batch_size": 2})


@pytest.fixture(scope="module")
def uninterrupted(synthetic_dataset, tmp_path_factory):
    run = tmp_path_factory.mktemp("uninterrupted")
    run_train([synthetic_dataset], run, KILLABLE)
    return run


def _dies(monkeypatch, owner, name: str, when) -> None:
    """`owner.name` raises Killed on the call for which when(call number, args) holds."""
    original, calls = getattr(owner, name), []

    def dying(*args, **kwargs):
        calls.append(args)
        if when(len(calls), args):
            raise Killed
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, dying)


KILL_POINTS = {
    "inside epoch 2, after its first batch": (loop, "_step", lambda n, args: n == 4),
    "writing last/ of epoch 2, before its training state": (loop, "save_training_state", lambda n, args: n == 2),
    "between moving the old last/ aside and renaming the new one in": (
        Path, "rename", lambda n, args: args[0].name == "last.tmp" and n > 2),
    "after last/ of epoch 2, before its best/": (
        loop, "replace_folder", lambda n, args: args[0].name == "best" and n > 2),
    "before metrics.csv of epoch 2": (loop, "write_text", lambda n, args: n == 2),
    "in the last epoch's checkpoint": (loop, "save_training_state", lambda n, args: n == 3),
}


@pytest.mark.parametrize("moment", list(KILL_POINTS))
def test_a_run_killed_at_any_moment_resumes_to_the_same_weights(moment, synthetic_dataset, uninterrupted, tmp_path,
                                                                 monkeypatch):
    run = tmp_path / "run"
    with monkeypatch.context() as patch:
        _dies(patch, *KILL_POINTS[moment])
        with pytest.raises(Killed):
            run_train([synthetic_dataset], run, KILLABLE)
    assert (run / "best" / "model.safetensors").is_file() or not (run / "last").exists()
    run_train([synthetic_dataset], run, KILLABLE, resume=(run / "last").exists() or (run / "last.old").exists())
    assert losses(run) == losses(uninterrupted)  # one row per epoch, the same numbers
    assert same(weights(run / "last"), weights(uninterrupted / "last"))
    assert same(weights(run / "best"), weights(uninterrupted / "best"))
    assert not [p.name for p in run.iterdir() if p.name.endswith((".tmp", ".old"))]


def test_a_fresh_run_into_an_old_run_replaces_it_whole(synthetic_dataset, uninterrupted, tmp_path):
    run = tmp_path / "run"
    run_train([synthetic_dataset], run, TrainConfig(epochs=5, **SMALL))
    run_train([synthetic_dataset], run, KILLABLE, fresh=True)
    assert losses(run) == losses(uninterrupted)  # no row of the old run's five epochs is left


def test_steps_stop_inside_an_epoch_and_a_resume_continues_to_more_steps(synthetic_dataset, tmp_path):
    """Three batches an epoch: 3 steps are exactly one epoch's weights, 4 end one batch into the second epoch,
    and a resumed run with 6 stops two batches into the third."""
    one_epoch = run_train([synthetic_dataset], tmp_path / "epoch", KILLABLE.model_copy(update={"epochs": 1}))
    three = run_train([synthetic_dataset], tmp_path / "three", KILLABLE.model_copy(update={"steps": 3}))
    assert same(weights(tmp_path / "three" / "last"), weights(tmp_path / "epoch" / "last"))
    assert (one_epoch.stopped_by, three.stopped_by, three.steps) == ("epochs", "steps", 3)
    four = run_train([synthetic_dataset], tmp_path / "four", KILLABLE.model_copy(update={"steps": 4}))
    assert (four.steps, four.epochs_run, len(losses(tmp_path / "four"))) == (4, 2, 2)
    more = run_train([synthetic_dataset], tmp_path / "four", KILLABLE.model_copy(update={"steps": 6}), resume=True)
    assert (more.steps, more.epochs_run, more.stopped_by) == (6, 1, "steps")


def test_a_time_budget_caps_the_steps_and_says_it_did(synthetic_dataset, tmp_path):
    capped = run_train([synthetic_dataset], tmp_path / "run", KILLABLE.model_copy(update={"steps": 9, "time_budget_s": 1e-6}))
    assert (capped.stopped_by, capped.steps, capped.epochs_run) == ("time_budget", 3, 1)


def test_ctrl_c_saves_a_checkpoint_and_exits_within_seconds(synthetic_dataset, uninterrupted, tmp_path):
    """SIGINT in the middle of training: exit status 130 within a few seconds, one sentence, and --resume
    ends where the uninterrupted run did."""
    run = tmp_path / "run"
    command = [sys.executable, "-m", "egotrav.cli", "train", str(synthetic_dataset), "--out", str(run),
               "--epochs", "400", "--batch-size", "2", "--lr", "1e-3", "--image-size", "64", "--val-fraction", "0.25",
               "--loss", "bce"]
    # A shell that started pytest in the background hands SIGINT down as ignored; Ctrl-C reaches a
    # foreground training run, so the child gets the default disposition back.
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not (run / "last").is_dir() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert time.monotonic() - sent < 10
    assert process.returncode == 130, stderr
    sentences = [line for line in stderr.splitlines() if line.startswith("egotrav: ")]
    assert len(sentences) == 1 and "--resume" in sentences[0]
    state = json.loads((run / "last" / "training_state.json").read_text())
    assert 1 <= state["epoch"] < 400
    # The uninterrupted run's three epochs; resumed here with --epochs 3 when the stop came before their end.
    if state["epoch"] < 3 or (state["epoch"] == 3 and state["batches_done"] == 0):
        run_train([synthetic_dataset], run, KILLABLE, resume=True)
        assert losses(run)[:3] == losses(uninterrupted)
        assert same(weights(run / "last"), weights(uninterrupted / "last"))
