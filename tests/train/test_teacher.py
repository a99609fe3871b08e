"""Distillation: which frames a teacher labels, and a tiny random teacher teaching a student end to end."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from transformers import SegformerConfig

from egotrav.config import TrainConfig
from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError
from egotrav.io.dataset import DatasetWriter, read_label
from egotrav.model.estimator import EstimatorConfig, TraversabilityEstimator
from egotrav.model.preprocess import resize_shorter
from egotrav.synthetic import SyntheticWalk
from egotrav.train.loop import run_train
from egotrav.train.teacher import frames_to_teach

WALK = SyntheticWalk(duration=1.2, fps=10.0, width=64, height=48)


def keyframes(root: Path, source: str, frames: list[int]) -> Path:
    writer = DatasetWriter(root)
    blank = np.zeros((8, 8, 3), np.uint8)
    for frame in frames:
        writer.add(f"frame_{frame:06d}", blank, np.zeros((8, 8)), {"source": source, "frame": frame})
    return root


def test_a_teacher_labels_the_frames_nearest_each_training_keyframe(tmp_path):
    """Keyframes every 6 frames (and one gap, where a stretch was left out): each training keyframe's
    neighbours within 3 frames, not those nearer the validation keyframe 12, nor the gap's middle."""
    dataset = keyframes(tmp_path / "data", "walk.mp4", [0, 6, 12, 18, 30])
    taught = frames_to_teach([dataset], {f"data/frame_{f:06d}" for f in (0, 6, 18, 30)})
    assert taught == {"walk.mp4": [1, 2, 3, 4, 5, 7, 8, 16, 17, 19, 20, 21, 27, 28, 29, 31, 32, 33]}


def tiny_teacher(folder: Path) -> Path:
    torch.manual_seed(1)
    segformer = SegformerConfig(hidden_sizes=[8, 8, 8, 8], decoder_hidden_size=8, num_attention_heads=[1, 1, 1, 1])
    TraversabilityEstimator(EstimatorConfig(segformer=segformer.to_dict(), image_size=32)).save_pretrained(folder)
    return folder


def test_a_student_learns_from_a_teacher_on_every_frame_of_the_recording(tmp_path):
    """The walk's 12 frames as an image folder, every third one an automatic label: the teacher labels the
    frames between the training keyframes with its own predictions, and the student trains on both."""
    frames = tmp_path / "walk"
    frames.mkdir()
    writer = DatasetWriter(tmp_path / "dataset")
    images = {}
    for index, t in enumerate(WALK.frame_times):
        images[index] = WALK.render(t).rgb
        cv2.imwrite(str(frames / f"{index:06d}.png"), images[index])
        if index % 3 == 0:
            writer.add(f"frame_{index:06d}", images[index], WALK.render(t).traversability,
                       {"source": str(frames), "frame": index})
    (frames / "times.txt").write_text("".join(f"{t}\n" for t in WALK.frame_times))
    teacher = tiny_teacher(tmp_path / "teacher")
    config = TrainConfig(steps=1, batch_size=4, lr=1e-3, image_size=32, val_fraction=0.25, loss="bce",
                         teacher=str(teacher))
    summary = run_train([tmp_path / "dataset"], tmp_path / "run", config)

    taught = sorted((tmp_path / "run" / "teacher" / "labels").glob("*.png"))
    assert summary.teacher_samples == len(taught) > 0
    assert summary.train_samples == 3 + len(taught)  # 4 keyframes, one for validation
    runtime = TraversabilityRuntime(teacher)
    for label in taught:  # at the student's size (shorter side 32)
        index = int(label.stem.split("_")[-1])
        assert index % 3  # keyframes keep their automatic labels
        expected = resize_shorter(runtime.predict(images[index]), 32, cv2.INTER_LINEAR)
        assert np.abs(read_label(label) - expected).max() <= 0.5 / 255 + 1e-6
        image = cv2.imread(str(tmp_path / "run" / "teacher" / "images" / label.name))
        assert np.array_equal(image, resize_shorter(images[index], 32, cv2.INTER_AREA))


def test_a_teacher_needs_the_recordings_the_dataset_names(tmp_path):
    dataset = keyframes(tmp_path / "data", str(tmp_path / "gone.mp4"), [0, 6, 12])
    with pytest.raises(InputError, match="gone.mp4 is not there"):
        run_train([dataset], tmp_path / "run", TrainConfig(image_size=32, teacher=str(tiny_teacher(tmp_path / "t"))))
    assert not (tmp_path / "run").exists()
