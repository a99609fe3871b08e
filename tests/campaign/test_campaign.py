"""egotrav campaign on tiny recordings: a 4 s synthetic walk (labelled) and a file that is no video (left out);
resuming after kill -9 at several points; on Ray the same bytes, and the walk in two chunks under a profile
whose reprojection limit no reconstruction meets (left out for its failed check, labelled once accepted); the
report in a browser. A poses run of the walk takes about 12 s of CPU (about 20 s in chunks): four runs in all."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from egotrav.campaign.run import KILL_POINT, run_campaign
from egotrav.synthetic import SyntheticWalk
from egotrav.train.data import list_samples, training_recordings

from ..review.test_review import CHROMIUM, CHROMIUM_FLAGS

#: Two chunks of the 4 s walk, and a reprojection limit no reconstruction meets: a check that fails. The
#: global mapper is named, as `auto` ends with it here after three incremental attempts. (`auto` once kept an
#: incremental mapping of chunk 000 whose path was 35.7 m, the walk being 4.5 m, beside other work: the
#: mapper's judge had taken the global reconstruction for a freed incremental one, see tests/poses/test_sfm.py.)
STRICT = {"poses": {"chunk_seconds": 3.4, "chunk_overlap_seconds": 3.0, "max_reprojection_error_px": 0.01,
                    "mapper": "global"}}


def walk_entry(folder: Path, name: str, **settings) -> dict:
    return {"path": str(folder / "images"), "name": name, "times": str(folder / "times.txt"),
            "calib": str(folder / "camera.yaml"), "height": 1.36, "select": "every:2", **settings}


def write_plan(path: Path, recordings: list[dict]) -> Path:
    path.write_text(yaml.safe_dump({"recordings": recordings}))
    return path


def campaign(plan: Path, out: Path, kill: str | None = None, *more) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != KILL_POINT}
    if kill:
        env[KILL_POINT] = kill
    return subprocess.run([sys.executable, "-m", "egotrav.cli", "campaign", str(plan), "--out", str(out), *more],
                          capture_output=True, text=True, env=env)


def kill_at_first_sample(plan: Path, out: Path) -> tuple[int, int]:
    """The campaign killed (-9) as soon as its walk's dataset has a sample: its exit status and the samples
    it had."""
    process = subprocess.Popen([sys.executable, "-m", "egotrav.cli", "campaign", str(plan), "--out", str(out)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    manifest = out / "datasets/walk/manifest.jsonl"
    while process.poll() is None and not (manifest.is_file() and manifest.read_text().count("\n") >= 1):
        time.sleep(0.02)
    process.kill()
    process.wait()
    return process.returncode, manifest.read_text().count("\n")


def record(out: Path) -> dict:
    return {r["name"]: r for r in json.loads((out / "campaign.json").read_text())["recordings"]}


def samples(dataset: Path) -> dict:
    """A dataset's samples and skips as they were recorded (less where the campaign folder is: the points'
    path), and its label files' bytes."""
    lines = {name: [json.loads(line) for line in (dataset / name).read_text().splitlines()]
             for name in ("manifest.jsonl", "skips.jsonl")}
    for line in lines["manifest.jsonl"] + lines["skips.jsonl"]:
        line["scene_inputs"]["points"].pop("path")
    return {**lines, "labels": {p.name: p.read_bytes() for p in sorted((dataset / "labels").glob("*.png"))}}


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    return SyntheticWalk(duration=4.0, fps=5.0).write(tmp_path_factory.mktemp("walk"))


@pytest.fixture(scope="module")
def finished(walk, tmp_path_factory):
    """The campaign run once through the command: its folder, plan and result."""
    root = tmp_path_factory.mktemp("campaign")
    (root / "broken.mp4").write_bytes(b"\x00\x01 not a video" * 100)
    plan = write_plan(root / "plan.yaml", [walk_entry(walk, "walk"), {"path": "broken.mp4"}])
    return root / "out", plan, campaign(plan, root / "out")


def test_a_bad_recording_is_left_out_with_its_reason_and_the_exit_status_says_so(finished):
    out, _, result = finished
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    final = result.stderr.strip().splitlines()[-1]
    assert final.startswith("egotrav: 1 of 2 recordings left out") and "broken (" in final
    entries = record(out)
    assert [entries[n]["status"] for n in ("walk", "broken")] == ["labelled", "left out"]
    assert entries["walk"]["reason"] is None
    assert "not a readable video" in entries["broken"]["reason"] and entries["broken"]["reason"] in final
    assert not (out / "datasets/broken").exists()


def test_each_recording_has_its_figures_and_a_dataset_named_after_it(finished):
    out, _, _ = finished
    entry = record(out)["walk"]
    assert (entry["poses"], entry["dataset"]) == ("poses/walk", "datasets/walk")
    assert entry["duration_s"] == pytest.approx(3.8) and entry["keyframes"] == 20
    assert entry["registered_fraction"] == 1.0 and entry["checks"]["camera_height"] is True
    dataset = samples(out / "datasets/walk")
    assert entry["labels_written"] == len(dataset["manifest.jsonl"]) >= 3
    assert sum(entry["labels_skipped"].values()) == len(dataset["skips.jsonl"])
    histogram = entry["confidence_histogram"]
    assert sum(histogram["counts"]) + histogram["without_confidence"] == entry["labels_written"]
    assert set(entry["seconds"]) == {"poses", "annotate"}
    totals = json.loads((out / "campaign.json").read_text())["totals"]
    assert (totals["recordings"], totals["labelled"], totals["left_out"]) == (2, 1, 1)
    assert totals["labels_written"] == entry["labels_written"] and totals["duration_s"] == pytest.approx(3.8)


def test_training_reads_the_campaign_folder_by_recording(finished):
    out, _, _ = finished
    rows = [json.loads(line) for line in (out / "datasets/walk/metadata.jsonl").read_text().splitlines()]
    assert rows and {row["recording"] for row in rows} == {"walk"}
    recordings, left_out = training_recordings([out])
    assert [r.name for r in recordings] == ["walk"] and "broken" in left_out
    names = [sample.name for sample in list_samples([out])[0]]
    assert len(names) == len(rows) and all(name.startswith("walk/") for name in names)


def test_the_same_command_redoes_nothing(finished):
    out, plan, _ = finished
    logs = sorted(out.glob("poses/*/colmap/colmap.log"))
    stamps = [log.stat().st_mtime_ns for log in logs]
    before = (out / "datasets/walk/manifest.jsonl").stat().st_mtime_ns
    again = campaign(plan, out)
    assert again.returncode == 1 and len(logs) == 1 and [log.stat().st_mtime_ns for log in logs] == stamps
    assert (out / "datasets/walk/manifest.jsonl").stat().st_mtime_ns == before
    assert not [line for line in again.stderr.splitlines() if re.search(r"\] \S+: (poses|annotate)$", line)]


def test_a_kill_at_any_stage_then_the_same_command_loses_and_duplicates_no_sample(finished, walk, tmp_path):
    out, _, _ = finished
    (tmp_path / "broken.mp4").write_bytes(b"\x00\x01 not a video" * 100)
    plan = write_plan(tmp_path / "plan.yaml", [walk_entry(walk, "walk"), {"path": "broken.mp4"}])
    # In order: right after the walk's poses were recorded, once its first labels were written (prompts go in
    # batches of 4 of its 10 frames), after its labels were written but before they were recorded, and after
    # the bad file failed but before that was recorded; each run is the same command.
    # A recording is offered to training only once its labels are recorded.
    for point, walk_status in (("walk:poses:recorded", "left out"), ("first sample", "left out"),
                               ("walk:annotate", "left out"), ("broken:poses", "labelled")):
        if point == "first sample":
            status, written = kill_at_first_sample(plan, tmp_path / "out")
            assert status == -9 and written >= 1
        else:
            killed = campaign(plan, tmp_path / "out", point)
            assert killed.returncode == -9, (point, killed.stderr)
        entries = record(tmp_path / "out")
        assert (entries["walk"]["status"], entries["broken"]["status"]) == (walk_status, "left out")
        assert entries["broken"]["reason"].startswith("not labelled yet")
    done = campaign(plan, tmp_path / "out")
    assert done.returncode == 1
    resumed, whole = samples(tmp_path / "out/datasets/walk"), samples(out / "datasets/walk")
    ids = [r["id"] for r in resumed["manifest.jsonl"] + resumed["skips.jsonl"]]
    assert len(ids) == len(set(ids))
    assert written < len(whole["manifest.jsonl"])  # the kill came before the walk's last sample
    assert resumed == whole
    entries = record(tmp_path / "out")
    assert entries["walk"]["status"] == "labelled" and entries["broken"]["status"] == "left out"


def test_a_recording_whose_poses_process_dies_is_left_out_and_the_others_go_on(walk, tmp_path):
    """Each recording's poses run in a process of its own (COLMAP's memory then goes back after each); one
    that dies is that recording's failure, tried again by the next run, not the campaign's."""
    (tmp_path / "broken.mp4").write_bytes(b"\x00\x01 not a video" * 100)
    plan = write_plan(tmp_path / "plan.yaml", [walk_entry(walk, "walk"), {"path": "broken.mp4"}])
    died = campaign(plan, tmp_path / "out", "walk:poses:process")
    assert died.returncode == 1 and "Traceback" not in died.stderr, died.stderr
    walk_poses = record(tmp_path / "out")["walk"]["stages"]["poses"]
    assert walk_poses["error"] == "the process making walk's poses died (out of memory, or killed)"
    assert not walk_poses["finished"]  # so the same command tries it again
    assert "not a readable video" in record(tmp_path / "out")["broken"]["reason"]


def test_ray_gives_the_same_bytes_and_a_failed_check_is_left_out_until_accepted(finished, walk, tmp_path):
    """On Ray, the walk, and the walk in two chunks (Ray tasks of the poses task) under a profile whose
    reprojection limit no reconstruction meets; then, accepted, the latter is labelled, its poses kept."""
    import ray

    out, _, _ = finished
    (tmp_path / "strict.yaml").write_text(yaml.safe_dump(STRICT))
    recordings = [walk_entry(walk, "walk"), walk_entry(walk, "strict", profile=str(tmp_path / "strict.yaml"))]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        result = run_campaign(write_plan(tmp_path / "plan.yaml", recordings), tmp_path / "ray", backend="ray")
    finally:
        ray.shutdown()
    walk_result, strict = result.recordings
    assert walk_result.status == "labelled"
    assert samples(tmp_path / "ray/datasets/walk") == samples(out / "datasets/walk")
    assert (tmp_path / "ray/poses/walk/trajectory.tum").read_bytes() == (out / "poses/walk/trajectory.tum").read_bytes()
    assert strict.status == "left out" and "chunk 001 reprojection_error" in strict.reason
    junctions = json.loads((tmp_path / "ray/poses/strict/poses.json").read_text())["junctions"]
    assert strict.checks["chunk 000 reprojection_error"] is False
    assert strict.checks["junction 000-001"], junctions  # the residual, shared keyframes and scales, if not
    assert not (tmp_path / "ray/datasets/strict").exists()

    log = tmp_path / "ray/poses/strict/chunks/001/colmap/colmap.log"
    stamp = log.stat().st_mtime_ns
    recordings[1]["accept_failed_checks"] = True
    accepted = campaign(write_plan(tmp_path / "accepted.yaml", recordings), tmp_path / "ray")
    assert accepted.returncode == 0, accepted.stderr
    assert log.stat().st_mtime_ns == stamp
    assert record(tmp_path / "ray")["strict"]["status"] == "labelled"
    chunked, whole = samples(tmp_path / "ray/datasets/strict")["labels"], samples(out / "datasets/walk")["labels"]
    assert chunked.keys() == whole.keys()
    for name in whole:  # the chunks' geometry is the whole walk's to within a pixel or so
        a, b = (cv2.imdecode(np.frombuffer(labels[name], np.uint8), cv2.IMREAD_GRAYSCALE) > 127
                for labels in (chunked, whole))
        assert (a & b).sum() / (a | b).sum() > 0.9, name


def test_the_report_shows_every_recording_in_a_browser(finished, tmp_path):
    if not CHROMIUM.is_file():
        pytest.skip(f"{CHROMIUM} is absent: apt-get install chromium (as .ci/run does) to test the report")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed: pip install -e '.[dev]'")
    out, _, _ = finished
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch_persistent_context(
            tmp_path / "profile", executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page()
            page.goto((out / "report.html").as_uri())
            tables = page.locator("table")
            sync_api.expect(tables).to_have_count(2)
            rows = tables.nth(0).locator("tr")
            sync_api.expect(rows).to_have_count(3)  # the header and two recordings
            sync_api.expect(rows.nth(1)).to_contain_text("walk")
            sync_api.expect(rows.nth(1)).to_contain_text("labelled")
            sync_api.expect(rows.nth(1)).to_contain_text("passed")
            left_out = tables.nth(1).locator("tr")
            sync_api.expect(left_out).to_have_count(2)
            sync_api.expect(left_out.nth(1)).to_contain_text("not a readable video")
            sync_api.expect(page.locator("p").first).to_contain_text("1 labelled, 1 left out")
        finally:
            browser.close()
