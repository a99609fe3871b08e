"""One `predict` for a trained estimator: a PyTorch run (or model folder), an ONNX file, or OpenVINO IR.

Frames of any size in, traversability of the same size out: the runtime resizes each frame so its
shorter side is the training size, normalises it as in training, runs the network, and resizes its
low-resolution logits once, straight to the frame's size, before the sigmoid.

Backends: ONNX Runtime (with its CUDA or TensorRT providers where installed) and OpenVINO, which reads the
same ONNX file. Neither imports torch or transformers; only a PyTorch run does. An exported model is
compiled for each input size it meets (static shapes: ONNX Runtime with its free dimensions fixed, OpenVINO
reshaped, with the latency hint and one stream), and the last `STATIC_SHAPES` sizes stay compiled: on a
2-core AVX2 CPU, OpenVINO ran the demo's network 2x faster static than dynamic; ONNX Runtime was not
faster static (benchmarks/robot_loop.py). `auto` measures every backend and precision that can serve the
file on a frame of the training size, a few passes each, and keeps the fastest; the choice is kept beside
the model (see `AutoChoice`), so only the first load on a machine measures.
"""

from __future__ import annotations

import importlib.util
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from egotrav.errors import InputError
from egotrav.files import user_cache, write_json
from egotrav.model.preprocess import CHANNELS, IMAGE_MEAN, IMAGE_STD, logits_to_frame, preprocess

#: Metadata keys of an exported model: the preprocessing (image_size, image_mean, image_std, channels) and
#: the precision of its weights ("fp32" or "int8").
PREPROCESSING_KEY = "egotrav_preprocessing"
PRECISION_KEY = "egotrav_precision"
#: The exported graph's output: logits at the backbone's resolution. Files exported before it ended at the
#: full-size sigmoid, under the name "traversability".
OUTPUT_NAME = "logits"
#: The exported graph's one input, and the outputs a file may end in (the first is the current one).
INPUT_NAME = "pixel_values"
OUTPUT_NAMES = (OUTPUT_NAME, "traversability")
#: The channel orders a model may be trained on, the shorter sides a file may ask frames to be resized to
#: (export refuses under 32; 8192 is beyond any camera), and the weight precisions export writes.
CHANNEL_ORDERS = ("RGB", "BGR")
IMAGE_SIZES = (32, 8192)
WEIGHT_PRECISIONS = ("fp32", "int8")
BACKENDS = ("auto", "pytorch", "onnxruntime", "openvino")
PRECISIONS = ("auto", "fp32", "bf16", "int8")
#: Input sizes whose compiled networks a runtime keeps, the most recently used: a robot's camera gives one
#: size, a folder of mixed images a few; each compiled size holds its own buffers.
STATIC_SHAPES = 4
#: `auto`'s measurement: forward passes per candidate (the first a warm-up, the median of the rest counts),
#: on a 16:9 frame at the training size (a 640x360 frame at 240 px runs at 240x427), the candidates taking
#: turns, so a change in the machine's speed during the measurement slows both alike, with a pause before
#: each pass: ONNX Runtime's threads spin on after a run. Measured on the 2-core EPYC with the 160 px
#: default: after a 0.05 s pause OpenVINO took 49-68 ms and lost to ONNX Runtime's 46-55 in 5 of 5 loads;
#: after 0.15 s it took 35-45 ms and won in 5 of 5 (and 2 of 2 after 0.3 s), as in robot_loop.py, where
#: measured one candidate after the other `auto` had once picked ONNX Runtime at 58 ms against 44.
AUTO_PASSES = 6
AUTO_PAUSE_S = 0.15
AUTO_ASPECT = 16 / 9


def native_bf16() -> bool:
    """Whether this CPU computes bf16 natively (AMX or AVX512-BF16); elsewhere bf16 is no faster than f32."""
    try:
        flags = Path("/proc/cpuinfo").read_text().split()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def cpu_name() -> str:
    """The CPU's model name from /proc/cpuinfo (what the speed of each backend depends on), or "unknown"."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return "unknown"
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), "unknown")


class AutoChoice:
    """`auto`'s measured choice for one model file, in `<model file>.auto.json` beside it: the backend and
    precision that ran fastest, with every candidate's milliseconds. It holds for the file as it is (its size
    and modification time), the CPU model, the thread count and the candidates measured; anything else
    measures again. A folder that cannot be written just measures at every load."""

    def __init__(self, path: Path, candidates: list[tuple[str, str]], threads: int | None):
        stat = path.stat()
        self.file = path.with_name(f"{path.name}.auto.json")
        self.key = {
            "size": stat.st_size,
            "mtime_ns": stat.st_mtime_ns,
            "cpu": cpu_name(),
            "threads": threads or os.cpu_count(),
            "candidates": [" ".join(c) for c in candidates],
        }

    def read(self) -> tuple[str, str] | None:
        try:
            record = json.loads(self.file.read_text())
            return tuple(record["choice"]) if record["key"] == self.key else None
        except (OSError, ValueError, KeyError, TypeError):  # missing, damaged or another layout: measure again
            return None

    def write(self, choice: tuple[str, str], milliseconds: dict[str, float]) -> None:
        try:
            write_json(self.file, {"key": self.key, "choice": list(choice), "ms": milliseconds})
        except OSError:
            pass


def import_openvino():
    """The openvino module, imported without its model converter (ovc) where openvino was not imported yet:
    the runtime reads ONNX and IR itself, and ovc's import (its telemetry's with it) was a sixth of a cold
    start here. openvino's `__init__` skips `convert_model` when ovc fails to import; ovc stays importable by
    name (`from openvino.tools.ovc import convert_model`, as export does)."""
    blocked = "openvino" not in sys.modules and "openvino.tools.ovc" not in sys.modules
    if blocked:
        sys.modules["openvino.tools.ovc"] = None  # type: ignore[assignment]  # makes its import fail at once
    try:
        import openvino
    finally:
        if blocked:
            del sys.modules["openvino.tools.ovc"]
    return openvino


def openvino_cache() -> dict:
    """OpenVINO's cache of compiled models, in the user's cache folder: measured here, a model compiled once
    compiles again in a quarter of the time (0.2 s instead of 0.8 s for int8), so a restart serves sooner."""
    try:
        folder = user_cache() / "openvino"
        folder.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):  # a read-only home, or none: compile every time
        return {}
    return {"CACHE_DIR": str(folder)}


def exported_settings(path: Path, metadata: dict, graph: tuple[list[str], list[str], list, list]) -> dict:
    """The preprocessing and precision an exported file records, checked before anything runs: a file edited
    or made by another tool (metadata not JSON, a size out of range, an unknown channel order, another graph
    input or output, by name or shape) is one sentence here, not a traceback half way through a predict.
    `graph`: the input and output names, and the first input's and output's shapes (None for a free axis)."""
    inputs, outputs, input_shape, output_shape = graph
    if inputs != [INPUT_NAME] or not outputs or outputs[0] not in OUTPUT_NAMES:
        raise InputError(
            f"{path} is not a graph egotrav export wrote: its inputs are {inputs} and its first output "
            f"{outputs[:1]}, not [{INPUT_NAME!r}] and {OUTPUT_NAME!r}"
        )
    if (
        len(input_shape) != 4
        or input_shape[1] not in (3, None)
        or len(output_shape) != 4
        or output_shape[1] not in (1, None)
    ):
        shown = [["?" if d is None else d for d in shape] for shape in (input_shape, output_shape)]
        raise InputError(
            f"{path} is not a graph egotrav export wrote: it takes {shown[0]} and gives {shown[1]}, not "
            "N x 3 x H x W frames and N x 1 x h x w traversability"
        )
    if PREPROCESSING_KEY not in metadata:
        raise InputError(f"{path} was not exported by egotrav export (no preprocessing metadata)")
    try:
        settings = json.loads(metadata[PREPROCESSING_KEY])
    except ValueError:
        settings = None
    if not isinstance(settings, dict):
        raise InputError(f"{path}'s {PREPROCESSING_KEY} metadata is not a JSON object: export the model again")
    return checked_preprocessing(
        path,
        {
            "image_mean": list(IMAGE_MEAN),
            "image_std": list(IMAGE_STD),
            "channels": CHANNELS,
            **settings,
            "precision": metadata.get(PRECISION_KEY, "fp32"),
        },
    )


def checked_preprocessing(path: Path, settings: dict) -> dict:
    """`settings` (image_size, image_mean, image_std, channels, precision), or one sentence naming the first
    value out of range: an exported file's metadata or a model folder's config.json edited by hand."""
    size, (low, high) = settings.get("image_size"), IMAGE_SIZES
    mean, std = settings["image_mean"], settings["image_std"]
    three = [
        isinstance(v, (list, tuple)) and len(v) == 3 and all(type(x) in (int, float) and np.isfinite(x) for x in v)
        for v in (mean, std)
    ]
    if type(size) is not int or not low <= size <= high:
        problem = f"image_size {size!r}, not a whole number from {low} to {high}"
    elif settings["channels"] not in CHANNEL_ORDERS:
        problem = f"channels {settings['channels']!r}, not one of {', '.join(CHANNEL_ORDERS)}"
    elif not all(three) or min(std) <= 0:
        problem = f"image_mean {mean!r} and image_std {std!r}, not three finite numbers each (the std's above 0)"
    elif settings["precision"] not in WEIGHT_PRECISIONS:
        problem = f"{PRECISION_KEY} {settings['precision']!r}, not one of {', '.join(WEIGHT_PRECISIONS)}"
    else:
        return settings
    raise InputError(f"{path} records {problem}: egotrav did not write it so (train or export the model again)")


class TraversabilityRuntime:
    """`backend`: auto (the fastest measured, see the module docstring), onnxruntime or openvino (exported
    models only). `precision`: auto (int8 for an int8 export; else fp32, or bf16 where measured faster on
    OpenVINO on a CPU with native bf16), fp32, bf16 (OpenVINO on such a CPU) or int8 (an export made with
    --int8). `static_shapes`: how many input sizes stay compiled; 0 runs one dynamic-shape network for all
    sizes. One thread at a time may call `predict`."""

    def __init__(
        self,
        path: str | Path,
        backend: str = "auto",
        precision: str = "auto",
        threads: int | None = None,
        static_shapes: int = STATIC_SHAPES,
    ):
        path = Path(path)
        if backend not in BACKENDS:
            raise InputError(f"--backend must be one of {', '.join(BACKENDS)}, not {backend!r}")
        if precision not in PRECISIONS:
            raise InputError(f"--precision must be one of {', '.join(PRECISIONS)}, not {precision!r}")
        if not path.exists():
            raise InputError(f"{path} does not exist")
        if path.suffix not in (".onnx", ".xml"):
            self._load_pytorch(path, backend, precision, threads)
            return
        if backend == "pytorch":
            raise InputError(f"{path} is an exported model: --backend pytorch is for a run or model folder")
        self.model = None  # the PyTorch module, for a run or model folder only
        self._compiled: dict[tuple, Callable[[np.ndarray], np.ndarray]] = {}  # an inference per static input shape
        self.static_shapes, self._threads = static_shapes, threads
        self.backend = self._reader(path) if backend == "auto" else backend
        metadata = self._load_onnxruntime(path) if self.backend == "onnxruntime" else self._read_openvino(path)
        settings = exported_settings(path, metadata, self._graph)
        self.image_size, self.mean, self.std = settings["image_size"], settings["image_mean"], settings["image_std"]
        self.channels = settings["channels"]
        candidates = self._candidates(path, backend, precision, settings["precision"])
        if len(candidates) == 1:
            self._select(path, *candidates[0])
        else:
            self._select_fastest(path, candidates)

    def _candidates(self, path: Path, backend: str, precision: str, weights: str) -> list[tuple[str, str]]:
        """Every (backend, precision) asked for, or that `auto` stands for, that can serve the file; where none
        can, the sentence that says why."""
        candidates, refusal = [], None
        for name in self._backends(path, backend):
            for asked in self._precisions(precision, weights, name):
                try:
                    candidates.append((name, self._precision(path, asked, weights, name)))
                except InputError as error:
                    refusal = refusal or error
        if not candidates:
            raise refusal or InputError(f"no backend can serve {path}")
        return candidates

    @staticmethod
    def _reader(path: Path) -> str:
        """The backend that reads the file for `auto`: OpenVINO where installed (it reads ONNX too), so a load
        whose cached choice is OpenVINO never imports ONNX Runtime nor opens a session of it (0.19-0.24 s of a
        cold start here: the import 0.06-0.07 s, the session 0.13-0.17 s)."""
        return "openvino" if path.suffix == ".xml" or importlib.util.find_spec("openvino") else "onnxruntime"

    @staticmethod
    def _backends(path: Path, asked: str) -> list[str]:
        """The backends `auto` measures: OpenVINO where installed, and ONNX Runtime for an ONNX file."""
        if asked != "auto":
            return [asked]
        openvino = ["openvino"] if importlib.util.find_spec("openvino") else []
        return openvino if path.suffix == ".xml" else ["onnxruntime", *openvino]

    @staticmethod
    def _precisions(asked: str, weights: str, backend: str) -> list[str]:
        """The precisions `auto` measures on `backend`: the file's own, and bf16 on OpenVINO where native."""
        if asked != "auto":
            return [asked]
        return (
            [weights]
            if weights == "int8"
            else ["fp32", "bf16"]
            if backend == "openvino" and native_bf16()
            else ["fp32"]
        )

    def _precision(self, path: Path, asked: str, weights: str, backend: str) -> str:
        """The precision asked for where the file and the backend can run it, or one sentence."""
        bf16 = backend == "openvino" and native_bf16()
        if asked == "int8" and weights != "int8":
            raise InputError(f"{path} has fp32 weights, so it cannot run at int8: export it with --int8")
        if asked != "int8" and weights == "int8":
            raise InputError(f"{path} has int8 weights, so it runs at int8, not {asked}")
        if asked == "bf16" and not bf16:
            raise InputError(
                "bf16 needs the openvino backend on a CPU with AMX or AVX512-BF16"
                + ("" if native_bf16() else ", and this CPU has neither")
            )
        return asked

    def _load_pytorch(self, path: Path, backend: str, precision: str, threads: int | None) -> None:
        if backend not in ("auto", "pytorch") or precision not in ("auto", "fp32"):
            raise InputError(
                f"{path} is a PyTorch model, which runs at fp32 as it is: export it with egotrav export "
                f"to choose a backend or precision"
            )
        import torch

        if threads:
            torch.set_num_threads(threads)
        device = "cuda" if torch.cuda.is_available() else "cpu"
        from egotrav.model.estimator import load_estimator

        model = load_estimator(path).to(device)
        config = model.config
        settings = checked_preprocessing(
            path,
            {
                "image_size": config.image_size,
                "image_mean": config.image_mean,
                "image_std": config.image_std,
                "precision": "fp32",
                "channels": getattr(config, "channels", CHANNELS),
            },
        )
        self.image_size, self.mean, self.std = settings["image_size"], settings["image_mean"], settings["image_std"]
        self.channels = settings["channels"]
        self.backend, self.precision, self.logits, self.model = "pytorch", "fp32", True, model

        def infer(pixels: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return model.traversability_logits(torch.from_numpy(pixels).to(device)).cpu().numpy()

        self._infer = infer

    def _load_onnxruntime(self, path: Path) -> dict:
        import onnxruntime

        onnxruntime.disable_telemetry_events()  # ORT_DISABLE_TELEMETRY (egotrav/__init__) stops the rest
        if path.suffix == ".xml":
            raise InputError(f"{path} is OpenVINO IR: give the .onnx file for onnxruntime, or --backend openvino")
        options = self._onnxruntime_options()
        if self.static_shapes:  # this session only tells the metadata and the input's free dimensions: no optimising
            options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_DISABLE_ALL
        try:
            session = onnxruntime.InferenceSession(str(path), options, providers=onnxruntime.get_available_providers())
        except Exception as error:  # ONNX Runtime raises its own error classes
            raise InputError(f"{path} is not a loadable ONNX model ({str(error).splitlines()[0]})") from None
        ports = session.get_inputs(), session.get_outputs()
        shapes = [[d if isinstance(d, int) else None for d in port[0].shape] if port else [] for port in ports]
        self._graph = [i.name for i in ports[0]], [o.name for o in ports[1]], shapes[0], shapes[1]
        self.logits = self._graph[1][:1] == [OUTPUT_NAME]
        self._session = session
        return session.get_modelmeta().custom_metadata_map

    def _onnxruntime_options(self):
        import onnxruntime

        options = onnxruntime.SessionOptions()
        if self._threads:
            options.intra_op_num_threads = self._threads
        return options

    def _read_openvino(self, path: Path) -> dict:
        if not importlib.util.find_spec("openvino"):
            raise InputError("--backend openvino needs the openvino package (pip install openvino)")
        openvino = import_openvino()
        if path.suffix == ".xml" and not path.with_suffix(".bin").is_file():
            raise InputError(
                f"{path.with_suffix('.bin')}, the weights of {path.name}, is missing: keep the .xml and "
                ".bin that egotrav export wrote side by side"
            )
        self._core = openvino.Core()
        try:
            if path.suffix == ".onnx":  # its ONNX reader alone: read_model would try every format's on a bad file
                reader = openvino.frontend.FrontEndManager().load_by_framework("onnx")
                self._network = reader.convert(reader.load(str(path)))
            else:
                self._network = self._core.read_model(str(path))
        except Exception as error:  # OpenVINO raises RuntimeError with a multi-line report; its last line says why
            kind = "ONNX" if path.suffix == ".onnx" else "OpenVINO IR"
            raise InputError(f"{path} is not a loadable {kind} model ({str(error).strip().splitlines()[-1]})") from None

        def names(ports) -> list[str]:  # a tensor may have several names, or none
            known = (INPUT_NAME, *OUTPUT_NAMES)
            return [next((n for n in known if n in p.get_names()), min(p.get_names(), default="")) for p in ports]

        def shape(ports) -> list:
            found = ports[0].get_partial_shape() if ports else None
            return [d.get_length() if d.is_static else None for d in found] if found and found.rank.is_static else []

        ports = self._network.inputs, self._network.outputs
        self._graph = names(ports[0]), names(ports[1]), shape(ports[0]), shape(ports[1])
        self.logits = self._graph[1][:1] == [OUTPUT_NAME]
        info = self._network.get_rt_info()  # an ONNX file's metadata, also in IR converted from it, is under framework
        info = info["framework"] if "framework" in info else {}
        return {key: info[key].astype(str) for key in (PREPROCESSING_KEY, PRECISION_KEY) if key in info}

    def _select(self, path: Path, backend: str, precision: str) -> None:
        """Serve with `backend` at `precision`: loads that backend's reader of the file where not yet loaded."""
        if backend == "onnxruntime" and not hasattr(self, "_session"):
            self._load_onnxruntime(path)
        if backend == "openvino" and not hasattr(self, "_network"):
            self._read_openvino(path)
        self.backend, self.precision, self._compiled = backend, precision, {}
        self._compile = self._onnxruntime_compiler(path) if backend == "onnxruntime" else self._openvino_compiler()
        self._infer = self._compile(None) if self.static_shapes == 0 else self._infer_static

    def _select_fastest(self, path: Path, candidates: list[tuple[str, str]]) -> None:
        """Serve with the candidate (backend, precision) that ran a frame at the training size fastest, read
        from the model's AutoChoice or measured now (the winner keeps the network it compiled)."""
        cache = AutoChoice(path, candidates, self._threads)
        known = cache.read()
        if known in candidates:
            self._select(path, *known)
            return
        pixels = np.zeros((1, 3, self.image_size, round(self.image_size * AUTO_ASPECT)), np.float32)
        served, runs = {}, {}
        for candidate in candidates:
            self._select(path, *candidate)
            self._infer(pixels)  # compiles the size and warms it up
            served[candidate] = self._compile, self._compiled, self._infer
            runs[candidate] = self._compiled.get(pixels.shape, self._infer)  # this candidate's network itself
        times: dict[tuple[str, str], list[float]] = {candidate: [] for candidate in candidates}
        for _ in range(AUTO_PASSES - 1):
            for candidate, run in runs.items():
                time.sleep(AUTO_PAUSE_S)
                began = time.perf_counter()
                run(pixels)
                times[candidate].append(1000 * (time.perf_counter() - began))
        milliseconds = {" ".join(c): round(statistics.median(values), 2) for c, values in times.items()}
        best = min(candidates, key=lambda candidate: milliseconds[" ".join(candidate)])
        (self.backend, self.precision), (self._compile, self._compiled, self._infer) = best, served[best]
        cache.write(best, milliseconds)

    def _infer_static(self, pixels: np.ndarray) -> np.ndarray:
        """Run the network compiled for this input size, compiling it on first sight; the least recently used
        size beyond `static_shapes` is dropped."""
        shape = pixels.shape
        infer = self._compiled.pop(shape, None) or self._compile(shape)
        self._compiled[shape] = infer  # the dict keeps insertion order: most recently used last
        if len(self._compiled) > self.static_shapes:
            del self._compiled[next(iter(self._compiled))]
        return infer(pixels)

    def _onnxruntime_compiler(self, path: Path):
        """A function from an input shape to an inference function: a session with the input's free dimensions
        (batch, height, width) fixed to it, or for None the loaded dynamic session."""
        import onnxruntime

        session = self._session
        free = {index: name for index, name in enumerate(session.get_inputs()[0].shape) if isinstance(name, str)}
        providers = session.get_providers()

        def compile(shape):
            static = session
            if shape is not None:
                options = self._onnxruntime_options()
                for index, name in free.items():
                    options.add_free_dimension_override_by_name(name, shape[index])
                static = onnxruntime.InferenceSession(str(path), options, providers=providers)
            return lambda pixels: static.run(None, {"pixel_values": pixels})[0]

        return compile

    def _openvino_compiler(self):
        """A function from an input shape to an inference function: the network reshaped to it (None: as read,
        dynamic) and compiled for latency, one stream."""
        # int8 networks keep some layers in float: those run at bf16 where the CPU has it natively
        bf16 = self.precision == "bf16" or (self.precision == "int8" and native_bf16())
        config = {
            "PERFORMANCE_HINT": "LATENCY",
            "NUM_STREAMS": "1",
            "INFERENCE_PRECISION_HINT": "bf16" if bf16 else "f32",
            **openvino_cache(),
        }
        if self._threads:
            config["INFERENCE_NUM_THREADS"] = self._threads

        def compile(shape):
            network = self._network
            if shape is not None:
                network = network.clone()
                network.reshape(list(shape))
            request = self._core.compile_model(network, "CPU", config).create_infer_request()
            return lambda pixels: request.infer({0: pixels})[0]

        return compile

    def predict(self, frame_bgr: np.ndarray) -> np.ndarray:
        """H x W float32 traversability in [0, 1] for a BGR uint8 frame of any size."""
        if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3:
            raise InputError(
                f"a frame must be an H x W x 3 BGR image, not {getattr(frame_bgr, 'shape', type(frame_bgr))}"
            )
        pixels = preprocess(frame_bgr, self.image_size, self.mean, self.std, self.channels)[None]
        output = np.asarray(self._infer(pixels), np.float32)[0, 0]
        height, width = frame_bgr.shape[:2]
        if self.logits:
            return logits_to_frame(output, height, width)
        return cv2.resize(output, (width, height), interpolation=cv2.INTER_LINEAR).clip(0, 1).astype(np.float32)
