"""Every verb writes inside its --out folder and egotrav's cache, nowhere else: no runtime telemetry (ONNX
Runtime's device id, OpenVINO's client id) in the home folder, no COLMAP log in the temporary folder, nothing
in the working folder. The README test runs every verb of the README this way (tests/scratch.py); this one
runs the two whose README commands it does not run, `poses` (copied in there from a session run) and
`campaign`, then the review page in a process of its own that is sent a decision; every file that appears in
the scratch folder outside the outputs fails the test."""

import json
import urllib.request
from pathlib import Path

from egotrav.synthetic import SyntheticWalk

from .scratch import files, review_server, run_verbs, scratch_env, written_outside


def review_once(dataset: Path, cwd: Path, env: dict) -> None:
    """`egotrav review DATASET` in its own process: one decision posted from its page's origin, then stopped."""
    with review_server([dataset], cwd, env) as url:
        with urllib.request.urlopen(f"{url}/api/dataset", timeout=2) as answer:
            sample = json.loads(answer.read())["samples"][0]["id"]
        request = urllib.request.Request(f"{url}/api/decision", json.dumps({"id": sample, "decision": "kept"}).encode(),
                                         {"Content-Type": "application/json", "Origin": url})
        with urllib.request.urlopen(request, timeout=5) as answer:
            assert answer.status == 200


def test_poses_campaign_and_review_write_nothing_outside_their_output(tmp_path):
    walk = SyntheticWalk(duration=3.0, fps=5.0).write(tmp_path / "walk")
    scratch = tmp_path / "scratch"
    out = scratch / "out"
    plan = tmp_path / "plan.yaml"
    plan.write_text(f"recordings:\n  - {{path: {walk / 'images'}, times: {walk / 'times.txt'}, calib: "
                    f"{walk / 'camera.yaml'}, height: 1.36, select: 'every:5'}}\n")
    verbs = [
        ["poses", walk / "images", "--times", walk / "times.txt", "--calib", walk / "camera.yaml", "--height", 1.36,
         "--out", out / "poses"],
        ["campaign", plan, "--out", out / "campaign"],
    ]
    inputs = files(walk)
    print("\n".join(run_verbs(verbs, scratch)))
    dataset = next((out / "campaign" / "datasets").iterdir())
    review_once(dataset, scratch / "cwd", scratch_env(scratch))
    assert (out / "poses" / "trajectory.tum").is_file() and (dataset / "review.jsonl").is_file()
    elsewhere = written_outside(scratch, "out")
    assert not elsewhere, f"written outside --out: {elsewhere}"
    assert files(walk) == inputs, "an input was changed"
