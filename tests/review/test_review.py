"""The review page in a real headless Chromium (Debian's, driven by Playwright), and its server's refusals."""

import json
import shutil
import socket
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
                                             headers={"Content-Type": "application/json", "Origin": server.url[:-1]})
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
    """The page appends each decision as one line in one write, so no kill cuts a line: a cut line or an
    unknown decision was written by hand, and training on a guess of what was meant would be wrong."""
    assert decisions(tmp_path) == {}
    good = '{"id": "a", "decision": "kept", "time": "t"}\n{"id": "b", "decision": "rejected", "time": "t"}\n'
    (tmp_path / "review.jsonl").write_text(good)
    assert decisions(tmp_path) == {"a": "kept", "b": "rejected"}
    for bad in ('{"id": "c", "dec', '{"id": "c", "decision": "REJECT"}\n'):
        (tmp_path / "review.jsonl").write_text(good + bad)
        with pytest.raises(InputError, match="review.jsonl line 3"):
            decisions(tmp_path)


def ask(server: ReviewServer, method: str, path: str, headers: dict[str, str | None] | None = None,
        body: bytes = b"", close: bool = True) -> tuple[int, dict | bytes]:
    """One raw HTTP request, headers exactly as given (None leaves a default one out): (status, answer), the
    answer parsed when it is JSON. `close=False` keeps the sending side open, as a stalling client does."""
    port = server.httpd.server_address[1]
    fields = {"Host": f"127.0.0.1:{port}", "Origin": f"http://127.0.0.1:{port}", "Content-Type": "application/json",
              "Content-Length": str(len(body)), **(headers or {})}
    head = f"{method} {path} HTTP/1.1\r\n" + "".join(f"{k}: {v}\r\n" for k, v in fields.items() if v is not None)
    with socket.create_connection(("127.0.0.1", port), timeout=10) as connection:
        connection.sendall(head.encode("latin-1") + b"\r\n" + body)
        if close:
            connection.shutdown(socket.SHUT_WR)
        answer = b""
        while chunk := connection.recv(65536):
            answer += chunk
    status_line, _, rest = answer.partition(b"\r\n")
    content = rest.partition(b"\r\n\r\n")[2]
    try:
        content = json.loads(content)
    except ValueError:
        pass
    return int(status_line.split()[1]), content


def decide(server: ReviewServer, body, **headers) -> tuple[int, dict | bytes]:
    return ask(server, "POST", "/api/decision", headers, body if isinstance(body, bytes) else json.dumps(body).encode())


def test_requests_addressed_to_another_name_are_refused(dataset):
    """DNS rebinding: a page of evil.example whose name now points at 127.0.0.1 sends Host: evil.example."""
    with ReviewServer(dataset, port=0) as server:
        port = server.httpd.server_address[1]
        for host in ("127.0.0.1", "localhost", "LOCALHOST", "[::1]"):
            assert ask(server, "GET", "/api/dataset", {"Host": f"{host}:{port}"})[0] == 200, host
        for host in ("evil.example", f"evil.example:{port}", "127.0.0.1", f"127.0.0.1:{port + 1}", "", None):
            status, answer = ask(server, "GET", "/api/dataset", {"Host": host})
            assert status == 403 and "addressed to" in answer["error"], host
        assert decide(server, {"id": "frame_000001", "decision": "kept"}, Host=f"evil.example:{port}")[0] == 403
    assert not (dataset / "review.jsonl").exists()


def test_decisions_are_taken_from_the_page_itself_only(dataset):
    with ReviewServer(dataset, port=0) as server:
        port = server.httpd.server_address[1]
        for origin in ("http://evil.example", f"http://localhost:{port}", "null", None):
            status, answer = decide(server, {"id": "frame_000001", "decision": "kept"}, Origin=origin)
            assert status == 403 and "review page itself" in answer["error"], origin
        assert not (dataset / "review.jsonl").exists()
        same = {"Host": f"localhost:{port}", "Origin": f"http://localhost:{port}"}
        assert decide(server, {"id": "frame_000001", "decision": "kept"}, **same)[0] == 200
    assert decisions(dataset) == {"frame_000001": "kept"}


def test_a_body_needs_a_length_within_the_cap_and_the_schema_of_a_decision(dataset):
    good = json.dumps({"id": "frame_000001", "decision": "kept"}).encode()
    with ReviewServer(dataset, port=0) as server:
        assert decide(server, good, **{"Content-Length": None})[0] == 411
        for length in ("-1", "abc", "1e3", "²", "0x10"):
            # The sending side stays open: a server that waited for the body would never answer.
            status, answer = ask(server, "POST", "/api/decision", {"Content-Length": length}, good, close=False)
            assert status == 400 and "Content-Length" in answer["error"], length
        assert ask(server, "POST", "/api/decision", {"Content-Length": str(10**9)}, good, close=False)[0] == 413
        for body in (b"", b"not json", b"\xff\xfe", b"[" * 60000, b'["frame_000001", "kept"]',
                     {"id": ["frame_000001"], "decision": "kept"}, {"id": {"a": 1}, "decision": "kept"},
                     {"id": 3, "decision": "kept"}, {"decision": "kept"}, {"id": "frame_000001"},
                     {"id": "frame_000001", "decision": "kept", "extra": 1}, {"id": "frame_000001", "decision": None}):
            status, answer = decide(server, body)
            assert status == 400 and answer["error"].startswith("a decision is a JSON object"), body
        assert decide(server, {"id": "frame_000099", "decision": "kept"})[0] == 404
        assert decide(server, good)[0] == 200  # still serving after every refusal
    assert decisions(dataset) == {"frame_000001": "kept"}


def test_links_out_of_the_dataset_are_not_followed(dataset, tmp_path):
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"not for the page")
    (dataset / "masks" / "frame_000001.png").unlink()
    (dataset / "masks" / "frame_000001.png").symlink_to(secret)
    (dataset / "masks" / "frame_000003.png").unlink()
    (dataset / "masks" / "frame_000003.png").symlink_to("/etc/hostname")
    (dataset / "masks" / "frame_000000.png").unlink()
    (dataset / "masks" / "frame_000000.png").mkdir()
    (dataset / "masks" / "frame_000002.png").unlink()
    (dataset / "masks" / "frame_000002.png").symlink_to(dataset / "images" / "frame_000002.png")  # inside: fine
    with ReviewServer(dataset, port=0) as server:
        for sample_id in ("frame_000001", "frame_000003", "frame_000000"):
            assert ask(server, "GET", f"/files/masks/{sample_id}.png")[0] == 404, sample_id
        assert ask(server, "GET", "/files/masks/frame_000002.png") == (
            200, (dataset / "images" / "frame_000002.png").read_bytes())
    shutil.move(dataset / "labels", tmp_path / "labels")
    (dataset / "labels").symlink_to(tmp_path / "labels")  # a whole folder linked out
    with ReviewServer(dataset, port=0) as server:
        assert ask(server, "GET", "/files/labels/frame_000001.png")[0] == 404


def test_lines_others_add_while_the_page_runs_survive(dataset):
    """A person's or another tool's lines, even one left without its final newline, stay; the latest line
    for an id is its decision, which the page shows."""
    review = dataset / "review.jsonl"
    with ReviewServer(dataset, port=0) as server:
        assert decide(server, {"id": "frame_000001", "decision": "rejected"})[0] == 200
        with review.open("a") as stream:
            stream.write('{"id": "frame_000003", "decision": "kept", "by": "hand"}\n{"id": "frame_000001", "decision": "kept"}')
        assert ask(server, "GET", "/api/dataset")[1]["decisions"] == {"frame_000001": "kept", "frame_000003": "kept"}
        assert decide(server, {"id": "frame_000000", "decision": "rejected"})[0] == 200
        assert decide(server, {"id": "frame_000003", "decision": "rejected"})[0] == 200
    lines = [json.loads(line) for line in review.read_text().splitlines()]
    assert [(line["id"], line["decision"]) for line in lines] == [
        ("frame_000001", "rejected"), ("frame_000003", "kept"), ("frame_000001", "kept"),
        ("frame_000000", "rejected"), ("frame_000003", "rejected")]
    assert lines[1]["by"] == "hand"
    assert decisions(dataset) == {"frame_000001": "kept", "frame_000003": "rejected", "frame_000000": "rejected"}


def test_review_jsonl_is_never_written_through_a_link(dataset, tmp_path):
    elsewhere = tmp_path / "elsewhere.jsonl"
    elsewhere.write_text("")
    (dataset / "review.jsonl").symlink_to(elsewhere)
    with pytest.raises(InputError, match="review.jsonl is not a regular file of its own"):
        ReviewServer(dataset, port=0)
    (dataset / "review.jsonl").unlink()
    (dataset / "review.jsonl").hardlink_to(elsewhere)
    with pytest.raises(InputError, match="review.jsonl is not a regular file of its own"):
        ReviewServer(dataset, port=0)
    (dataset / "review.jsonl").unlink()
    with ReviewServer(dataset, port=0) as server:
        for link in (Path.symlink_to, Path.hardlink_to):  # put there while the page runs
            link(dataset / "review.jsonl", elsewhere)
            status, answer = decide(server, {"id": "frame_000001", "decision": "kept"})
            assert status == 409 and "cannot be appended to" in answer["error"]
            (dataset / "review.jsonl").unlink()
    assert elsewhere.read_text() == ""
