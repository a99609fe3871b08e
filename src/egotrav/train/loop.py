"""`egotrav train`: seeded, resumable fine-tuning, one process or many (torchrun, DDP: NCCL on GPUs, gloo on CPUs).

A run folder holds `split.json` (the train/validation names, so a run can be repeated), `config.yaml`,
`metrics.csv` and TensorBoard events, `curve.png`, `last/` and `best/` (Hugging Face model folders) and
`last/training_state.safetensors` + `last/training_state.json` (optimizer and epoch, for --resume).
Each epoch reseeds the data order and the augmentations from (seed, epoch), so a resumed run sees the
same batches as an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import time
from pathlib import Path

import torch
import torch.distributed as dist
from safetensors.torch import load_file, save_file
from torch.utils.data import DataLoader

from egotrav.config import TrainConfig, dump_config
from egotrav.errors import InputError
from egotrav.logs import tracked
from egotrav.model.estimator import TraversabilityEstimator, create_estimator
from egotrav.train.augment import Augment
from egotrav.train.data import TraversabilityDataset, list_samples, split
from egotrav.train.loss import metrics, per_sample_loss

METRICS_HEADER = ["epoch", "train_loss", "val_loss", "val_iou", "val_rmse", "seconds"]


def _distributed() -> tuple[int, int]:
    """(rank, world size); starts the process group when launched by torchrun."""
    if int(os.environ.get("WORLD_SIZE", "1")) > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def save_training_state(folder: Path, optimizer: torch.optim.Optimizer, epoch: int, best: float) -> None:
    """Optimizer tensors in safetensors and the rest in JSON: resumable without pickles."""
    state = optimizer.state_dict()
    tensors = {f"{index}.{name}": value.contiguous() for index, slots in state["state"].items()
               for name, value in slots.items()}
    save_file(tensors, folder / "training_state.safetensors")
    (folder / "training_state.json").write_text(json.dumps({"epoch": epoch, "best_val_loss": best,
                                                            "param_groups": state["param_groups"]}))


def load_training_state(folder: Path, optimizer: torch.optim.Optimizer) -> tuple[int, float]:
    saved = json.loads((folder / "training_state.json").read_text())
    state: dict = {}
    for key, value in load_file(folder / "training_state.safetensors").items():
        index, name = key.split(".", 1)
        state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": saved["param_groups"]})
    return saved["epoch"], saved["best_val_loss"]


def global_batches(order: list[int], batch_size: int, rank: int, world: int) -> list[list[int]]:
    """This process's share of each global batch of `order`: with one process, the whole batches. The last,
    smaller batch is dropped unless it is the only one, so every process gets equal shares."""
    batches = [order[i : i + batch_size] for i in range(0, len(order), batch_size)]
    if len(batches) > 1 and len(batches[-1]) < batch_size:
        batches.pop()
    share = len(batches[0]) // world
    return [batch[rank * share : (rank + 1) * share] for batch in batches]


def train(datasets: list[Path], out: Path, config: TrainConfig, resume: bool = False) -> dict:
    rank, world = _distributed()
    out = Path(out)
    if config.batch_size % world:
        raise InputError(f"--batch-size {config.batch_size} does not split over {world} processes")
    samples = list_samples(datasets)
    by_name = {s[0]: s for s in samples}
    split_file = out / "split.json"
    if resume and split_file.is_file():
        parts = json.loads(split_file.read_text())
    else:
        parts = split(list(by_name), config.val_fraction, config.seed)
    if resume and not (out / "last" / "training_state.json").is_file():
        raise InputError(f"nothing to resume in {out}: no last checkpoint")
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        split_file.write_text(json.dumps(parts, indent=1))
        dump_config(config, out / "config.yaml")

    device = torch.device(f"cuda:{rank % torch.cuda.device_count()}" if torch.cuda.is_available() else "cpu")
    if resume:
        model = TraversabilityEstimator.from_pretrained(out / "last")
        if config.freeze_backbone:
            model.backbone.requires_grad_(False)
    else:
        model = create_estimator(config.init, config.adaptor, config.freeze_backbone, config.image_size, config.seed,
                                 config.dropout, config.backbone)
    model.to(device)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=config.lr)
    start, best = (load_training_state(out / "last", optimizer) if resume else (0, float("inf")))
    if world > 1 and device.type == "cuda":
        model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)  # batch statistics over every GPU's share
    network = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model

    train_set = TraversabilityDataset([by_name[n] for n in parts["train"]], config.image_size,
                                      Augment(config) if config.augment else None)
    val_set = TraversabilityDataset([by_name[n] for n in parts["val"]], config.image_size)
    writer = None
    if rank == 0:
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(out / "tensorboard"))
    started = time.perf_counter()
    for epoch in range(start, config.epochs):
        torch.manual_seed(config.seed * 100_003 + epoch + rank)  # augmentations, repeatable per epoch and rank
        order = torch.randperm(len(train_set), generator=torch.Generator().manual_seed(config.seed * 100_003 + epoch))
        loader = DataLoader(train_set, batch_sampler=global_batches(order.tolist(), config.batch_size, rank, world))
        network.train()
        losses = []
        for images, labels in tracked(loader, f"epoch {epoch + 1}/{config.epochs}") if rank == 0 else loader:
            losses.append(_step(network, optimizer, images.to(device), labels.to(device), config))
        row = {"epoch": epoch + 1, "train_loss": sum(losses) / max(1, len(losses)), **_validate(model, val_set, config, device),
               "seconds": round(time.perf_counter() - started, 2)}
        if rank == 0:
            _record(out, row, writer)
            model.save_pretrained(out / "last")
            if row["val_loss"] < best or not parts["val"]:
                best = row["val_loss"]
                shutil.rmtree(out / "best", ignore_errors=True)
                shutil.copytree(out / "last", out / "best")
            save_training_state(out / "last", optimizer, epoch + 1, best)
        if config.time_budget_s is not None and time.perf_counter() - started > config.time_budget_s:
            break
    if writer is not None:
        writer.close()
        from egotrav.viz import plot_training_curve

        plot_training_curve(out / "metrics.csv", out / "curve.png")
    if dist.is_initialized():
        dist.barrier()
    return {"epochs_run": epoch + 1 - start, "best_val_loss": best, "train_samples": len(train_set),
            "val_samples": len(val_set), "world_size": world}


def _step(network, optimizer, images: torch.Tensor, labels: torch.Tensor, config: TrainConfig) -> float:
    """One optimizer step over a batch, as micro-batches whose gradients add up to the batch mean's."""
    optimizer.zero_grad()
    size = config.micro_batch_size or len(images)
    parts = list(zip(images.split(size), labels.split(size)))
    total = 0.0
    for number, (part_images, part_labels) in enumerate(parts):
        last = number == len(parts) - 1
        synced = network.no_sync() if isinstance(network, torch.nn.parallel.DistributedDataParallel) and not last \
            else contextlib.nullcontext()
        with synced:
            loss = per_sample_loss(network(part_images), part_labels, config).sum() / len(images)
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
    for image, label in DataLoader(val_set, batch_size=1):
        prediction = model(image.to(device)).cpu()
        losses.append(per_sample_loss(prediction, label, config).item())
        predictions.append(prediction.flatten())
        labels.append(label.flatten())
    scores = metrics(torch.cat(predictions), torch.cat(labels))
    return {"val_loss": sum(losses) / len(losses), "val_iou": scores["iou"], "val_rmse": scores["rmse"]}


def _record(out: Path, row: dict, writer) -> None:
    path = out / "metrics.csv"
    new = not path.is_file()
    with path.open("a", newline="") as stream:
        table = csv.DictWriter(stream, METRICS_HEADER)
        if new:
            table.writeheader()
        table.writerow(row)
    for key, value in row.items():
        if key != "epoch":
            writer.add_scalar(key, value, row["epoch"])
