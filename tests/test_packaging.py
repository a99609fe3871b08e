"""The wheel a user installs with pip: built from a copy of the source, installed into a clean virtual
environment (the dependencies come from the development environment), and run on a command that needs the
shipped class maps, so a file missing from the package data fails here and not on a user's machine. And
the robot's install: the `robot` extra alone, from the package index at the lock file's versions, runs
predict, map and navigate with no torch."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The environment for the installed egotrav: without a PYTHONPATH that would put the checkout first.
INSTALLED = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
#: What a robot must not need to install.
HEAVY = ("torch", "transformers", "ray", "pycolmap", "tensorboard", "kornia", "nncf", "onnx")
#: A bound on the robot's environment, in MB of files: issue 23's goal. Measured 573 MB (OpenVINO 178, OpenCV
#: 172, ONNX Runtime 73, numpy 59, pillow 21, OMPL 16); 895 MB while SciPy (142), PyAV (137) and matplotlib
#: (75 with its fonts) were in the core.
ROBOT_ENVIRONMENT_MB = 600


def build_wheel(tmp_path: Path) -> Path:
    source = tmp_path / "source"  # building in a copy leaves no build/ folder in the checkout
    shutil.copytree(ROOT / "src", source / "src", ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "--wheel-dir", str(tmp_path / "dist"), str(source)], check=True)
    return next((tmp_path / "dist").glob("egotrav-*.whl"))


def test_the_wheel_carries_its_shipped_files(tmp_path, data_dir):
    wheel = build_wheel(tmp_path)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    site = Path(subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # The dependencies from this environment, after the wheel's own files (a .pth line adds a path; the
    # editable install's finder there is not loaded, since .pth files inside an added path are not read).
    (site / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps",
                    str(wheel)], check=True)

    where = subprocess.run([python, "-c", "import egotrav; print(egotrav.__file__)"], capture_output=True,
                           text=True, check=True, env=INSTALLED).stdout.strip()
    assert Path(where).is_relative_to(site), where  # the installed wheel, not the checkout
    result = subprocess.run([venv / "bin" / "egotrav", "labels", "convert", data_dir / "camvid", tmp_path / "out",
                             "--classes", "camvid"], capture_output=True, text=True, env=INSTALLED)
    assert result.returncode == 0, result.stderr
    assert len(list((tmp_path / "out" / "labels").glob("*.png"))) == 5
    listed = subprocess.run([python, "-c", "from importlib.resources import files; r = files('egotrav');"
                             "print(sorted(str(p.relative_to(r)) for p in r.rglob('*.yaml')))"],
                            capture_output=True, text=True, check=True, env=INSTALLED).stdout
    for shipped in ("configs/urban.yaml", "configs/classmaps/mapillary.yaml", "configs/heuristics/ade20k.yaml",
                    "configs/labelmaps/camvid.yaml"):
        assert shipped in listed, listed
    assert (Path(where).parent / "review" / "static").is_dir()


def tiny_onnx(path: Path) -> Path:
    """An estimator as `egotrav export` writes one (input, output and metadata), a 1x1 convolution that calls
    green pixels traversable: a few hundred bytes instead of Segformer's 15 MB."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    weight = numpy_helper.from_array(np.array([[[[0.0]], [[4.0]], [[0.0]]]], np.float32), "weight")
    bias = numpy_helper.from_array(np.array([-1.0], np.float32), "bias")
    graph = helper.make_graph(
        [helper.make_node("Conv", ["pixel_values", "weight", "bias"], ["logits"])], "tiny",
        [helper.make_tensor_value_info("pixel_values", TensorProto.FLOAT, [1, 3, "height", "width"])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 1, "height", "width"])], [weight, bias])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=8)
    model.metadata_props.add(key="egotrav_preprocessing", value=json.dumps({"image_size": 64}))
    model.metadata_props.add(key="egotrav_precision", value="fp32")
    onnx.save(model, str(path))
    return path


@pytest.mark.index
def test_the_robot_extra_alone_runs_predict_map_and_navigate_without_torch(tmp_path, data_dir):
    venv, wheel = tmp_path / "robot", build_wheel(tmp_path)
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python, pip = venv / "bin" / "python", [sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python")]
    if subprocess.run([*pip, "index", "versions", "ompl"], capture_output=True).returncode:
        pytest.skip("the package index cannot be reached to install the robot extra")
    subprocess.run([*pip, "install", "--quiet", "--no-compile", "-c", str(ROOT / "requirements.lock"),
                    f"egotrav[robot] @ {wheel.as_uri()}"], check=True)
    found = subprocess.run([python, "-c", "import importlib.util, sys; print([m for m in sys.argv[1:] if "
                            "importlib.util.find_spec(m)])", *HEAVY], capture_output=True, text=True, check=True,
                           env=INSTALLED)
    assert found.stdout.strip() == "[]", found.stdout
    size_mb = sum(p.stat().st_size for p in venv.rglob("*") if p.is_file() and not p.is_symlink()) / 1e6
    print(f"the robot environment: {size_mb:.0f} MB")
    assert size_mb < ROBOT_ENVIRONMENT_MB

    egotrav, model, rgbd = venv / "bin" / "egotrav", tiny_onnx(tmp_path / "model.onnx"), data_dir / "kitti_depth"
    for verb in (["predict", model, data_dir / "gopro_max_walk" / "labels" / "images", "--out", tmp_path / "pred",
                  "--backend", "onnxruntime"],
                 ["map", rgbd, "--calib", rgbd / "intrinsics.txt", "--depth-scale", 256, "--up", "ground", "--size", 30,
                  "--resolution", 0.1, "--model", model, "--backend", "onnxruntime", "--out", tmp_path / "map"],
                 ["navigate", "--map", tmp_path / "map", "--goal", "14,8", "--out", tmp_path / "plan"]):
        result = subprocess.run([egotrav, *map(str, verb)], capture_output=True, text=True, env=INSTALLED)
        assert result.returncode == 0, f"egotrav {verb[0]}: {result.stderr}"
    assert len(list((tmp_path / "pred").glob("*.png"))) == 2
    assert (tmp_path / "map" / "map.npz").is_file() and (tmp_path / "plan" / "path.csv").is_file()
