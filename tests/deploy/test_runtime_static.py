"""Static shapes and `auto`'s measured choice: each input size is compiled once and serves what the dynamic
network serves; the choice is measured once per file and CPU and kept beside the model."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from egotrav.deploy import runtime as runtime_module
from egotrav.deploy.export import run_export
from egotrav.deploy.runtime import TraversabilityRuntime
from egotrav.errors import InputError

from .test_runtime_backends import openvino_cache_in_tmp, tiny_estimator  # noqa: F401 (an autouse fixture)

SIZES = ((96, 128), (77, 201), (60, 60))


@pytest.fixture(scope="module")
def onnx(tmp_path_factory):
    import torch

    folder = tmp_path_factory.mktemp("static")
    model = tiny_estimator()
    with torch.no_grad():  # random weights predict about 0.5 everywhere; a steeper head spreads the output
        model.adaptor.weight.mul_(300)
    model.save_pretrained(folder / "model")
    return run_export(folder / "model", folder / "model.onnx", format="openvino")


def frame(size, seed=0):
    return np.random.default_rng(seed).integers(0, 255, (*size, 3), dtype=np.uint8)


def counting_compiles(runtime):
    """The input shapes the runtime compiles from now on."""
    compiled, compile = [], runtime._compile

    def counted(shape):
        compiled.append(shape)
        return compile(shape)

    runtime._compile = counted
    return compiled


@pytest.mark.parametrize("backend", ["onnxruntime", "openvino"])
def test_each_size_is_compiled_once_and_agrees_with_the_dynamic_network(onnx, backend):
    # fp32 named: where the CPU has bf16 natively, `auto` precision measures bf16 too (compiling for that)
    static = TraversabilityRuntime(onnx, backend, "fp32")
    dynamic = TraversabilityRuntime(onnx, backend, "fp32", static_shapes=0)
    compiled = counting_compiles(static)
    for size in (SIZES[0], SIZES[1], SIZES[0], SIZES[1]):
        expected = dynamic.predict(frame(size))
        assert expected.std() > 1e-3  # the random network's output varies across the frame
        assert np.abs(static.predict(frame(size)) - expected).max() < 1e-5
    assert compiled == [(1, 3, 64, 85), (1, 3, 64, 167)]  # shorter side 64, the second size once more: no compile
    assert list(static._compiled) == compiled
    assert not onnx.with_name("model.onnx.auto.json").exists()  # a named backend measures nothing


def test_the_least_recently_used_size_is_dropped_beyond_the_limit(onnx):
    runtime = TraversabilityRuntime(onnx, "onnxruntime", static_shapes=2)
    compiled = counting_compiles(runtime)
    for size in (SIZES[0], SIZES[1], SIZES[0], SIZES[2], SIZES[1]):
        runtime.predict(frame(size))
    assert compiled == [(1, 3, 64, 85), (1, 3, 64, 167), (1, 3, 64, 64), (1, 3, 64, 167)]
    assert list(runtime._compiled) == [(1, 3, 64, 64), (1, 3, 64, 167)]


def test_auto_measures_once_per_file_and_cpu_and_keeps_the_choice_beside_the_model(onnx, tmp_path, monkeypatch):
    monkeypatch.setattr(runtime_module, "native_bf16", lambda: False)
    model = tmp_path / "model.onnx"
    model.write_bytes(onnx.read_bytes())
    cache = tmp_path / "model.onnx.auto.json"
    first = TraversabilityRuntime(model)
    record = json.loads(cache.read_text())
    assert set(record["ms"]) == {"onnxruntime fp32", "openvino fp32"}
    assert record["choice"] == [first.backend, first.precision] == min(record["ms"], key=record["ms"].get).split()
    assert list(first._compiled) == [(1, 3, 64, round(64 * 16 / 9))]  # the winner keeps what it compiled
    # The record is what a second load goes by: one that names the other backend is followed, unmeasured.
    other = "openvino" if first.backend == "onnxruntime" else "onnxruntime"
    cache.write_text(json.dumps({**record, "choice": [other, "fp32"]}))
    written = cache.stat().st_mtime_ns
    assert TraversabilityRuntime(model).backend == other and cache.stat().st_mtime_ns == written
    # Another CPU, or the file changed, measures again.
    monkeypatch.setattr(runtime_module, "cpu_name", lambda: "another CPU")
    TraversabilityRuntime(model)
    assert json.loads(cache.read_text())["key"]["cpu"] == "another CPU"
    os.utime(model, ns=(model.stat().st_atime_ns, model.stat().st_mtime_ns + 10**9))
    TraversabilityRuntime(model)
    assert json.loads(cache.read_text())["key"]["mtime_ns"] == model.stat().st_mtime_ns


def test_a_cached_openvino_choice_never_imports_onnx_runtime(onnx, tmp_path):
    """A cold start (a new process) that `auto` serves with OpenVINO from its cached choice reads the ONNX file
    with OpenVINO alone; ONNX Runtime's import and session are time a robot waits for nothing."""
    model = tmp_path / "model.onnx"
    model.write_bytes(onnx.read_bytes())
    TraversabilityRuntime(model)  # measures and keeps the choice
    cache = model.with_name("model.onnx.auto.json")
    cache.write_text(json.dumps({**json.loads(cache.read_text()), "choice": ["openvino", "fp32"]}))
    code = (
        "import sys, numpy; from egotrav.deploy.runtime import TraversabilityRuntime; "
        f"r = TraversabilityRuntime({str(model)!r}); r.predict(numpy.zeros((64, 96, 3), numpy.uint8)); "
        "print(r.backend, 'onnxruntime' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=os.environ)
    assert done.stdout.split() == ["openvino", "False"], done.stderr


def test_auto_measures_only_what_can_serve_the_file(onnx, monkeypatch):
    candidates = TraversabilityRuntime.__new__(TraversabilityRuntime)._candidates
    monkeypatch.setattr(runtime_module, "native_bf16", lambda: False)
    assert candidates(onnx, "auto", "auto", "fp32") == [("onnxruntime", "fp32"), ("openvino", "fp32")]
    assert candidates(onnx.with_suffix(".xml"), "auto", "auto", "fp32") == [("openvino", "fp32")]
    assert candidates(onnx, "auto", "auto", "int8") == [("onnxruntime", "int8"), ("openvino", "int8")]
    assert candidates(onnx, "onnxruntime", "auto", "fp32") == [("onnxruntime", "fp32")]
    monkeypatch.setattr(runtime_module, "native_bf16", lambda: True)
    assert candidates(onnx, "auto", "auto", "fp32") == [("onnxruntime", "fp32"), ("openvino", "fp32"),
                                                             ("openvino", "bf16")]
    assert candidates(onnx, "auto", "bf16", "fp32") == [("openvino", "bf16")]
    with pytest.raises(InputError, match="bf16 needs the openvino backend"):
        candidates(onnx, "onnxruntime", "bf16", "fp32")
