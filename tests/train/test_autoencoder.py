"""Training the reconstruction baseline: it learns the walked areas and saves a loadable model."""

from egotrav.config import AutoencoderConfig
from egotrav.model.autoencoder import AutoencoderRuntime
from egotrav.train.autoencoder import train_autoencoder
from egotrav.train.data import list_samples


def test_training_lowers_the_error_on_walked_areas_and_saves(synthetic_dataset, tmp_path):
    samples = list_samples([synthetic_dataset])[0]
    short = train_autoencoder(samples, tmp_path / "short", 64, AutoencoderConfig(time_budget_s=0.01))
    longer = train_autoencoder(samples, tmp_path / "long", 64, AutoencoderConfig(time_budget_s=4.0))
    assert longer["epochs"] > short["epochs"] and longer["last_loss"] < short["last_loss"]
    runtime = AutoencoderRuntime(tmp_path / "long")
    import cv2

    frame = cv2.imread(str(samples[0].image))
    score = runtime.predict(frame)
    assert score.shape == frame.shape[:2] and 0 < score.min() and score.max() <= 1


def test_evaluate_takes_an_autoencoder_folder(synthetic_dataset, tmp_path, data_dir):
    from egotrav.evaluate.report import run_evaluate

    train_autoencoder(list_samples([synthetic_dataset])[0], tmp_path / "model", 64, AutoencoderConfig(time_budget_s=0.5))
    summary = run_evaluate(data_dir / "gopro_max_walk" / "labels", tmp_path / "eval", model=tmp_path / "model")
    assert summary.images == 2 and 0 <= summary.rmse <= 1
