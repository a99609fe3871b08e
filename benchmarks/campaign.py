"""`egotrav campaign` on 10 recordings made from the bundled samples: the stages alone, then the campaign
sequentially and on a local Ray; wall time against the sum of the stages, egotrav's own time per recording
(the campaign's wall time less the time inside its stage calls, from campaign.json), peak memory. Prints a
Markdown table.

The 10 recordings: the GoPro walk as it is (IMU, GPS), two re-encoded 640x360 copies without telemetry (one
at a higher x264 CRF), the first copy as an image folder, and six synthetic walks (8 s, 320x240, their
calibration given). `--quick`: the walk and its copies cut to their first 5 s at 424x240 with the lens given
(the walk itself then has no telemetry either), synthetic walks of 4 s. `--count N`: the first N recordings
only (the walk, a synthetic walk, the image folder, another synthetic walk, ...).

    nice -n 19 .venv/bin/python benchmarks/campaign.py [--quick] [--count N] [--backends local,ray] [--skip-alone]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import cv2
import yaml

from egotrav.camera import CameraModel
from egotrav.campaign import stages
from egotrav.campaign.plan import read_plan
from egotrav.campaign.run import run_campaign
from egotrav.errors import InputError
from egotrav.io.calibration import Calibration, write_orbslam3
from egotrav.io.video import VideoFrames, write_video
from egotrav.synthetic import SyntheticWalk
from memory import PeakMemory

VIDEO = Path(__file__).resolve().parents[1] / "data" / "gopro_max_walk" / "max-heromode.mp4"
HEIGHT = 1.67  # the walk's camera height, as the poses measure it
#: The walk's lens at 640x360, as `egotrav poses` estimated it on the whole walk (tests/poses/test_chunks.py).
LENS_640 = (286.67, (0.0577, -0.0015, 0.0, 0.0))


def make_recordings(work: Path, quick: bool, count: int = 10) -> Path:
    """The 10 recordings (the first `count` of them in the plan) and their plan.yaml; returns the plan."""
    width, height, seconds = (424, 240, 5.0) if quick else (640, 360, None)
    video = VideoFrames(VIDEO)
    frames = [cv2.resize(f.image, (width, height), interpolation=cv2.INTER_AREA) for f in video
              if seconds is None or f.timestamp < seconds]
    lens = work / "lens.yaml"
    scale = width / 640
    camera = CameraModel(LENS_640[0] * scale, LENS_640[0] * scale, width / 2, height / 2, "kannala_brandt",
                         LENS_640[1], width=width, height=height)
    write_orbslam3(lens, Calibration(camera), fps=video.fps)
    copies = {"walk_copy": 23, "walk_copy_crf30": 30}
    for name, crf in copies.items():
        write_video(frames, work / f"{name}.mp4", video.fps, crf=crf)
    folder = work / "walk_frames"
    folder.mkdir()
    for index, image in enumerate(VideoFrames(work / "walk_copy.mp4")):
        cv2.imwrite(str(folder / f"{index:06d}.png"), image.image)
    given = {"height": HEIGHT, **({"calib": str(lens)} if quick else {})}
    recordings = [{"path": str(VIDEO)}]
    if quick:  # the walk cut short: a copy, as a cut loses the telemetry track
        write_video(frames, work / "walk.mp4", video.fps, crf=18)
        recordings = [{"path": str(work / "walk.mp4"), **given}]
    recordings += [{"path": str(folder), "fps": video.fps, **given}]
    recordings += [{"path": str(work / f"{name}.mp4"), **given} for name in copies]
    synthetic = []
    for k in range(6):
        walk = SyntheticWalk(duration=4.0 if quick else 8.0, fps=5.0, lateral=0.2 + 0.2 * k, speed=1.1 + 0.1 * k)
        out = walk.write(work / f"synthetic_{k}")
        synthetic.append({"path": str(out / "images"), "name": f"synthetic_{k}", "times": str(out / "times.txt"),
                          "calib": str(out / "camera.yaml"), "height": walk.camera_height})
    # Interleaved, so that the first few (--count) hold both kinds.
    pairs = zip(recordings, synthetic[: len(recordings)], strict=True)
    mixed = [entry for pair in pairs for entry in pair] + synthetic[len(recordings):]
    plan = work / "plan.yaml"
    plan.write_text(yaml.safe_dump({"recordings": mixed[:count]}))
    return plan


def stages_alone(plan: Path, out: Path) -> float:
    """Each recording's stages called one after the other with nothing around them; their summed seconds."""
    total = 0.0
    for item in read_plan(plan):
        started = time.perf_counter()
        try:
            stages.duration(item.path, item.settings)
            report = stages.poses(item.path, item.settings, out / "poses" / item.name)
            if not report.failed_checks:
                stages.annotate(item.name, item.settings, out / "poses" / item.name, out / "datasets" / item.name)
        except InputError as error:  # as the campaign does: one recording's bad input, the others go on
            print(f"{item.name}: {error}")
        total += time.perf_counter() - started
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--backends", default="local,ray", help="The campaign runs to time: local, ray or both.")
    parser.add_argument("--skip-alone", action="store_true", help="Leave out the stages-alone run.")
    parser.add_argument("--work", type=Path, default=None)
    parser.add_argument("--count", type=int, default=10, help="Only the first COUNT recordings (walk, synthetic, "
                        "image folder, synthetic, copy, ...): a smaller run on a busy machine.")
    args = parser.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="campaign_benchmark_"))
    work.mkdir(parents=True, exist_ok=True)
    plan = make_recordings(work, args.quick, args.count)
    rows, alone = [], None
    if not args.skip_alone:
        with PeakMemory() as memory:
            alone = stages_alone(plan, work / "alone")
        rows.append(("stages alone (sum)", alone, None, memory.peak))
    for backend in args.backends.split(","):
        started = time.perf_counter()
        with PeakMemory() as memory:
            result = run_campaign(plan, work / backend, backend=backend)
        wall = time.perf_counter() - started
        rows.append((f"campaign, {backend}", wall, result, memory.peak))
    count = len(read_plan(plan))
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {count} recordings"
          f"{' (--quick)' if args.quick else ''}; work folder {work}")
    print("| run | wall s | against the stages alone | egotrav's own s per recording | labelled | labels "
          "| peak memory GB |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, wall, result, peak in rows:
        own = "-" if result is None else f"{result.totals.this_run.egotrav_s / count:.2f}"
        labelled = "-" if result is None else f"{result.totals.labelled} of {count}"
        labels = "-" if result is None else str(result.totals.labels_written)
        against = "-" if alone is None else f"{wall / alone:.2f} x"
        print(f"| {name} | {wall:.0f} | {against} | {own} | {labelled} | {labels} | {peak / 1e9:.2f} |")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(f"peak resident memory of this process alone: {peak:.2f} GB")
    for name, _, result, _ in rows:
        if result is not None:
            left_out = {r.name: r.reason for r in result.recordings if r.status != "labelled"}
            print(f"{name}, left out: {json.dumps(left_out)}")


if __name__ == "__main__":
    main()
