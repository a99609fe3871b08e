"""The reconstruction baseline's score: 0.5 exactly where the error meets the paper's threshold."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from egotrav.errors import InputError
from egotrav.model.autoencoder import AutoencoderRuntime, DenoisingAutoencoder


def test_any_frame_size_reconstructs_to_its_own_size():
    model = DenoisingAutoencoder()
    out = model(torch.rand(1, 3, 45, 70))
    assert out.shape == (1, 3, 45, 70) and 0 <= out.min() and out.max() <= 1


def test_score_is_one_half_at_the_threshold(tmp_path, monkeypatch):
    model = DenoisingAutoencoder()
    save_file(model.state_dict(), tmp_path / "autoencoder.safetensors")
    (tmp_path / "autoencoder.json").write_text(json.dumps({"image_size": 32, "threshold": 0.05}))
    runtime = AutoencoderRuntime(tmp_path)
    grey = np.full((32, 48, 3), 128, np.uint8)
    target = 128 / 255 + np.sqrt(0.05)  # every channel off by sqrt(0.05): MSE 0.05 everywhere
    monkeypatch.setattr(runtime, "model", lambda x: torch.full_like(x, target))
    assert runtime.predict(grey) == pytest.approx(np.full((32, 48), 0.5), abs=1e-4)
    monkeypatch.setattr(runtime, "model", lambda x: x)
    assert runtime.predict(grey) == pytest.approx(np.ones((32, 48)))
    with pytest.raises(InputError, match="no trained autoencoder"):
        AutoencoderRuntime(tmp_path / "nothing")
