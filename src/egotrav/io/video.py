"""Frames with exact presentation timestamps, streamed one at a time from a video, an image folder or a bag.

No source ever holds more than one decoded frame: a long walk must not need its size in memory.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from egotrav.errors import InputError

if TYPE_CHECKING:
    import av

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class Frame:
    """One decoded frame: 0-based index in the source, presentation time in seconds, BGR uint8 image."""

    index: int
    timestamp: float
    image: np.ndarray | None  # None only from a tolerant source, for a frame that could not be decoded


def pyav():
    """PyAV, which decodes and encodes video: in the extras that read walks (poses, label), not in a robot's
    install, which reads its camera's frames as images or from a bag."""
    try:
        import av
    except ImportError:
        raise InputError(
            "reading or writing a video needs PyAV, which this environment lacks: pip install av (egotrav's "
            "poses and label extras include it), or give the frames as an image folder"
        ) from None
    return av


class VideoFrames:
    """Frames of a video file decoded by PyAV (FFmpeg); timestamps are presentation times on the video clock."""

    def __init__(self, path: str | Path):
        av = pyav()
        self.path = Path(path)
        container = _open_video(self.path)
        stream = container.streams.video[0]
        self.width, self.height = stream.codec_context.width, stream.codec_context.height
        self.fps = float(stream.average_rate) if stream.average_rate else None
        self.declared_frames = stream.frames or None
        self.metadata = dict(container.metadata)  # container tags, e.g. a GoPro's firmware version
        # Where the video's clock ends (its last frame's end): the offset of a GoPro chapter that follows it.
        self.duration = (
            float(((stream.start_time or 0) + stream.duration) * stream.time_base)
            if stream.duration
            else (container.duration or 0) / av.time_base
        )
        container.close()

    def __iter__(self) -> Iterator[Frame]:
        av = pyav()
        container = _open_video(self.path)
        index = 0
        try:
            stream = container.streams.video[0]
            stream.thread_type = "AUTO"
            for decoded in container.decode(stream):
                if decoded.pts is None:
                    raise InputError(
                        f"frame {index} of {self.path} has no timestamp: re-encode the video, or give "
                        "its frames as an image folder with --fps"
                    )
                yield Frame(index, float(decoded.pts * stream.time_base), decoded.to_ndarray(format="bgr24"))
                index += 1
        except av.FFmpegError as error:
            raise InputError(
                f"{self.path} is damaged: decoding stopped after {index} frames ({error.strerror})"
            ) from None
        finally:
            container.close()
        if self.declared_frames and index < self.declared_frames - 1:
            raise InputError(
                f"{self.path} is damaged: it declares {self.declared_frames} frames but decoding ended "
                f"after {index} (cut short?)"
            )

    def timestamps(self) -> np.ndarray:
        """Presentation times of every frame, read from the packets without decoding any image; a video whose
        frames share times, or that holds fewer frames than it declares (cut short), is one sentence."""
        av = pyav()
        container = _open_video(self.path)
        try:
            stream = container.streams.video[0]
            time_base = float(stream.time_base)
            pts = [packet.pts for packet in container.demux(stream) if packet.pts is not None]
        except av.FFmpegError as error:
            raise InputError(f"{self.path} is damaged: {error.strerror}") from None
        finally:
            container.close()
        times = np.sort(np.array(pts, dtype=float)) * time_base
        if self.declared_frames and len(times) < self.declared_frames - 1:
            raise InputError(
                f"{self.path} is damaged: it declares {self.declared_frames} frames but holds {len(times)} (cut short?)"
            )
        check_clock(times, str(self.path))
        return times


def write_video(images, path: str | Path, fps: float, crf: int = 23) -> Path:
    """Encode BGR uint8 images (an iterable of same-sized frames) as an H.264 MP4 with no other track, as a
    phone or an editor writes it; `crf` is x264's quality (higher: smaller and blurrier). x264's
    macroblock tree is off and its threads fixed: with the tree on, the same images came out different from
    one encode to the next (by up to 65 grey levels; it depends on what the process did before), so a
    benchmark's clip, and what COLMAP made of it, did not repeat, and the thread count changes the stream."""
    from fractions import Fraction

    av, path = pyav(), Path(path)
    with av.open(str(path), "w") as container:
        stream = container.add_stream(
            "libx264",
            rate=Fraction(fps).limit_denominator(10_000),
            options={"crf": str(crf), "x264-params": "mbtree=0:threads=2"},
        )
        for index, image in enumerate(images):
            if index == 0:
                stream.height, stream.width = image.shape[0] // 2 * 2, image.shape[1] // 2 * 2
                stream.pix_fmt = "yuv420p"
            frame = av.VideoFrame.from_ndarray(
                np.ascontiguousarray(image[: stream.height, : stream.width]), format="bgr24"
            )
            frame.pts = index
            container.mux(stream.encode(frame))
        container.mux(stream.encode())
    return path


def _open_video(path: Path) -> av.container.InputContainer:
    av = pyav()
    if not path.is_file():
        raise InputError(f"video {path} does not exist")
    try:
        container = av.open(str(path))
    except av.FFmpegError:
        raise InputError(f"{path} is not a readable video (truncated, or not a video file)") from None
    if not container.streams.video:
        container.close()
        raise InputError(f"{path} has no video stream")
    return container


class ImageFolderFrames:
    """Images of a folder sorted by file name; timestamps from a times file (one per image) or a fixed fps."""

    def __init__(
        self, folder: str | Path, times: str | Path | None = None, fps: float | None = None, tolerant: bool = False
    ):
        self.path, self.tolerant = Path(folder), tolerant
        self.files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise InputError(f"{self.path} holds no images ({', '.join(IMAGE_SUFFIXES)})")
        times = (
            Path(times)
            if times is not None
            else (self.path / "times.txt" if (self.path / "times.txt").is_file() else None)
        )
        if times is not None:
            self._timestamps = _read_times(times)
            if len(self._timestamps) != len(self.files):
                raise InputError(
                    f"{times} has {len(self._timestamps)} timestamps for {len(self.files)} images in {self.path}"
                )
            check_clock(self._timestamps, str(times))
        elif fps is not None:
            if not (np.isfinite(fps) and fps > 0):
                raise InputError(f"--fps must be a positive number of frames per second, not {fps}")
            self._timestamps = np.arange(len(self.files)) / fps
        else:
            raise InputError(f"the images in {self.path} need timestamps: pass --times FILE or --fps N")
        self.height = self.width = None  # the first image's, which every later one must have
        first = self._read(0)
        self.height, self.width = first.shape[:2]
        self.fps = fps
        _check_one_size(self.files)

    def _read(self, index: int) -> np.ndarray:
        image = cv2.imread(str(self.files[index]), cv2.IMREAD_COLOR)
        if image is None:
            raise InputError(f"{self.files[index]} is not a readable image")
        if self.width is not None and image.shape[:2] != (self.height, self.width):
            raise InputError(
                f"{self.files[index]} is {image.shape[1]}x{image.shape[0]}, but {self.files[0].name} is "
                f"{self.width}x{self.height}: a folder's images must be one camera's frames of one size"
            )
        return image

    def timestamps(self) -> np.ndarray:
        return self._timestamps.copy()

    def __iter__(self) -> Iterator[Frame]:
        """Frames in name order; with `tolerant`, an unreadable image comes as a frame whose image is None."""
        for index, timestamp in enumerate(self._timestamps):
            try:
                image = self._read(index)
            except InputError:
                if not self.tolerant:
                    raise
                image = None
            yield Frame(index, float(timestamp), image)


def _check_one_size(files: list[Path]) -> None:
    """Refuse, before anything is written, a folder of images of several sizes (read from each file's header,
    not decoded; a file whose header cannot be read is left to the decoder, which says so when it comes)."""
    import warnings

    from PIL import Image

    sizes: dict[tuple[int, int], Path] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a very large image: the decoder is what reads it
        for path in files:
            try:
                with Image.open(path) as image:
                    sizes.setdefault(image.size, path)
            except (OSError, ValueError, Image.DecompressionBombError):
                continue
            if len(sizes) > 1:
                (w0, h0), first = next(iter(sizes.items()))
                raise InputError(
                    f"{path} is {image.size[0]}x{image.size[1]}, but {first.name} is {w0}x{h0}: a "
                    "folder's images must be one camera's frames of one size"
                )


def check_clock(times: np.ndarray, source: str) -> None:
    """Frame times must be finite and strictly increasing: the footsteps and the IMU hang on them."""
    steps = np.diff(times)
    if not np.all(np.isfinite(times)) or np.any(steps <= 0):
        bad = int(np.sum(steps <= 0)) if np.all(np.isfinite(times)) else int(np.sum(~np.isfinite(times)))
        raise InputError(
            f"the frame times of {source} are not strictly increasing ({bad} of {len(times)} repeat, "
            "go back or are not numbers): give a times file with one increasing time per frame, or --fps"
        )


def _read_times(path: Path) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"times file {path} does not exist")
    try:
        values = [
            float(line.split()[0])
            for line in path.read_text().splitlines()
            if line.strip() and not line.startswith("#")
        ]
    except ValueError:
        raise InputError(f"{path} holds a line that is not a timestamp in seconds") from None
    return np.array(values)
