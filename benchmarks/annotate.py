"""Per-frame time of `egotrav annotate` on the bundled GoPro walk, split by step (prints numbers only).

The pipeline's own work is everything but the two models (decode, footsteps, filters, rules, writing);
its goal is under 20 ms per 848x480 frame. Poses come from `egotrav poses` (run here unless --poses).

    .venv/bin/python benchmarks/annotate.py [--poses out/demo/gopro/poses]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from egotrav.annotate.footsteps import for_poses
from egotrav.annotate.pipeline import Labeller, select_frames
from egotrav.config import PosesConfig, load_profile
from egotrav.io.recording import Recording
from egotrav.poses.pipeline import run_poses
from egotrav.io.posed import PosedRecording

VIDEO = Path(__file__).resolve().parents[1] / "data" / "gopro_max_walk" / "max-heromode.mp4"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=Path, default=None)
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp())
    poses = args.poses or work / "poses"
    if args.poses is None:
        run_poses(Recording(path=VIDEO), poses, PosesConfig())
    posed = PosedRecording.open(poses=poses)
    profile = load_profile("urban")
    profile = profile.model_copy(update={"footsteps": for_poses(profile.footsteps, posed)})
    source, track = posed.source, posed.track
    chosen = select_frames("keyframes", source.timestamps(), track.timestamps)
    labeller = Labeller(work / "data", profile, track, posed.camera, False, str(VIDEO))
    (work / "data" / "images").mkdir(parents=True)
    (work / "data" / "labels").mkdir()
    decode, frames, labelled = 0.0, 0, 0
    started = time.perf_counter()
    for frame in source:
        decode += time.perf_counter() - started
        frames += 1
        if frame.index in chosen:
            labelled += labeller.label(frame)["skip"] is None
        started = time.perf_counter()
    steps = {"decode (every frame)": decode / frames * 1000}
    steps.update({name: seconds / len(chosen) * 1000 for name, seconds in labeller.seconds.items()})
    own = sum(v for k, v in steps.items() if k not in ("prompt model", "semantic model"))
    print(f"{len(chosen)} keyframes ({labelled} labelled) of {frames} frames, 848x480, on {platform.machine()}, "
          f"{os.cpu_count()} cores; ms per keyframe:")
    for name, ms in steps.items():
        print(f"  {name:22s} {ms:8.1f}")
    print(f"  {'pipeline own work':22s} {own:8.1f}   (decode per frame + footsteps, filters, rules, writing per keyframe)")


if __name__ == "__main__":
    main()
