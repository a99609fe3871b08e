"""The review page in a real headless Chromium (Debian's, driven by Playwright), and its server's refusals."""

import json
import subprocess
import sys
import urllib.error
import urllib.request
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.io.dataset import DatasetWriter, write_png
from egotrav.review import ReviewServer, decisions, run_review
from egotrav.synthetic import SyntheticWalk

CHROMIUM = Path("/usr/bin/chromium")
#: Without these Chromium keeps calling home, and the closed network here refuses it many times a second.
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]
#: One sample has no confidence: it sorts last.
CONFIDENCES = {"frame_000000": 0.9, "frame_000001": 0.2, "frame_000002": None, "frame_000003": 0.6}


@pytest.fixture
def dataset(tmp_path) -> Path:
    """Four synthetic samples with masks, footsteps and confidences, and one skipped frame."""
    root = tmp_path / "dataset"
    walk = SyntheticWalk(duration=1.0, fps=4, width=160, height=120)
    writer = DatasetWriter(root)
    (root / "masks").mkdir()
    for index, t in enumerate(walk.frame_times):
        sample_id = f"frame_{index:06d}"
        frame = walk.render(t)
        steps = [[80.0, 110.0 - 10 * k] for k in range(5)]
        record = {"frame": index, "timestamp": float(t), "footsteps": steps, "prompts": steps[::2], "rule": "test"}
        if CONFIDENCES[sample_id] is not None:
            record |= {"confidence": CONFIDENCES[sample_id], "confidence_signals": {"agreement": 0.5}}
        write_png(root / "masks" / f"{sample_id}.png", (frame.traversability > 0.5).astype(np.uint8) * 255)
        writer.add(sample_id, frame.rgb, frame.traversability, record)
    writer.skip("frame_000004", "no pose", {"frame": 4})
    return root


def listing(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


def test_the_page_saves_keyboard_decisions_and_shows_them_after_a_reload(dataset, tmp_path):
    if not CHROMIUM.is_file():
        pytest.skip(f"{CHROMIUM} is absent: apt-get install chromium (as .ci/run does) to test the review page")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed: pip install -e '.[dev]'")
    before = listing(dataset)
    with ReviewServer(dataset, port=0) as server, sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch_persistent_context(
            tmp_path / "profile", executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page()
            page.goto(server.url)
            rows = page.locator("#list li")
            sync_api.expect(rows).to_have_count(4)  # the samples; the skipped frame is filtered out by default
            assert [row.get_attribute("data-id") for row in rows.all()] == [
                "frame_000001", "frame_000003", "frame_000000", "frame_000002"]
            sync_api.expect(page.locator("#title")).to_have_text("frame_000001")
            page.keyboard.press("r")  # rejects the least confident sample and moves on
            sync_api.expect(page.locator("#title")).to_have_text("frame_000003")
            page.keyboard.press("k")
            sync_api.expect(page.locator("#title")).to_have_text("frame_000000")
            sync_api.expect(page.locator("#status")).to_have_text("saved: frame_000003 kept")

            page.reload()
            sync_api.expect(page.locator("#counts")).to_contain_text("4 samples · 1 kept · 1 rejected · 2 to review")
            sync_api.expect(rows.nth(0)).to_have_attribute("data-decision", "rejected")
            sync_api.expect(rows.nth(1)).to_have_attribute("data-decision", "kept")
            sync_api.expect(rows.nth(2)).to_have_attribute("data-decision", "")

            page.locator("#show").select_option("reason:no pose")
            sync_api.expect(rows).to_have_count(1)
            sync_api.expect(page.locator("#details")).to_contain_text("Skipped, no sample: no pose")
            page.locator("#show").select_option("samples")
            page.locator("#low").fill("0.5")
            sync_api.expect(rows).to_have_count(2)  # 0.6 and 0.9; the sample without a confidence drops out
        finally:
            browser.close()

    saved = [json.loads(line) for line in (dataset / "review.jsonl").read_text().splitlines()]
    assert [(s["id"], s["decision"]) for s in saved] == [("frame_000001", "rejected"), ("frame_000003", "kept")]
    assert all(datetime.fromisoformat(s["time"]).tzinfo is not None for s in saved)
    assert decisions(dataset) == {"frame_000001": "rejected", "frame_000003": "kept"}
    after = listing(dataset)
    # The lock file is the dataset's own (annotate holds it too); review.jsonl is the only file written.
    assert set(after) - set(before) <= {"review.jsonl", ".egotrav.lock"}
    assert {name: after[name] for name in before} == before


def test_only_manifest_ids_are_served(dataset):
    with ReviewServer(dataset, port=0) as server:
        def status(path: str, body: dict | None = None) -> int:
            request = urllib.request.Request(server.url + path, data=body and json.dumps(body).encode(),
                                             headers={"Content-Type": "application/json"})
            try:
                with urllib.request.urlopen(request) as response:
                    return response.status
            except urllib.error.HTTPError as error:
                return error.code

        assert status("files/images/frame_000001.png") == 200
        assert status("files/images/frame_000099.png") == 404
        assert status("files/images/frame_000004.png") == 404  # skipped: no sample
        assert status("files/images/..%2Fmanifest.jsonl") == 404
        assert status("files/../manifest.jsonl") == 404
        assert status("files/config/frame_000001.png") == 404
        assert status("api/decision", {"id": "frame_000099", "decision": "kept"}) == 404
        assert status("api/decision", {"id": "frame_000001", "decision": "maybe"}) == 400
    assert not (dataset / "review.jsonl").exists()


def test_review_refuses_a_dataset_another_process_holds(dataset):
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys; from egotrav.io.lock import exclusive\n"
         f"with exclusive({str(dataset)!r}):\n    print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(InputError, match="in use by another egotrav process"):
            run_review(dataset, port=0)
    finally:
        holder.communicate("")


def test_review_refuses_a_folder_that_is_not_a_dataset(tmp_path):
    with pytest.raises(InputError, match="missing does not exist"):
        run_review(tmp_path / "missing", port=0)
    assert not (tmp_path / "missing").exists()
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="manifest.jsonl"):
        run_review(tmp_path / "empty", port=0)
    assert not list((tmp_path / "empty").iterdir())


def test_decisions_tolerate_a_missing_file_but_not_a_hand_edited_line(tmp_path):
    """The page rewrites review.jsonl whole and atomically, so no kill cuts a line: a cut line or an unknown
    decision was written by hand, and training on a guess of what was meant would be wrong."""
    assert decisions(tmp_path) == {}
    good = '{"id": "a", "decision": "kept", "time": "t"}\n{"id": "b", "decision": "rejected", "time": "t"}\n'
    (tmp_path / "review.jsonl").write_text(good)
    assert decisions(tmp_path) == {"a": "kept", "b": "rejected"}
    for bad in ('{"id": "c", "dec', '{"id": "c", "decision": "REJECT"}\n'):
        (tmp_path / "review.jsonl").write_text(good + bad)
        with pytest.raises(InputError, match="review.jsonl line 3"):
            decisions(tmp_path)
