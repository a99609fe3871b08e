"""A local web page to keep or reject each sample of a dataset, one key press per decision.

The standard library's http.server is enough for one person on one machine: the page gets one JSON listing
of the samples and skipped frames, fetches each sample's images, and posts one request per decision. Only
ids read from the manifest are served, and each decision rewrites DATASET/review.jsonl atomically: the
only file the page writes into the dataset. The dataset's lock is held while serving, so no annotate run
changes the samples under review.
"""

from __future__ import annotations

import contextlib
import json
import threading
import webbrowser
from datetime import datetime, timezone
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlsplit

from egotrav.errors import InputError
from egotrav.files import write_text
from egotrav.io.dataset import DatasetReader, read_lines
from egotrav.io.lock import exclusive

REVIEW_NAME = "review.jsonl"
DECISIONS = ("rejected", "kept")
STATIC = Path(__file__).with_name("static")
PAGES = {"/": ("index.html", "text/html"), "/review.js": ("review.js", "text/javascript"),
         "/review.css": ("review.css", "text/css")}
IMAGE_FOLDERS = ("images", "masks", "labels")


def review_entries(dataset: str | Path) -> list[dict]:
    """The lines of DATASET/review.jsonl, strictly: the page rewrites it whole and atomically, so a line cut
    short or a decision other than rejected or kept was written by hand, and is one sentence."""
    path = Path(dataset) / REVIEW_NAME
    if not path.is_file():
        return []
    entries = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            entry = json.loads(line)
        except json.JSONDecodeError:
            entry = None
        if not isinstance(entry, dict) or not isinstance(entry.get("id"), str) or entry.get("decision") not in DECISIONS:
            raise InputError(f"{path} line {number} is not a decision (a JSON object with an id and a decision of "
                             f"{' or '.join(DECISIONS)}): repair or delete that line")
        entries.append(entry)
    return entries


def decisions(dataset: str | Path) -> dict[str, str]:
    """Each reviewed sample's latest decision, "rejected" or "kept", by id (none when nothing was reviewed)."""
    return {entry["id"]: entry["decision"] for entry in review_entries(dataset)}


def run_review(dataset: Path, port: int = 8000, host: str = "127.0.0.1", open_browser: bool = False) -> None:
    """Serve the review page of `dataset` on host:port until interrupted (Ctrl-C)."""
    server = ReviewServer(dataset, port, host)
    try:
        print(f"Reviewing {len(server.samples)} samples of {server.dataset} at {server.url} (Ctrl-C to stop)", flush=True)
        if open_browser:
            webbrowser.open(server.url)
        server.httpd.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()


class ReviewServer:
    """The review page of one dataset, bound to host:port (port 0 picks a free one), holding the dataset's
    lock until `close`. `with ReviewServer(...) as server:` serves from a thread, as the tests do."""

    def __init__(self, dataset: str | Path, port: int = 8000, host: str = "127.0.0.1"):
        self.dataset = Path(dataset)
        manifest = self.dataset / "manifest.jsonl"
        reader = DatasetReader(self.dataset)  # read before taking the lock, which would create the folder
        with contextlib.ExitStack() as stack:
            stack.enter_context(exclusive(self.dataset, "reviewing"))
            records = reader.records
            if not records:
                raise InputError(f"{self.dataset} has no samples to review")
            # Least confident first: they are the likeliest to be rejected. Samples without a confidence last.
            records.sort(key=lambda r: (r.get("confidence") is None, r.get("confidence") or 0, r["id"]))
            self.listing = {
                "name": self.dataset.resolve().name,
                "version": str(manifest.stat().st_mtime_ns),  # image URLs change when the dataset does
                "samples": [{**r, "mask": (self.dataset / "masks" / f"{r['id']}.png").is_file()} for r in records],
                "skipped": read_lines(self.dataset / "skips.jsonl"),
            }
            self.samples = {r["id"] for r in records}
            self.entries = {entry["id"]: entry for entry in review_entries(self.dataset)}
            self._saving = threading.Lock()
            try:
                self.httpd = ThreadingHTTPServer((host, port), _Handler)
            except OSError as error:
                raise InputError(f"cannot serve on {host}:{port} ({error.strerror}): pass another --port") from None
            self.httpd.review = self
            self._release = stack.pop_all()
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host}:{port}/"

    def image(self, path: str) -> Path | None:
        """The file for /files/FOLDER/ID.png, where FOLDER is one of IMAGE_FOLDERS and ID a manifest id."""
        folder, _, name = path.removeprefix("/files/").partition("/")
        sample_id = name.removesuffix(".png")
        if not (path.startswith("/files/") and folder in IMAGE_FOLDERS and name.endswith(".png")
                and sample_id in self.samples):
            return None
        return self.dataset / folder / f"{sample_id}.png"

    def decide(self, sample_id: str, decision: str) -> dict:
        """Record a decision and rewrite review.jsonl (temporary file, then rename: never a half file)."""
        entry = {"id": sample_id, "decision": decision, "time": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        with self._saving:
            self.entries[sample_id] = entry
            write_text(self.dataset / REVIEW_NAME, "".join(json.dumps(e) + "\n" for e in self.entries.values()))
        return entry

    def state(self) -> dict:
        with self._saving:
            return {**self.listing, "decisions": {i: e["decision"] for i, e in self.entries.items()}}

    def __enter__(self) -> ReviewServer:
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join()
        self.httpd.server_close()
        self._release.close()


class _Handler(BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        review: ReviewServer = self.server.review
        path = unquote(urlsplit(self.path).path)
        if path in PAGES:
            file, kind = PAGES[path]
            self._send((STATIC / file).read_bytes(), f"{kind}; charset=utf-8")
        elif path == "/api/dataset":
            self._send(json.dumps(review.state()).encode(), "application/json")
        elif (file := review.image(path)) is not None and file.is_file():
            self._send(file.read_bytes(), "image/png", cache=True)
        else:
            self.send_error(HTTPStatus.NOT_FOUND)

    def do_POST(self) -> None:
        review: ReviewServer = self.server.review
        if urlsplit(self.path).path != "/api/decision":
            return self.send_error(HTTPStatus.NOT_FOUND)
        # JSON only: another web site can post a form or text to localhost, but not JSON without our consent.
        if self.headers.get_content_type() != "application/json":
            return self.send_error(HTTPStatus.UNSUPPORTED_MEDIA_TYPE)
        try:
            body = json.loads(self.rfile.read(min(int(self.headers.get("Content-Length", 0)), 65536)))
        except ValueError:
            return self.send_error(HTTPStatus.BAD_REQUEST)
        if not isinstance(body, dict) or body.get("decision") not in DECISIONS:
            return self.send_error(HTTPStatus.BAD_REQUEST)
        if body.get("id") not in review.samples:
            return self.send_error(HTTPStatus.NOT_FOUND)
        self._send(json.dumps(review.decide(body["id"], body["decision"])).encode(), "application/json")

    def _send(self, body: bytes, kind: str, cache: bool = False) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        # Cached images make the page's prefetching pay; the listing is always fresh (it holds the decisions).
        self.send_header("Cache-Control", "max-age=3600" if cache else "no-cache")
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format, *args) -> None:
        """Quiet: one line per image fetched would drown the terminal's one line of instructions."""
