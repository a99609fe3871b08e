"""Training the reconstruction baseline: it learns the walked areas in the steps it is given, a time budget
only caps it, and it saves a loadable model."""

import cv2

from egotrav.config import AutoencoderConfig, TrainConfig
from egotrav.model.autoencoder import AutoencoderRuntime
from egotrav.train.autoencoder import train_autoencoder
from egotrav.train.data import list_samples

SMALL = TrainConfig(image_size=64, epochs=1000)


def test_training_lowers_the_error_on_walked_areas_in_its_steps_and_saves(synthetic_dataset, tmp_path):
    samples = list_samples([synthetic_dataset])[0]  # 8 frames: one batch of 8 an epoch
    short = train_autoencoder(samples, tmp_path / "short", AutoencoderConfig(steps=1), SMALL)
    longer = train_autoencoder(samples, tmp_path / "long", AutoencoderConfig(), SMALL.model_copy(update={"steps": 30}))
    assert (short.steps, short.epochs, short.stopped_by) == (1, 1, "steps")
    assert (longer.steps, longer.epochs, longer.stopped_by) == (30, 30, "steps")
    assert longer.last_loss < short.last_loss
    again = train_autoencoder(samples, tmp_path / "again", AutoencoderConfig(steps=30), SMALL)
    assert again.last_loss == longer.last_loss  # the same steps give the same model, however fast the machine
    by_epochs = train_autoencoder(samples, tmp_path / "epochs", AutoencoderConfig(), SMALL.model_copy(update={"epochs": 2}))
    assert (by_epochs.steps, by_epochs.stopped_by) == (2, "epochs")
    capped = train_autoencoder(samples, tmp_path / "capped", AutoencoderConfig(steps=10**6),
                               SMALL.model_copy(update={"time_budget_s": 0.01}))
    assert capped.stopped_by == "time_budget" and capped.steps < 10**6
    runtime = AutoencoderRuntime(tmp_path / "long")
    frame = cv2.imread(str(samples[0].image))
    score = runtime.predict(frame)
    assert score.shape == frame.shape[:2] and 0 < score.min() and score.max() <= 1


def test_evaluate_takes_an_autoencoder_folder(synthetic_dataset, tmp_path, data_dir):
    from egotrav.evaluate.report import run_evaluate

    train_autoencoder(list_samples([synthetic_dataset])[0], tmp_path / "model", AutoencoderConfig(steps=5), SMALL)
    summary = run_evaluate(data_dir / "gopro_max_walk" / "labels", tmp_path / "eval", model=tmp_path / "model")
    assert summary.images == 2 and 0 <= summary.rmse <= 1
