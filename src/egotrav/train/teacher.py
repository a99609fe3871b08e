"""Distillation (`egotrav train --teacher RUN`): a larger estimator's soft predictions on every frame of the
datasets' recordings near a training keyframe, learnt beside the keyframes' automatic labels.

A dataset holds keyframes only (annotate labels about one frame in six), but its manifest records each
sample's recording (`source`) and frame index. So the teacher pass decodes each recording once and labels
every frame whose nearest sample is a training keyframe, within half the recording's keyframe spacing:
frames nearer a validation keyframe, or in a stretch a dataset left out (near a hand-labelled frame), stay
out of training. The frames and the teacher's predictions (on the whole frame) are a dataset folder of the
run (RUN/teacher/), kept at the student's training size (shorter side image_size: what its data loader
makes of them anyway, and a quarter of a full-size frame's disk at 240 px of 480); a resumed run labels only
the frames it does not hold yet.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.io.dataset import DatasetReader, DatasetWriter
from egotrav.io.recording import Recording
from egotrav.io.rosbag import is_bag
from egotrav.logs import Progress
from egotrav.model.estimator import load_estimator
from egotrav.model.preprocess import CHANNELS, logits_to_frame, preprocess, resize_shorter
from egotrav.train.data import TrainingSample


class Teacher:
    """A trained estimator (a run or model folder) predicting a frame's traversability as probabilities, on the
    frame's own pixels, with the preprocessing it was trained with."""

    def __init__(self, path: Path):
        self.model = load_estimator(path)
        config = self.model.config
        self.settings = (config.image_size, config.image_mean, config.image_std, getattr(config, "channels", CHANNELS))

    def predict(self, frame_bgr: np.ndarray) -> np.ndarray:
        import torch

        pixels = torch.from_numpy(preprocess(frame_bgr, *self.settings)[None])
        with torch.no_grad():
            logits = self.model.traversability_logits(pixels)[0, 0].numpy()
        return logits_to_frame(logits, *frame_bgr.shape[:2])


def load_teacher(path: str, datasets: list[Path]) -> Teacher:
    """The teacher (a run or model folder), once every recording it is to label is known to be readable; or
    one sentence, before the run writes anything."""
    if not Path(path).exists():
        raise InputError(f"--teacher {path} does not exist: give a trained run or a model folder")
    for source in frames_to_teach(datasets, set()):
        if not Path(source).exists():
            raise InputError(
                f"the recording {source} is not there: --teacher labels every frame of the "
                "recordings the datasets were annotated from"
            )
        if is_bag(Path(source)):
            raise InputError(f"{source} is a ROS bag: --teacher reads the frames of videos and image folders")
    return Teacher(Path(path))


def frames_to_teach(datasets: list[Path], train: set[str]) -> dict[str, list[int]]:
    """Per recording, the frame indices the teacher labels (see the module docstring); `train`: the names
    ("folder/id") of the training keyframes."""
    samples: dict[str, dict[int, bool]] = defaultdict(dict)
    for folder in datasets:
        for sample in DatasetReader(folder).samples:
            source, frame = sample.record.get("source"), sample.record.get("frame")
            if source is None or frame is None:
                raise InputError(
                    f"{folder}'s manifest records no recording or frame for {sample.id}: --teacher "
                    "needs datasets from egotrav annotate, which record both"
                )
            name = f"{Path(folder).name}/{sample.id}"
            samples[source][frame] = samples[source].get(frame, False) or name in train
    taught = {}
    for source, marked in samples.items():
        frames = np.array(sorted(marked))
        if len(frames) < 2:
            continue
        reach = int(np.median(np.diff(frames))) // 2
        candidates = np.setdiff1d(np.arange(max(0, frames[0] - reach), frames[-1] + reach + 1), frames)
        is_train = np.array([marked[f] for f in frames])
        # Each candidate lies between two keyframes (the ends stand in past the first and the last).
        right = np.minimum(np.searchsorted(frames, candidates), len(frames) - 1)
        left = np.maximum(right - 1, 0)
        to_left, to_right = np.abs(candidates - frames[left]), np.abs(frames[right] - candidates)
        nearest = np.minimum(to_left, to_right)
        keep = (nearest <= reach) & ((to_left > nearest) | is_train[left]) & ((to_right > nearest) | is_train[right])
        taught[source] = candidates[keep].tolist()
    return taught


def _ids(datasets: list[Path], train: set[str]) -> dict[str, dict[int, str]]:
    """Per recording, frame index -> the id of its teacher-labelled sample."""
    wanted = frames_to_teach(datasets, train)
    return {
        source: {frame: f"r{number}_frame_{frame:06d}" for frame in frames}
        for number, (source, frames) in enumerate(sorted(wanted.items()))
    }


def teacher_samples(datasets: list[Path], train: set[str], folder: Path, weight: float) -> list[TrainingSample]:
    """The teacher-labelled frames `label_frames` wrote into `folder`, as training samples of `weight`."""
    held = {sample.id: sample for sample in DatasetReader(folder).samples}
    names = [name for frames in _ids(datasets, train).values() for name in frames.values()]
    return [
        TrainingSample(f"{folder.name}/{name}", held[name].image, held[name].label, None, weight)
        for name in names
        if name in held
    ]


def label_frames(teacher, datasets: list[Path], train: set[str], folder: Path, image_size: int) -> None:
    """The teacher's prediction on every frame to teach that `folder` does not hold yet."""
    writer = DatasetWriter(folder)
    with Progress("train") as progress:
        for source, frames in _ids(datasets, train).items():
            todo = {frame: name for frame, name in frames.items() if name not in writer.done}
            if not todo:
                continue
            path = Path(source)
            progress.phase(f"teacher labels of {path.name}", len(todo))
            for frame in Recording(path=path, fps=1.0).frames():  # the fps only numbers an image folder's frames
                if frame.index in todo:
                    label = resize_shorter(teacher.predict(frame.image), image_size, cv2.INTER_LINEAR)
                    writer.add(
                        todo[frame.index],
                        resize_shorter(frame.image, image_size, cv2.INTER_AREA),
                        label,
                        {"source": source, "frame": frame.index},
                    )
                    progress.advance()
                if frame.index >= max(todo):
                    break
