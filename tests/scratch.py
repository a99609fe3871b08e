"""Verbs run one after another in one fresh interpreter whose HOME, TMPDIR and working folder lie in a scratch
folder, and what they left there outside their outputs: the README test and the writes-outside test run their
verbs this way. One interpreter imports torch and transformers once (about 10 s on a 2-core machine) instead
of once per verb."""

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: What a verb may leave outside its --out folder: egotrav's cache (OpenVINO's compiled models, torch's
#: compiler cache folder) and matplotlib's (the list of installed fonts, made once; its configuration folder).
ALLOWED = ("home/.cache/egotrav", "home/.cache/matplotlib", "home/.config/matplotlib")

#: How the runner's lines start, among the verbs' own output.
MARK = "ran egotrav "

RUN_VERBS = f"""
import json, sys, time
from egotrav.cli import main
for args in json.loads(sys.argv[1]):
    sys.argv, started = ["egotrav", *args], time.perf_counter()
    try:
        main()
    except SystemExit as stop:
        if stop.code not in (0, None):
            raise SystemExit(f"egotrav {{' '.join(args)}} ended with {{stop.code}}")
    print(f"{MARK}{{args[0]}}: {{time.perf_counter() - started:.1f}} s", file=sys.__stdout__, flush=True)
"""


def scratch_env(scratch: Path) -> dict:
    """The environment of a fresh interpreter at home in `scratch` (home/, tmp/ and cwd/ made there)."""
    for folder in ("home", "tmp", "cwd"):
        (scratch / folder).mkdir(parents=True, exist_ok=True)
    # The settings egotrav makes for itself on import are left for the fresh interpreter to make.
    env = {name: value for name, value in os.environ.items()
           if not name.startswith(("XDG_", "ORT_", "OPENVINO_", "TORCHINDUCTOR_"))}
    return env | {"HOME": str(scratch / "home"), "TMPDIR": str(scratch / "tmp"), "TMP": str(scratch / "tmp"),
                  "TEMP": str(scratch / "tmp"), "PYTHONPATH": os.pathsep.join(map(str, sys.path))}


def run_verbs(verbs: list[list], scratch: Path) -> list[str]:
    """Each of `verbs` (egotrav's arguments) in turn in one interpreter in `scratch` (see scratch_env), in
    scratch/cwd; fails on the first that ends with an error. One line per verb run: its seconds."""
    env = scratch_env(scratch)
    result = subprocess.run([sys.executable, "-c", RUN_VERBS, json.dumps([[str(a) for a in v] for v in verbs])],
                            cwd=scratch / "cwd", env=env, capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, result.stderr[-3000:]
    return [line[len(MARK):] for line in result.stdout.splitlines() if line.startswith(MARK)]


def written_outside(scratch: Path, *outputs: str) -> list[str]:
    """What lies in `scratch` outside home/, tmp/, cwd/ themselves, the `outputs` (relative to scratch) and
    ALLOWED: files or folders a verb should not have made."""
    places = (*outputs, *ALLOWED)
    names = (str(p.relative_to(scratch)) for p in scratch.rglob("*"))
    return sorted(name for name in names if name not in ("home", "tmp", "cwd") and not any(
        name == place or name.startswith(f"{place}/") or place.startswith(f"{name}/") for place in places))


def files(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under `folder` with its size and modification time: to see that an input was left alone."""
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file()}


@contextmanager
def review_server(args: list, cwd: Path, env: dict, attempts: int = 150) -> Iterator[str]:
    """`egotrav review ARGS --port P` in a process of its own on a free port of 127.0.0.1, once its page has
    answered (polled every 0.2 s, `attempts` times): its URL. Stopped on leaving."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    url = f"http://127.0.0.1:{port}"
    server = subprocess.Popen([sys.executable, "-m", "egotrav.cli", "review", *map(str, args), "--port", str(port)],
                              cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(attempts):
            try:
                with urllib.request.urlopen(f"{url}/", timeout=2) as page:
                    assert page.status == 200
                    break
            except OSError:
                assert server.poll() is None, server.stderr.read()
                time.sleep(0.2)
        else:
            raise AssertionError(f"egotrav review did not answer within {attempts * 0.2:.0f} s")
        yield url
    finally:
        server.terminate()
        server.wait(timeout=10)
