"""A trained estimator predicts, exports, reloads and serves: PyTorch and ONNX Runtime agree."""

import json
import shutil

import cv2
import numpy as np
import pytest

from egotrav.deploy.predict import run_predict
from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError
from egotrav.model.estimator import TraversabilityEstimator

from ..conftest import INT8_TOLERANCE


@pytest.fixture(scope="module")
def run(trained_model):
    return trained_model["model"]


@pytest.fixture(scope="module")
def exported(trained_model):
    """The run's fp32 export and its int8 export (calibrated on the dataset, checked against fp32 on export)."""
    return trained_model["fp32"], trained_model["int8"]


def test_the_saved_model_reloads_bit_exactly(run):
    import torch

    first, second = (TraversabilityEstimator.from_pretrained(run / "best").eval() for _ in range(2))
    x = torch.randn(1, 3, 64, 96)
    with torch.no_grad():
        assert torch.equal(first(x), second(x))
    assert not list(run.rglob("*.pt")) and not list(run.rglob("*.bin"))


def test_onnx_matches_pytorch_at_any_size(run, exported):
    import onnxruntime
    import torch

    pytorch = TraversabilityRuntime(run)
    # fp32 named: where the CPU has bf16 natively `auto` may pick it, whose numbers are another network's
    fp32, int8 = TraversabilityRuntime(exported[0], precision="fp32"), TraversabilityRuntime(exported[1])
    model = TraversabilityEstimator.from_pretrained(run / "best").eval()
    session = onnxruntime.InferenceSession(str(exported[0]), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    for size in ((96, 128), (360, 640), (77, 201)):
        x = torch.randn(1, 3, *size)
        with torch.no_grad():  # the graph's own output: logits at 1/4 of its input, as the model computes them
            logits = model.traversability_logits(x).numpy()
        assert np.abs(session.run(None, {"pixel_values": x.numpy()})[0] - logits).max() < 1e-4
        frame = rng.integers(0, 255, (*size, 3), dtype=np.uint8)
        reference = pytorch.predict(frame)
        assert reference.shape == size and 0 <= reference.min() and reference.max() <= 1
        assert np.abs(fp32.predict(frame) - reference).max() < 1e-4
        assert np.abs(int8.predict(frame) - reference).max() < INT8_TOLERANCE


def test_an_int8_graph_that_strays_from_fp32_is_refused(exported, synthetic_dataset):
    """check_int8 passes the real int8 graph and refuses one whose probabilities are turned around."""
    import onnx

    from egotrav.deploy.quantize import calibration_frames, check_int8
    from egotrav.deploy.runtime import PREPROCESSING_KEY

    graph, int8 = (onnx.load(str(path)) for path in exported)
    preprocessing = json.loads({p.key: p.value for p in graph.metadata_props}[PREPROCESSING_KEY])
    frames = calibration_frames(synthetic_dataset, preprocessing)
    assert check_int8(graph, int8, frames) < 0.02
    flipped = onnx.ModelProto()
    flipped.CopyFrom(graph)
    output = flipped.graph.output[0].name
    for node in flipped.graph.node:
        node.output[:] = [f"{name}_before" if name == output else name for name in node.output]
    flipped.graph.node.append(onnx.helper.make_node("Neg", [f"{output}_before"], [output]))
    with pytest.raises(InputError, match="differ from fp32"):
        check_int8(graph, flipped, frames)


def test_the_runtime_resizes_once_what_the_model_resizes_twice(run):
    """The runtime's one resize of the logits, straight to the frame, against the model's full-size output
    resized again; the two interpolations differ slightly, the predictions hardly."""
    import torch

    from egotrav.model.preprocess import preprocess

    model = TraversabilityEstimator.from_pretrained(run / "best").eval()
    frame = np.random.default_rng(1).integers(0, 255, (90, 160, 3), dtype=np.uint8)
    with torch.no_grad():
        full = model(torch.from_numpy(preprocess(frame, model.config.image_size)[None]))[0, 0].numpy()
    twice = cv2.resize(full, (160, 90), interpolation=cv2.INTER_LINEAR)
    assert np.abs(TraversabilityRuntime(run).predict(frame) - twice).max() < 0.02


@pytest.mark.filterwarnings("ignore")  # the legacy exporter's own warnings
def test_files_exported_before_the_logits_output_still_serve(run, tmp_path):
    """Older exports end at the full-size sigmoid, named traversability; the runtime reads them as before."""
    import json

    import onnx
    import torch

    from egotrav.deploy.runtime import PREPROCESSING_KEY

    model = TraversabilityEstimator.from_pretrained(run / "best").eval()
    axes = {0: "batch", 2: "height", 3: "width"}
    torch.onnx.export(model, (torch.zeros(1, 3, 64, 64),), str(tmp_path / "old.onnx"), input_names=["pixel_values"],
                      output_names=["traversability"], dynamic_axes={"pixel_values": axes, "traversability": axes},
                      opset_version=17, dynamo=False)
    graph = onnx.load(str(tmp_path / "old.onnx"))
    graph.metadata_props.add(key=PREPROCESSING_KEY, value=json.dumps({"image_size": 64}))
    onnx.save(graph, str(tmp_path / "old.onnx"))
    frame = np.random.default_rng(2).integers(0, 255, (90, 160, 3), dtype=np.uint8)
    old = TraversabilityRuntime(tmp_path / "old.onnx").predict(frame)
    assert old.shape == (90, 160) and np.abs(old - TraversabilityRuntime(run).predict(frame)).max() < 0.02


def test_predict_writes_pngs_and_overlays(run, synthetic_dataset, tmp_path):
    summary = run_predict(run, synthetic_dataset / "images", tmp_path / "out", threshold=0.5)
    assert summary.frames == 8 and (summary.backend, summary.precision) == ("pytorch", "fp32")
    png = cv2.imread(str(tmp_path / "out" / "frame_000000.png"), cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint8 and png.shape == (96, 128)
    assert cv2.imread(str(tmp_path / "out" / "overlays" / "frame_000000.png")).shape == (96, 256, 3)


def test_predict_again_into_its_folder_replaces_the_earlier_predictions(run, synthetic_dataset, tmp_path):
    """A second predict into the same folder leaves only its own frames, so evaluate never scores stale ones;
    a folder of PNGs predict did not write, and two images that would give one name, are refused."""
    fewer = tmp_path / "fewer"
    fewer.mkdir()
    for image in sorted((synthetic_dataset / "images").glob("*.png"))[:2]:
        shutil.copy(image, fewer / image.name)
    run_predict(run, synthetic_dataset / "images", tmp_path / "out", threshold=0.5)
    cv2.imwrite(str(tmp_path / "out" / "my_own.png"), np.zeros((4, 4), np.uint8))  # a person's file: left alone
    assert run_predict(run, fewer, tmp_path / "out", threshold=0.5).frames == 2
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == sorted([p.name for p in fewer.iterdir()] + ["my_own.png"])
    assert len(list((tmp_path / "out" / "overlays").glob("*.png"))) == 2
    with pytest.raises(InputError, match="did not write"):
        run_predict(run, fewer, synthetic_dataset / "images", threshold=0.5)
    with pytest.raises(InputError, match="is the input folder"):
        run_predict(run, fewer, fewer, threshold=0.5)
    cv2.imwrite(str(fewer / "frame_000000.jpg"), cv2.imread(str(fewer / "frame_000000.png")))
    with pytest.raises(InputError, match="two images named frame_000000"):
        run_predict(run, fewer, tmp_path / "again", threshold=0.5)
    assert not (tmp_path / "again").exists()


def test_a_video_predict_claims_its_frames_before_it_writes_them(run, synthetic_dataset, tmp_path):
    """predict.json lists a video's frames from the start, so the predictions of a run killed half way are
    still predict's own: the next run into the folder replaces them."""
    import json as json_module

    from egotrav.deploy.predict import MARKER
    from egotrav.io.video import write_video

    images = [cv2.imread(str(p)) for p in sorted((synthetic_dataset / "images").glob("*.png"))[:4]]
    write_video(images, tmp_path / "clip.mp4", 5.0)
    run_predict(run, tmp_path / "clip.mp4", tmp_path / "out", threshold=0.5)
    listed = json_module.loads((tmp_path / "out" / MARKER).read_text())["files"]
    assert listed == [f"frame_{i:06d}" for i in range(4)]
    (tmp_path / "out" / MARKER).write_text(json_module.dumps({"files": [f"frame_{i:06d}" for i in range(9)]}))
    (tmp_path / "two").mkdir()  # as if a run of 9 frames was killed after 4: the next run still owns them
    for image, name in zip(images, ("a.png", "b.png")):
        cv2.imwrite(str(tmp_path / "two" / name), image)
    run_predict(run, tmp_path / "two", tmp_path / "out", threshold=0.5)
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == ["a.png", "b.png"]


def test_runtime_refusals(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        TraversabilityRuntime(tmp_path / "missing.onnx")
    with pytest.raises(InputError, match="neither a training run nor a model folder"):
        TraversabilityRuntime(tmp_path)
    (tmp_path / "junk.onnx").write_bytes(b"nope")
    with pytest.raises(InputError, match="not a loadable ONNX model"):
        TraversabilityRuntime(tmp_path / "junk.onnx")
