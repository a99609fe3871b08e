"""How fast does the review page follow the keyboard? (prints numbers only)

A dataset of 100 samples at 640x360 (synthetic walk frames) is served by `egotrav review`; headless
Chromium (Debian's, driven by Playwright) decides every sample with the keyboard alone (`k` keeps, `r`
rejects, alternately), waiting after each key until the next sample's title is shown and then, at the end,
until the last decision is saved. Printed: the page's time per key (median and worst), the total machine
time for 100 decisions, and the count of decisions in review.jsonl. What a person adds is the time to look
at each sample: the page's share is what this measures.

    .venv/bin/python benchmarks/review_speed.py
"""

from __future__ import annotations

import json
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from egotrav.io.dataset import DatasetWriter, write_png
from egotrav.review import ReviewServer
from egotrav.synthetic import SyntheticWalk

SAMPLES = 100
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def make_dataset(root: Path) -> list[str]:
    """100 samples from 10 rendered frames (each used 10 times), with confidences so the order is known."""
    walk = SyntheticWalk(duration=1.0, fps=10, width=640, height=360)
    frames = [walk.render(t) for t in walk.frame_times]
    writer = DatasetWriter(root)
    (root / "masks").mkdir()
    for index in range(SAMPLES):
        sample_id, frame = f"frame_{index:06d}", frames[index % len(frames)]
        steps = [[320.0, 350.0 - 25 * k] for k in range(8)]
        record = {"frame": index, "timestamp": index / 10, "footsteps": steps, "prompts": steps[::3],
                  "rule": "prompt_mask", "confidence": round(index / SAMPLES, 4), "confidence_signals": {}}
        write_png(root / "masks" / f"{sample_id}.png", (frame.traversability > 0.5).astype(np.uint8) * 255)
        writer.add(sample_id, frame.rgb, frame.traversability, record)
    return [f"frame_{i:06d}" for i in range(SAMPLES)]  # least confident first


def main() -> None:
    from playwright.sync_api import expect, sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "dataset"
        order = make_dataset(root)
        with ReviewServer(root, port=0) as server, sync_playwright() as playwright:
            browser = playwright.chromium.launch_persistent_context(Path(tmp) / "profile", executable_path=CHROMIUM,
                                                                    headless=True, args=FLAGS)
            page = browser.new_page()
            page.goto(server.url)
            expect(page.locator("#title")).to_have_text(order[0])
            started, per_key = time.perf_counter(), []
            for index, sample_id in enumerate(order):
                pressed = time.perf_counter()
                page.keyboard.press("k" if index % 2 == 0 else "r")
                if index + 1 < len(order):
                    expect(page.locator("#title")).to_have_text(order[index + 1])
                per_key.append(time.perf_counter() - pressed)
            decision = "kept" if (len(order) - 1) % 2 == 0 else "rejected"
            expect(page.locator("#status")).to_have_text(f"saved: {order[-1]} {decision}", timeout=30_000)
            total = time.perf_counter() - started
            browser.close()
        lines = [json.loads(line) for line in (root / "review.jsonl").read_text().splitlines() if line.strip()]
    print(f"{SAMPLES} samples at 640x360, keyboard only: {total:.1f} s of page time in all, "
          f"{statistics.median(per_key) * 1000:.0f} ms per key (median), {max(per_key) * 1000:.0f} ms at worst")
    print(f"review.jsonl: {len(lines)} lines, {len({line['id'] for line in lines})} samples decided")
    print(f"left for looking, within 5 minutes: {(300 - total) / SAMPLES:.2f} s per sample")
    print(f"machine: {platform.machine()}, {__import__('os').cpu_count()} cores")


if __name__ == "__main__":
    main()
