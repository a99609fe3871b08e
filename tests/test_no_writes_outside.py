"""Every verb writes inside its --out folder and egotrav's cache, nowhere else: no runtime telemetry (ONNX
Runtime's device id, OpenVINO's client id) in the home folder, no COLMAP log in the temporary folder, nothing
in the working folder. The verbs run one after another in one fresh interpreter whose HOME, TMPDIR and
working folder lie in a scratch folder (and then the review page, in a process of its own); every file that
appears there outside the outputs fails the test."""

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from egotrav.synthetic import SyntheticWalk

#: What a verb may leave outside its --out folder: egotrav's cache (OpenVINO's compiled models, torch's
#: compiler cache folder) and matplotlib's (the list of installed fonts, made once; its configuration folder).
ALLOWED = ("home/.cache/egotrav", "home/.cache/matplotlib", "home/.config/matplotlib")

RUN_VERBS = """
import json, sys, time
from egotrav.cli import main
for args in json.loads(sys.argv[1]):
    sys.argv, started = ["egotrav", *args], time.perf_counter()
    try:
        main()
    except SystemExit as stop:
        if stop.code not in (0, None):
            raise SystemExit(f"egotrav {' '.join(args)} ended with {stop.code}")
    print(f"{args[0]}: {time.perf_counter() - started:.1f} s", file=sys.__stdout__, flush=True)
"""


def review_once(dataset: Path, cwd: Path, env: dict) -> None:
    """`egotrav review DATASET` in its own process: one decision posted from its page's origin, then stopped."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    url = f"http://127.0.0.1:{port}"
    server = subprocess.Popen([sys.executable, "-m", "egotrav.cli", "review", dataset, "--port", str(port)], cwd=cwd,
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(150):
            try:
                with urllib.request.urlopen(f"{url}/api/dataset", timeout=2) as answer:
                    sample = json.loads(answer.read())["samples"][0]["id"]
                break
            except OSError:
                assert server.poll() is None, server.stderr.read()
                time.sleep(0.2)
        request = urllib.request.Request(f"{url}/api/decision", json.dumps({"id": sample, "decision": "kept"}).encode(),
                                         {"Content-Type": "application/json", "Origin": url})
        with urllib.request.urlopen(request, timeout=5) as answer:
            assert answer.status == 200
    finally:
        server.terminate()
        server.wait(timeout=10)


def files(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


def test_the_verbs_write_nothing_outside_their_output(tmp_path, data_dir, synthetic_dataset):
    walk = SyntheticWalk(duration=3.0, fps=5.0).write(tmp_path / "walk")
    scratch = tmp_path / "scratch"
    out = scratch / "out"
    for folder in ("home", "tmp", "cwd"):
        (scratch / folder).mkdir(parents=True)
    recording = [walk / "images", "--trajectory", walk / "trajectory.tum", "--calib", walk / "camera.yaml",
                 "--times", walk / "times.txt", "--height", 1.36]
    rgbd = data_dir / "kitti_depth"
    plan = tmp_path / "plan.yaml"
    plan.write_text(f"recordings:\n  - {{path: {walk / 'images'}, times: {walk / 'times.txt'}, calib: "
                    f"{walk / 'camera.yaml'}, height: 1.36, select: 'every:5'}}\n")
    verbs = [
        ["poses", walk / "images", "--times", walk / "times.txt", "--calib", walk / "camera.yaml", "--height", 1.36,
         "--out", out / "poses"],
        ["footsteps", *recording, "--out", out / "footsteps" / "footsteps.jsonl"],
        ["campaign", plan, "--out", out / "campaign"],
        ["annotate", *recording, "--select", "every:5", "--out", out / "dataset"],
        ["prompt", walk / "images" / "000000.png", "--points", "100,200", "--out", out / "prompt" / "mask.png"],
        ["telemetry", data_dir / "gopro_max_walk" / "max-heromode.mp4", "--out", out / "telemetry"],
        ["train", synthetic_dataset, "--out", out / "run", "--epochs", 1, "--image-size", 64],
        ["export", out / "run", "--out", out / "export" / "model.onnx", "--format", "openvino"],
        ["predict", out / "export" / "model.onnx", walk / "images", "--out", out / "predict", "--backend", "onnxruntime"],
        ["predict", out / "export" / "model.xml", walk / "images", "--out", out / "predict_ir", "--backend", "openvino"],
        ["labels", "convert", data_dir / "camvid", out / "labelled", "--classes", "camvid"],
        ["evaluate", out / "export" / "model.onnx", "--data", out / "labelled", "--out", out / "evaluate"],
        ["map", rgbd, "--calib", rgbd / "intrinsics.txt", "--depth-scale", 256, "--size", 20, "--resolution", 0.2,
         "--traversability", rgbd / "traversability", "--out", out / "map"],
        ["navigate", "--map", out / "map", "--goal", "3,0", "--out", out / "plan"],
    ]
    inputs = {folder: files(folder) for folder in (walk, synthetic_dataset, data_dir)}
    # The settings egotrav makes for itself on import are left for the fresh interpreter to make.
    env = {name: value for name, value in os.environ.items()
           if not name.startswith(("XDG_", "ORT_", "OPENVINO_", "TORCHINDUCTOR_"))}
    env |= {"HOME": str(scratch / "home"), "TMPDIR": str(scratch / "tmp"), "TMP": str(scratch / "tmp"),
            "TEMP": str(scratch / "tmp"), "PYTHONPATH": os.pathsep.join(map(str, sys.path))}
    result = subprocess.run([sys.executable, "-c", RUN_VERBS, json.dumps([[str(a) for a in v] for v in verbs])],
                            cwd=scratch / "cwd", env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    print(result.stdout)
    assert (out / "plan").is_dir() and (out / "predict_ir" / "predict.json").is_file()
    review_once(out / "dataset", scratch / "cwd", env)
    assert (out / "dataset" / "review.jsonl").is_file()
    elsewhere = [name for name in map(str, (p.relative_to(scratch) for p in scratch.rglob("*")))
                 if name not in ("home", "tmp", "cwd") and not any(name == place or name.startswith(f"{place}/")
                                                                  or place.startswith(f"{name}/") for place in ("out", *ALLOWED))]
    assert not elsewhere, f"written outside --out (files or folders): {sorted(elsewhere)}"
    assert {folder: files(folder) for folder in inputs} == inputs, "an input was changed"
