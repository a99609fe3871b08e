"""GoPro chapters: a long recording that the camera split into files, joined back into one recording.

A GoPro writes a recording longer than about 4 GB as chapter files in one folder: GX010042.MP4,
GX020042.MP4, ... (GX or GH, the 2-digit chapter, the 4-digit recording number); older cameras write
GOPR0042.MP4 and then GP010042.MP4, GP020042.MP4 for the 2nd, 3rd chapter. Each file's clock starts at 0,
but the recording is one: chapter k's frames and telemetry are offset by the durations of the chapters
before it, which makes the clock continuous (the telemetry's joints are checked in
egotrav.io.gopro.join_chapters). A set with a chapter missing has a hole in its clock and is refused.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egotrav.errors import InputError
from egotrav.io.video import Frame, VideoFrames, check_clock, pyav

_NEW = re.compile(r"(G[HX])(\d{2})(\d{4})\.mp4", re.IGNORECASE)  # GX010042.MP4: chapter 01 of recording 0042
_OLD_FIRST = re.compile(r"GOPR(\d{4})\.mp4", re.IGNORECASE)  # GOPR0042.MP4: chapter 1
_OLD_NEXT = re.compile(r"GP(\d{2})(\d{4})\.mp4", re.IGNORECASE)  # GP010042.MP4: chapter 2

_announced: set[tuple[Path, ...]] = set()  # chapter sets already named on stderr by this process


@dataclass(frozen=True)
class Chapter:
    """Where a file stands in a GoPro recording: the recording's name (GX0042, GOPR0042) and the chapter (1...)."""

    path: Path
    recording: str
    number: int


def chapter_of(path: Path) -> Chapter | None:
    """The file's place in its GoPro recording, or None for a file not named as a GoPro chapter."""
    name = Path(path).name
    if match := _NEW.fullmatch(name):
        return Chapter(Path(path), f"{match[1].upper()}{match[3]}", int(match[2]))
    if match := _OLD_FIRST.fullmatch(name):
        return Chapter(Path(path), f"GOPR{match[1]}", 1)
    if match := _OLD_NEXT.fullmatch(name):
        return Chapter(Path(path), f"GOPR{match[2]}", int(match[1]) + 1)
    return None


def recording_name(path: Path) -> str:
    """A recording's name: its GoPro recording (GX0042) for a chapter file, else the file's stem or the folder's
    name; what the dataset's `recording` column holds."""
    chapter = chapter_of(path)
    return chapter.recording if chapter else (Path(path).name if Path(path).is_dir() else Path(path).stem)


def chapters_beside(path: Path) -> list[Path]:
    """Every chapter of the GoPro recording that `path` belongs to, found in its folder, in order (said once on
    stderr when there are several); just `path` for any other file or a recording of one chapter."""
    chapter = chapter_of(path)
    if chapter is None or not Path(path).parent.is_dir():
        return [Path(path)]
    siblings = [
        c
        for c in map(chapter_of, sorted(Path(path).parent.iterdir()))
        if c is not None and c.recording == chapter.recording and c.path.is_file()
    ]
    files = ordered(siblings, f"in {Path(path).parent}", "put every chapter of the recording in one folder")
    if len(files) > 1 and tuple(files) not in _announced:
        _announced.add(tuple(files))
        print(
            f"egotrav: {Path(path).name} is one of the {len(files)} chapters of GoPro recording {chapter.recording}; "
            f"joining {', '.join(f.name for f in files)} into one recording",
            file=sys.stderr,
        )
    return files


def checked_chapters(paths) -> list[Path]:
    """A list of chapter files given by the user, as one recording in chapter order; files that are not the
    chapters of one recording, or a set with a chapter missing, are one sentence."""
    chapters = []
    for path in map(Path, paths):
        chapter = chapter_of(path)
        if chapter is None:
            raise InputError(
                f"{path} is not named as a GoPro chapter (GX010042.MP4, GH020042.MP4, GOPR0042.MP4, "
                "GP010042.MP4): several files make one recording only as the chapters of a GoPro "
                "recording"
            )
        chapters.append(chapter)
    names = sorted({c.recording for c in chapters})
    if len(names) > 1:
        raise InputError(
            f"the files given are chapters of {len(names)} GoPro recordings ({', '.join(names)}), "
            "not of one: give one recording's chapters"
        )
    return ordered(chapters, "among the files given", "give every chapter of the recording")


def ordered(chapters: list[Chapter], where: str, advice: str) -> list[Path]:
    """The chapters' files in chapter order, refusing a set whose chapters are not 1, 2, ..., n each once."""
    chapters = sorted(chapters, key=lambda c: c.number)
    numbers = [c.number for c in chapters]
    if len(set(numbers)) < len(numbers):
        twice = next(n for n in numbers if numbers.count(n) > 1)
        raise InputError(
            f"chapter {twice} of GoPro recording {chapters[0].recording} is there twice {where} "
            f"({', '.join(c.path.name for c in chapters if c.number == twice)}): keep one"
        )
    missing = sorted(set(range(1, max(numbers) + 1)) - set(numbers))
    if missing:
        raise InputError(
            f"chapter {missing[0]} of GoPro recording {chapters[0].recording} is missing {where} "
            f"(found chapters {', '.join(map(str, numbers))}), which would leave a hole in its clock: "
            f"{advice}"
        )
    return [c.path for c in chapters]


class ChapterFrames(VideoFrames):
    """The frames of a GoPro recording's chapter files as one video: indices and times run on across the chapters,
    each chapter's clock offset by the durations of the chapters before it."""

    def __init__(self, files: list[Path]):
        self.chapters = [VideoFrames(path) for path in files]
        first = self.chapters[0]
        for chapter in self.chapters[1:]:
            if (chapter.width, chapter.height) != (first.width, first.height) or chapter.fps != first.fps:
                raise InputError(
                    f"{chapter.path.name} is {chapter.width}x{chapter.height} at {chapter.fps:g} fps but "
                    f"{first.path.name} is {first.width}x{first.height} at {first.fps:g} fps: they are "
                    "not chapters of one recording"
                )
        self.path, self.width, self.height, self.fps = first.path, first.width, first.height, first.fps
        self.metadata = first.metadata
        declared = [chapter.declared_frames for chapter in self.chapters]
        self.declared_frames = sum(d for d in declared if d) if all(declared) else None
        self.offsets = [float(t) for t in np.cumsum([0.0] + [chapter.duration for chapter in self.chapters[:-1]])]
        self.duration = self.offsets[-1] + self.chapters[-1].duration

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        for chapter, offset in zip(self.chapters, self.offsets, strict=True):
            for frame in chapter:
                yield Frame(index, frame.timestamp + offset, frame.image)
                index += 1

    def timestamps(self) -> np.ndarray:
        times = np.concatenate(
            [chapter.timestamps() + offset for chapter, offset in zip(self.chapters, self.offsets, strict=True)]
        )
        check_clock(times, f"the chapters {', '.join(c.path.name for c in self.chapters)}")
        return times


def write_chapters(
    video: Path, folder: Path, starts_s: list[float], name: str = "GX{chapter:02d}0042.MP4"
) -> list[Path]:
    """Cut a GoPro MP4 into chapter files named as a GoPro names them, without re-encoding: its video and its
    GPMF telemetry track (audio and the other tracks are left out), each chapter's clock starting at 0. Chapter
    k+1 starts at the first moment at or after `starts_s[k]` where a video keyframe and a telemetry payload both
    start, as a GoPro's chapters do; a video without a telemetry track is cut at keyframes. For tests and
    benchmarks of long recordings made from short ones."""
    av = pyav()
    with av.open(str(video)) as source:
        streams = [
            source.streams.video[0],
            *[s for s in source.streams.data if "GoPro MET" in s.metadata.get("handler_name", "")],
        ]
        packets = [p for p in source.demux(*streams) if p.dts is not None]
        keyframes = [
            {round(float(p.pts * p.time_base), 6) for p in packets if p.stream.index == stream.index and p.is_keyframe}
            for stream in streams
        ]
        shared = sorted(set.intersection(*keyframes))
        found = [next((t for t in shared if t >= start), None) for start in starts_s]
        cuts = [0.0, *(t for t in found if t is not None), float("inf")]
        if len(cuts) < len(starts_s) + 2 or len(set(cuts)) < len(cuts):
            raise InputError(
                f"{video} has no distinct keyframe where a telemetry payload starts at or after each of "
                f"{starts_s}: choose other chapter starts"
            )
        files = []
        for chapter, (begin, end) in enumerate(zip(cuts[:-1], cuts[1:], strict=False), start=1):
            files.append(Path(folder) / name.format(chapter=chapter))
            with av.open(str(files[-1]), "w", format="mp4") as out:
                copies = {stream.index: out.add_stream_from_template(stream) for stream in streams}
                for packet in packets:
                    t = round(float(packet.pts * packet.time_base), 6)
                    if begin <= t < end:
                        shift = round(begin / packet.time_base)
                        packet.pts, packet.dts = packet.pts - shift, packet.dts - shift
                        packet.stream = copies[packet.stream.index]
                        out.mux(packet)
    return files
