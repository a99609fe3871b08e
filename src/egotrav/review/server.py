"""A local web page to keep or reject each sample of a dataset, one key press per decision.

The standard library's http.server is enough for one person on one machine: the page gets one JSON listing
of the samples and skipped frames, fetches each sample's images, and posts one request per decision. Each
decision is one line appended to DATASET/review.jsonl, the only file the page writes into the dataset, so
lines a person or another tool added meanwhile stay. The dataset's lock is held while serving, so no annotate
run changes the samples under review.

Any web page the reviewer has open can send requests to 127.0.0.1, and one behind a DNS name it rebinds to
127.0.0.1 can read the answers too, so the server answers only requests addressed to itself by name
(127.0.0.1, localhost or [::1] with its port), takes decisions only from its own page (the POST's Origin),
and serves only the regular files of manifest ids that lie inside the dataset once links are followed.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import stat
import threading
import webbrowser
from datetime import datetime, timezone
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Literal
from urllib.parse import unquote, urlsplit

from pydantic import BaseModel, ConfigDict, StrictStr, ValidationError

from egotrav.errors import InputError
from egotrav.io.dataset import DatasetReader, read_lines
from egotrav.io.lock import exclusive

REVIEW_NAME = "review.jsonl"
DecisionValue = Literal["rejected", "kept"]
DECISIONS: tuple[DecisionValue, ...] = ("rejected", "kept")
STATIC = Path(__file__).with_name("static")
PAGES = {
    "/": ("index.html", "text/html"),
    "/review.js": ("review.js", "text/javascript"),
    "/review.css": ("review.css", "text/css"),
}
IMAGE_FOLDERS = ("images", "masks", "labels")
#: The names a request may address the server by (DNS rebinding gives any other name the server's address).
LOCAL_NAMES = ("127.0.0.1", "localhost", "[::1]")
#: The largest decision body read: a decision is under 100 bytes.
MAX_BODY = 65536


class Decision(BaseModel):
    """One decision the page posts: exactly an id (a string) and a decision."""

    model_config = ConfigDict(extra="forbid")
    id: StrictStr
    decision: DecisionValue


def review_entries(dataset: str | Path) -> list[dict]:
    """The lines of DATASET/review.jsonl, strictly: the page appends each decision as one whole line in one
    write, so a line cut short or a decision other than rejected or kept was written by hand, and is one
    sentence. A later line for an id overrides an earlier one."""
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
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("id"), str)
            or entry.get("decision") not in DECISIONS
        ):
            raise InputError(
                f"{path} line {number} is not a decision (a JSON object with an id and a decision of "
                f"{' or '.join(DECISIONS)}): repair or delete that line"
            )
        entries.append(entry)
    return entries


def decisions(dataset: str | Path) -> dict[str, str]:
    """Each reviewed sample's latest decision, "rejected" or "kept", by id (none when nothing was reviewed)."""
    return {entry["id"]: entry["decision"] for entry in review_entries(dataset)}


def run_review(dataset: Path, port: int = 8000, host: str = "127.0.0.1", open_browser: bool = False) -> None:
    """Serve the review page of `dataset` on host:port until interrupted (Ctrl-C)."""
    server = ReviewServer(dataset, port, host)
    try:
        print(
            f"Reviewing {len(server.samples)} samples of {server.dataset} at {server.url} (Ctrl-C to stop)", flush=True
        )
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
            self.review_file = self.dataset / REVIEW_NAME
            try:
                found = self.review_file.lstat()
            except FileNotFoundError:
                found = None
            if found is not None and (not stat.S_ISREG(found.st_mode) or found.st_nlink != 1):
                raise InputError(
                    f"{self.review_file} is not a regular file of its own (it is a link, a hard link or "
                    "a folder): the page writes its decisions there, so copy it to a plain file or move it"
                )
            review_entries(self.dataset)  # a hand-edited line is one sentence now, not a page that cannot load
            self._root = self.dataset.resolve()
            self._saving = threading.Lock()
            try:
                self.httpd = _Server((host, port), _Handler, self)
            except OSError as error:
                raise InputError(f"cannot serve on {host}:{port} ({error.strerror}): pass another --port") from None
            self._release = stack.pop_all()
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = str(self.httpd.server_address[0]), self.httpd.server_address[1]
        return f"http://{host}:{port}/"

    def local_names(self) -> set[str]:
        """The Host headers a request to this server may carry (a browser leaves out port 80)."""
        port = self.httpd.server_address[1]
        return {f"{name}:{port}" for name in LOCAL_NAMES} | (set(LOCAL_NAMES) if port == 80 else set())

    def image(self, path: str) -> Path | None:
        """The file for /files/FOLDER/ID.png, where FOLDER is one of IMAGE_FOLDERS and ID a manifest id, if it
        is a regular file inside the dataset once every link is followed (a shared dataset may hold links)."""
        folder, _, name = path.removeprefix("/files/").partition("/")
        sample_id = name.removesuffix(".png")
        if not (
            path.startswith("/files/")
            and folder in IMAGE_FOLDERS
            and name.endswith(".png")
            and sample_id in self.samples
        ):
            return None
        file = (self.dataset / folder / f"{sample_id}.png").resolve()
        return file if file.is_relative_to(self._root) and file.is_file() else None

    def decide(self, decision: Decision) -> dict:
        """Append the decision to review.jsonl as one line in one write (never a half line); a file that a hand
        edit left without a final newline gets one first. A link put there meanwhile is not followed."""
        entry = {**decision.model_dump(), "time": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        line = (json.dumps(entry) + "\n").encode()
        with self._saving:
            descriptor = os.open(self.review_file, os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o644)
            try:
                found = os.fstat(descriptor)
                if not stat.S_ISREG(found.st_mode) or found.st_nlink != 1:  # a hard link reaches out as a link does
                    raise OSError(errno.EPERM, "not a regular file of its own")
                size = found.st_size
                if size and os.pread(descriptor, 1, size - 1) != b"\n":
                    line = b"\n" + line
                os.write(descriptor, line)
            finally:
                os.close(descriptor)
        return entry

    def state(self) -> dict:
        """The listing with the decisions as review.jsonl holds them now (others may have added lines)."""
        with self._saving:
            return {**self.listing, "decisions": decisions(self.dataset)}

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


class _Server(ThreadingHTTPServer):
    """The HTTP server, holding the review it serves for its request handlers."""

    def __init__(self, address: tuple[str, int], handler: type[BaseHTTPRequestHandler], review: ReviewServer):
        super().__init__(address, handler)
        self.review = review


class _Handler(BaseHTTPRequestHandler):
    server: _Server

    timeout = 30  # seconds a client may stall mid-request before its thread gives up

    def do_GET(self) -> None:
        review: ReviewServer = self.server.review
        if not self._addressed_to_us():
            return
        path = unquote(urlsplit(self.path).path)
        if path in PAGES:
            file, kind = PAGES[path]
            self._send((STATIC / file).read_bytes(), f"{kind}; charset=utf-8")
        elif path == "/api/dataset":
            try:
                self._send(json.dumps(review.state()).encode(), "application/json")
            except InputError as error:  # review.jsonl edited by hand into something that is not decisions
                self._refuse(HTTPStatus.CONFLICT, str(error))
        elif (image := review.image(path)) is not None:
            self._send(image.read_bytes(), "image/png", cache=True)
        else:
            self._refuse(HTTPStatus.NOT_FOUND, "no such page or sample image")

    def do_POST(self) -> None:
        review: ReviewServer = self.server.review
        if not self._addressed_to_us():
            return
        if self.headers.get("Origin") != f"http://{self.headers['Host']}":
            return self._refuse(HTTPStatus.FORBIDDEN, "decisions are taken from the review page itself only")
        if urlsplit(self.path).path != "/api/decision":
            return self._refuse(HTTPStatus.NOT_FOUND, "decisions are posted to /api/decision")
        # JSON only: another web site can post a form or text to localhost, but not JSON without our consent.
        if self.headers.get_content_type() != "application/json":
            return self._refuse(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, "a decision is sent as application/json")
        length = self.headers.get("Content-Length")
        if length is None:
            return self._refuse(HTTPStatus.LENGTH_REQUIRED, "a decision needs a Content-Length")
        if not (length.isascii() and length.strip().isdigit()):
            return self._refuse(HTTPStatus.BAD_REQUEST, f"Content-Length {length!r} is not a non-negative integer")
        if int(length) > MAX_BODY:
            return self._refuse(HTTPStatus.REQUEST_ENTITY_TOO_LARGE, f"a decision is at most {MAX_BODY} bytes")
        try:
            decision = Decision.model_validate_json(self.rfile.read(int(length)))
        except ValidationError as error:
            problem = error.errors()[0]
            where = ".".join(map(str, problem["loc"])) or "the body"
            return self._refuse(
                HTTPStatus.BAD_REQUEST,
                f"a decision is a JSON object with a string id and a "
                f"decision of {' or '.join(DECISIONS)} ({where}: {problem['msg']})",
            )
        if decision.id not in review.samples:
            return self._refuse(HTTPStatus.NOT_FOUND, f"{decision.id!r} is not a sample of this dataset")
        try:
            self._send(json.dumps(review.decide(decision)).encode(), "application/json")
        except OSError as error:
            self._refuse(HTTPStatus.CONFLICT, f"{review.review_file} cannot be appended to ({error.strerror})")

    def _addressed_to_us(self) -> bool:
        """Whether the request names this server as its host; otherwise it is refused here."""
        if (self.headers.get("Host") or "").lower() in self.server.review.local_names():
            return True
        self._refuse(
            HTTPStatus.FORBIDDEN,
            "the review page answers requests addressed to "
            f"{' or '.join(sorted(self.server.review.local_names()))} only",
        )
        return False

    def _refuse(self, status: HTTPStatus, sentence: str) -> None:
        """An error answer whose body is {"error": sentence}, which the page shows."""
        self.close_connection = True  # an unread body must not be taken for the next request
        self._send(json.dumps({"error": sentence}).encode(), "application/json", status=status)

    def _send(self, body: bytes, kind: str, cache: bool = False, status: HTTPStatus = HTTPStatus.OK) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        # Cached images make the page's prefetching pay; the listing is always fresh (it holds the decisions).
        self.send_header("Cache-Control", "max-age=3600" if cache else "no-cache")
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format, *args) -> None:
        """Quiet: one line per image fetched would drown the terminal's one line of instructions."""
