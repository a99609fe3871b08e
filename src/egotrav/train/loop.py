"""`egotrav train`: seeded, resumable fine-tuning, one process or many (torchrun, DDP: NCCL on GPUs, gloo on CPUs).

A run folder holds `split.json` (the train/validation names, "<recording>/<sample id>", with the recordings on
each side when split by recording, and what was left out: samples, and a campaign's recordings), `config.yaml`,
`metrics.csv` (one row per epoch; `steps` may cut the last one short) and TensorBoard events, `curve.png`,
`last/` and `best/` (Hugging Face model folders); `last/` also holds `training_state.safetensors` +
`training_state.json` (optimizer, random state, epoch and the batches done in it, the steps and the metrics
so far) for --resume.

Crash-consistent: a checkpoint folder is written whole under NAME.tmp/ and swapped in, the previous one
kept as NAME.old/ until the swap is done, so a kill at any moment leaves a complete `last/` (or its
`.old`, which is taken back on the next start); metrics.csv is rewritten from the checkpoint's own
history. Each epoch reseeds the data order and the augmentations from (seed, epoch) and the random state
is saved with every checkpoint, so a resumed run, even one stopped mid-epoch by Ctrl-C, computes the same
weights as an uninterrupted one. Ctrl-C (SIGINT) finishes the current step, saves, and stops.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import shutil
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import torch
import torch.distributed as dist
from safetensors.torch import load_file, save_file
from torch.utils.data import DataLoader

from egotrav import weights
from egotrav.config import TrainConfig, dump_config, read_yaml, require_same_settings
from egotrav.errors import InputError, Interrupted
from egotrav.files import read_json, recover_folder, replace_folder, write_json, write_text
from egotrav.io.lock import exclusive
from egotrav.logs import Progress
from egotrav.model.estimator import TraversabilityEstimator, create_estimator
from egotrav.results import StageReport
from egotrav.train.augment import Augment
from egotrav.train.data import TraversabilityDataset, list_samples, split, split_by_recording, training_recordings
from egotrav.train.loss import metrics, per_sample_loss
from egotrav.train.teacher import label_frames, load_teacher, teacher_samples

if TYPE_CHECKING:
    from torch.utils.tensorboard import SummaryWriter

METRICS_HEADER = ["epoch", "train_loss", "val_loss", "val_iou", "val_rmse", "seconds"]
#: Settings a resumed run may change: it may train longer.
RESUMABLE_CHANGES = ("epochs", "steps", "time_budget_s")
RUN_FILES = (
    "split.json",
    "config.yaml",
    "metrics.csv",
    "curve.png",
    "tensorboard",
    "last",
    "best",
    "last.old",
    "best.old",
    "last.tmp",
    "best.tmp",
    "teacher",
)


def _distributed() -> tuple[int, int]:
    """(rank, world size); starts the process group when launched by torchrun."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def save_training_state(folder: Path, optimizer: torch.optim.Optimizer, state: dict) -> None:
    """Optimizer tensors and the random state in safetensors, the rest in JSON: resumable without pickles."""
    saved = optimizer.state_dict()
    tensors = {
        f"{index}.{name}": value.contiguous()
        for index, slots in saved["state"].items()
        for name, value in slots.items()
    }
    tensors["rng.cpu"] = torch.get_rng_state()
    if torch.cuda.is_available():
        tensors.update({f"rng.cuda{i}": s for i, s in enumerate(torch.cuda.get_rng_state_all())})
    save_file(tensors, folder / "training_state.safetensors")
    write_json(folder / "training_state.json", {**state, "param_groups": saved["param_groups"]})


def load_training_state(folder: Path, optimizer: torch.optim.Optimizer) -> dict:
    """The saved state dict (epoch, batches done in it, best, history, losses), with the optimizer and the
    random state restored."""
    saved = read_json(folder / "training_state.json", "training state")
    try:
        tensors = load_file(folder / "training_state.safetensors")
    except Exception:  # safetensors raises its own error types for a damaged file
        raise InputError(f"{folder / 'training_state.safetensors'} is damaged: start over with --fresh") from None
    torch.set_rng_state(tensors.pop("rng.cpu"))
    cuda = sorted(k for k in tensors if k.startswith("rng.cuda"))
    if cuda and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([tensors.pop(k) for k in cuda])
    state: dict = {}
    for key, value in tensors.items():
        if key.startswith("rng."):
            continue
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": saved.pop("param_groups")})
    return saved


def global_batches(order: list[int], batch_size: int, rank: int, world: int) -> list[list[int]]:
    """This process's share of each global batch of `order`: with one process, the whole batches. The last,
    smaller batch is dropped unless it is the only one, so every process gets equal shares."""
    batches = [order[i : i + batch_size] for i in range(0, len(order), batch_size)]
    if len(batches) > 1 and len(batches[-1]) < batch_size:
        batches.pop()
    share = len(batches[0]) // world
    return [batch[rank * share : (rank + 1) * share] for batch in batches]


def _check_folder(out: Path, config: TrainConfig, resume: bool, fresh: bool) -> None:
    """Refuse a run folder that cannot be written as asked: a resumed one must have a checkpoint and the same
    settings; a new run must not land on an old run's files unless `fresh` (which clears them later, once the
    new model has loaded)."""
    if resume and fresh:
        raise InputError("give --resume (continue the run) or --fresh (replace it), not both")
    for name in ("last", "best"):
        recover_folder(out / name)
    if resume:
        if not (out / "last" / "training_state.json").is_file():
            raise InputError(f"nothing to resume in {out}: no last checkpoint")
        require_same_settings(config, out / "config.yaml", "training run", RESUMABLE_CHANGES)
    elif not fresh and any((out / name).exists() for name in RUN_FILES):
        raise InputError(f"{out} holds another training run: pass --resume to continue it, or --fresh to replace it")


def _clear_run(out: Path) -> None:
    for name in RUN_FILES:
        path = out / name
        shutil.rmtree(path) if path.is_dir() else path.unlink(missing_ok=True)


def saved_config(out: Path) -> TrainConfig | None:
    """The settings a run in `out` saved (a resumed run keeps them unless told otherwise), or None."""
    saved = Path(out) / "config.yaml"
    return read_yaml(saved, TrainConfig, "training run config") if saved.is_file() else None


def run_train(
    datasets: list[Path], out: Path, config: TrainConfig, resume: bool = False, fresh: bool = False
) -> TrainReport:
    """Train into the run folder `out`; returns what a person checks first (epochs run, best loss, samples)."""
    rank, world = _distributed()
    out = Path(out)
    if config.batch_size % world:
        raise InputError(f"--batch-size {config.batch_size} does not split over {world} processes")
    samples, left_out = list_samples(datasets, config.min_confidence, config.weight_by_confidence)
    # A new run's split is drawn (and refused, when it cannot be) before the model loads.
    recordings, recordings_left_out = training_recordings(datasets)
    new_split = None if resume else _split(samples, left_out, recordings_left_out, config)
    folders = [recording.dataset for recording in recordings]  # a campaign's labelled datasets, or those given
    teacher = load_teacher(config.teacher, folders) if config.teacher is not None and rank == 0 else None
    with exclusive(out, "this training run") if rank == 0 else contextlib.nullcontext():
        if rank == 0:
            _check_folder(out, config, resume, fresh)
        # The model (and the teacher) load, their weights checked, before a file of the run is written or replaced.
        if resume:
            model = weights.load(TraversabilityEstimator, out / "last", "last checkpoint", own=True)
            if config.freeze_backbone:
                model.backbone.requires_grad_(False)
        else:
            model = create_estimator(
                config.init,
                config.adaptor,
                config.freeze_backbone,
                config.image_size,
                config.seed,
                config.dropout,
                config.backbone,
                config.decoder_width,
            )
        if rank == 0 and fresh:
            _clear_run(out)
        if dist.is_initialized():
            dist.barrier()
        return _train(model, samples, left_out, new_split, out, config, resume, rank, world, (teacher, folders))


def _split(samples, left_out: dict, recordings_left_out: dict, config: TrainConfig) -> dict:
    """What split.json holds: whole recordings held out (val_recordings), else a fraction of the samples at random,
    and what was left out (samples, and a campaign's recordings with their reasons)."""
    names = [sample.name for sample in samples]
    parts = (
        split_by_recording(names, config.val_recordings, config.seed)
        if config.val_recordings is not None
        else split(names, config.val_fraction, config.seed)
    )
    return parts | {"left_out": left_out, "recordings_left_out": recordings_left_out}


def _train(
    model,
    samples,
    left_out: dict,
    new_split: dict | None,
    out: Path,
    config: TrainConfig,
    resume: bool,
    rank: int,
    world: int,
    teaching: tuple,
) -> TrainReport:
    by_name = {sample.name: sample for sample in samples}
    parts = _checked_split(out, new_split, by_name)
    if rank == 0:
        write_json(out / "split.json", parts)
        dump_config(config, out / "config.yaml")
    taught = _teacher_labels(config, teaching, parts, out, rank)
    device = torch.device(f"cuda:{rank % torch.cuda.device_count()}" if torch.cuda.is_available() else "cpu")
    model.to(device)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=config.lr)
    state = _starting_state(out, optimizer, resume)
    if world > 1 and device.type == "cuda":
        model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)  # batch statistics over every GPU's share
    network = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    train_set = TraversabilityDataset(
        [by_name[n] for n in parts["train"]] + taught,
        config.image_size,
        Augment(config) if config.augment else None,
        config.weight_by_confidence,
    )
    val_set = TraversabilityDataset([by_name[n] for n in parts["val"]], config.image_size)
    writer = None
    if rank == 0:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tensorboard"))
    run = _Run(model, network, optimizer, device, out, config, rank, world, writer, time.perf_counter())
    epochs_run, capped = _epochs(run, train_set, val_set, state, bool(parts["val"]))
    if writer is not None:
        writer.close()
        from egotrav.viz import plot_training_curve

        plot_training_curve(out / "metrics.csv", out / "curve.png")
    if dist.is_initialized():
        dist.barrier()
    return TrainReport(
        epochs_run=epochs_run,
        steps=state["steps"],
        stopped_by="time_budget" if capped else "steps" if _steps_done(state, config) else "epochs",
        best_val_loss=state["best_val_loss"],
        train_samples=len(train_set),
        teacher_samples=len(taught),
        val_samples=len(val_set),
        left_out=sum(left_out.values()),
        **({"val_recordings": parts["recordings"]["val"]} if "recordings" in parts else {}),
        world_size=world,
    )


def _starting_state(out: Path, optimizer: torch.optim.Optimizer, resume: bool) -> dict:
    """The training state to go on from: the last checkpoint's when resuming, else a new run's."""
    state: dict = (
        load_training_state(out / "last", optimizer)
        if resume
        else {"epoch": 0, "batches_done": 0, "steps": 0, "epoch_losses": [], "best_val_loss": None, "history": []}
    )
    state.setdefault("steps", 0)  # a checkpoint from before steps were counted
    return state


def _epochs(run: _Run, train_set, val_set, state: dict, validated: bool) -> tuple[int, bool]:
    """Epochs until the config's epochs, steps or time budget end training: how many ran, and whether the time
    budget cut it short. Ctrl-C between epochs raises Interrupted."""
    config, epochs_run, capped = run.config, 0, False
    with run.stop, Progress("train") if run.rank == 0 else contextlib.nullcontext() as progress:
        while state["epoch"] < config.epochs and not _steps_done(state, config):
            epoch = state["epoch"]
            _run_epoch(run, train_set, state, progress)
            _end_epoch(run, val_set, state, validated)
            epochs_run += 1
            if _steps_done(state, config):
                break
            if run.stop.requested(run.world):
                raise Interrupted(f"training stopped after epoch {epoch + 1}; continue with --resume")
            if config.time_budget_s is not None and time.perf_counter() - run.started > config.time_budget_s:
                capped = state["epoch"] < config.epochs
                break
    return epochs_run, capped


class TrainReport(StageReport):
    """What a training run did: epochs and optimiser steps run, what stopped it (steps, epochs, or the time
    budget), the best validation loss, the samples trained on (the teacher's among them), validated on and
    left out, the recordings held out for validation (when split by recording), and the processes."""

    epochs_run: int
    steps: int
    stopped_by: str
    best_val_loss: float | None
    train_samples: int
    teacher_samples: int
    val_samples: int
    left_out: int
    val_recordings: list | None = None
    world_size: int


def _checked_split(out: Path, new_split: dict | None, by_name: dict) -> dict:
    """The run's split: the new one, or the one a resumed run saved, whose samples the datasets must still hold."""
    parts = read_json(out / "split.json", "split") if new_split is None else new_split
    missing = [name for name in parts["train"] + parts["val"] if name not in by_name]
    if missing:
        raise InputError(
            f"the run in {out} trained on {missing[0]}, which the datasets no longer hold: train with "
            "the same datasets, or --fresh"
        )
    return parts


def _teacher_labels(config: TrainConfig, teaching: tuple, parts: dict, out: Path, rank: int) -> list:
    """The teacher's samples of the training frames (rank 0 labels them, the others read them), or none."""
    if config.teacher is None:
        return []
    teacher, datasets = teaching
    if rank == 0:
        label_frames(teacher, datasets, set(parts["train"]), out / "teacher", config.image_size)
    if dist.is_initialized():  # the other processes read the labels rank 0 wrote
        dist.barrier()
    return teacher_samples(datasets, set(parts["train"]), out / "teacher", config.teacher_weight)


@dataclass
class _Run:
    """What every epoch of a run works with."""

    model: torch.nn.Module  # the model itself (what is checkpointed)
    network: torch.nn.Module  # what is trained: the model, or its DistributedDataParallel wrapper
    optimizer: torch.optim.Optimizer
    device: torch.device
    out: Path
    config: TrainConfig
    rank: int
    world: int
    writer: SummaryWriter | None  # TensorBoard's, on rank 0
    started: float
    stop: _StopOnInterrupt = field(default_factory=lambda: _StopOnInterrupt())


def _run_epoch(run: _Run, train_set, state: dict, progress) -> None:
    """The rest of the current epoch's batches (all of them, unless a resumed run stopped inside it), up to
    the run's steps; Ctrl-C inside the epoch checkpoints it and raises Interrupted."""
    config, epoch = run.config, state["epoch"]
    if state["batches_done"] == 0:  # a resumed epoch keeps the random state it was saved with
        torch.manual_seed(config.seed * 100_003 + epoch + run.rank)  # augmentations, per epoch and rank
    generator = torch.Generator().manual_seed(config.seed * 100_003 + epoch)
    order = torch.randperm(len(train_set), generator=generator).tolist()
    batches = global_batches(order, config.batch_size, run.rank, run.world)
    _show(progress, config, epoch, len(batches), state, run.started)
    run.network.train()
    for batch in DataLoader(train_set, batch_sampler=batches[state["batches_done"] :]):
        images, labels, loss_weights = (t.to(run.device) for t in batch)
        state["epoch_losses"].append(_step(run.network, run.optimizer, images, labels, loss_weights, config))
        state["batches_done"] += 1
        state["steps"] += 1
        _show(progress, config, epoch, len(batches), state, run.started)
        if _steps_done(state, config):
            break
        if run.stop.requested(run.world) and state["batches_done"] < len(batches):
            if run.rank == 0:
                _checkpoint(run.out, run.model, run.optimizer, state, best=False)
            raise Interrupted(
                f"training stopped in epoch {epoch + 1} after {state['batches_done']} of "
                f"{len(batches)} batches; continue with --resume"
            )


def _end_epoch(run: _Run, val_set, state: dict, validated: bool) -> None:
    """The epoch's row of metrics (validation included), its checkpoint, and TensorBoard's scalars."""
    losses = state["epoch_losses"]
    row = {
        "epoch": state["epoch"] + 1,
        "train_loss": sum(losses) / max(1, len(losses)),
        **_validate(run.model, val_set, run.config, run.device),
        "seconds": round(time.perf_counter() - run.started, 2),
    }
    state.update(epoch=state["epoch"] + 1, batches_done=0, epoch_losses=[], history=state["history"] + [row])
    best = state["best_val_loss"] is None or not validated or row["val_loss"] < state["best_val_loss"]
    if best:
        state["best_val_loss"] = row["val_loss"]
    if run.rank == 0:
        _checkpoint(run.out, run.model, run.optimizer, state, best)
    if run.writer is not None:  # rank 0's
        for key, value in row.items():
            if key != "epoch":
                run.writer.add_scalar(key, value, row["epoch"])


def _steps_done(state: dict, config: TrainConfig) -> bool:
    return config.steps is not None and state["steps"] >= config.steps


def _checkpoint(out: Path, model, optimizer, state: dict, best: bool) -> None:
    """last/ (and best/ when this epoch is the best so far) written whole; metrics.csv from the history."""

    def last(folder: Path) -> None:
        model.save_pretrained(folder)
        save_training_state(folder, optimizer, state)

    replace_folder(out / "last", last)
    if best:
        replace_folder(out / "best", model.save_pretrained)
    table = io.StringIO()
    rows = csv.DictWriter(table, METRICS_HEADER)
    rows.writeheader()
    rows.writerows(state["history"])
    write_text(out / "metrics.csv", table.getvalue())


def _show(progress, config: TrainConfig, epoch: int, batches: int, state: dict, started: float) -> None:
    """Training's progress: against the steps when they are set, else the time budget when there is one (the
    run stops there), else the epoch."""
    if progress is None:
        return
    done = state["batches_done"]
    label = f"epoch {epoch + 1}, batch {done}/{batches}"
    if config.steps is not None:
        progress.phase(f"{label} (step {state['steps']}/{config.steps})", config.steps)
        progress.update(state["steps"])
    elif config.time_budget_s is not None:
        progress.phase(f"{label} (time budget {config.time_budget_s:.0f} s)", int(config.time_budget_s))
        progress.update(int(time.perf_counter() - started))
    else:
        progress.phase(f"{label} of epoch {epoch + 1}/{config.epochs}", batches)
        progress.update(done)


class _StopOnInterrupt:
    """Turns Ctrl-C into a request the loop honours after the current step (the main thread only)."""

    def __init__(self):
        self.flag, self.previous = False, None

    def __enter__(self):
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            self.previous = signal.signal(signal.SIGINT, self._set)
        return self

    def _set(self, *_):
        self.flag = True

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)

    def requested(self, world: int) -> bool:
        """Whether any process was asked to stop (every process agrees, so they stop at the same batch)."""
        if world == 1:
            return self.flag
        flag = torch.tensor(float(self.flag))
        dist.all_reduce(flag, op=dist.ReduceOp.MAX)
        return bool(flag.item())


def _step(
    network, optimizer, images: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor, config: TrainConfig
) -> float:
    """One optimizer step over a batch, as micro-batches whose gradients add up to the batch mean's."""
    optimizer.zero_grad()
    size = config.micro_batch_size or len(images)
    parts = list(zip(images.split(size), labels.split(size), weights.split(size), strict=True))
    total = 0.0
    for number, (part_images, part_labels, part_weights) in enumerate(parts):
        last = number == len(parts) - 1
        synced = (
            network.no_sync()
            if isinstance(network, torch.nn.parallel.DistributedDataParallel) and not last
            else contextlib.nullcontext()
        )
        with synced:
            loss = (per_sample_loss(network(part_images), part_labels, config) * part_weights).sum() / len(images)
            loss.backward()
        total += loss.item()
    optimizer.step()
    if dist.is_initialized():  # report the global batch's loss, not this process's share
        reduced = torch.tensor(total)
        dist.all_reduce(reduced)
        total = reduced.item() / dist.get_world_size()
    return total


@torch.no_grad()
def _validate(model, val_set, config: TrainConfig, device) -> dict:
    if len(val_set) == 0:
        return {"val_loss": float("nan"), "val_iou": float("nan"), "val_rmse": float("nan")}
    model.eval()
    predictions, labels, losses = [], [], []
    for image, label, _ in DataLoader(val_set, batch_size=1):
        prediction = model(image.to(device)).cpu()
        losses.append(per_sample_loss(prediction, label, config).item())
        predictions.append(prediction.flatten())
        labels.append(label.flatten())
    scores = metrics(torch.cat(predictions), torch.cat(labels), config.val_threshold)
    return {"val_loss": sum(losses) / len(losses), "val_iou": scores["iou"], "val_rmse": scores["rmse"]}
