"""GoPro GPMF telemetry read from the MP4 itself with GoPro's own parser (py-gpmf-parser).

Axes. py-gpmf-parser returns ACCL and GYRO in m/s^2 and rad/s, channels in the order the stream's ORIO
tag names in GoPro's camera axes (the MAX writes "ZXY"; a lower-case letter is a negated axis). GoPro's
axes relate to OpenCV's camera axes (x right, y down, z forward) by x = -X, y = -Z, z = -Y. That relation
was measured on the bundled GoPro MAX walk: with it the gyroscope explains the turning of the per-frame
gravity vector (d g / dt = -w x g, see gyro_gravity_residual): residual 0.23 of the signal, against 0.90
for the best other right-handed signed axis permutation (tests/io/test_gopro.py repeats the check); the
mean specific force points against gravity. Turning about the gravity axis itself leaves g unchanged, so
that axis's sign rests on handedness (the only left-handed rival, y negated, scores 0.33). The gravity
vector GRAV is already in OpenCV camera axes, pointing down.

Stabilisation. GoPro's electronic stabilisation turns each frame; the IORI quaternion is that turn, taking
the camera's axes to the stabilised image's. Anything compared with what the video shows (a structure-
from-motion trajectory) must be turned by it first (`in_image_axes`): measured on the bundled walk, the
gravity vector's disagreement with the reconstructed rotations drops from 1.7 to 0.6 degrees, and the
residual of the IMU scale alignment to a quarter.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egotrav.errors import InputError
from egotrav.geometry import interpolate_rotations, quaternions_to_rotations, rotations_to_rotvecs
from egotrav.io.imu import ImuSamples, gravity_from_accelerometer
from egotrav.io.video import VideoFrames
from egotrav.logs import output_to

#: OpenCV camera axes as signed GoPro axes: x = -X, y = -Z, z = -Y.
_GOPRO_TO_OPENCV = {"X": (0, -1.0), "Z": (1, -1.0), "Y": (2, -1.0)}

#: ACCL and GYRO channel order of the models that write no ORIO tag, as GoPro documents them (the
#: gpmf-parser README, github.com/gopro/gpmf-parser, "Where to find GPMF data"): "HERO5 Black and Session
#: ... Data order Z,X,Y", "Fusion ... Data order -Y,X,Z", "HERO6 Black ... Data order Y,-X,Z"; HERO7 Black
#: and HERO8 Black "otherwise support all" HERO6 and HERO7 metadata, so they keep HERO6's order. A lower-case
#: letter is a negated axis. The MAX and later models write ORIN/ORIO (and MTRX) themselves.
DOCUMENTED_CHANNEL_ORDERS = {"HERO5": "ZXY", "FUSION": "yXZ", "HERO6": "YxZ", "HERO7": "YxZ", "HERO8": "YxZ"}
#: The model from the firmware version GoPro writes into the MP4 (FIRM, e.g. HD5.02.02.60.00), for the
#: models whose device name (DVNM) is only "Camera".
FIRMWARE_MODELS = {
    "HD5": "HERO5",
    "HX1": "HERO5",
    "FS1": "FUSION",
    "HD6": "HERO6",
    "HD7": "HERO7",
    "HD8": "HERO8",
    "H19": "MAX",
}


class NoTelemetry(InputError):
    """The video has no GoPro telemetry track at all (a phone's, a webcam's, a re-encoded copy)."""


@dataclass(frozen=True)
class GpsTrack:
    """GPS5 samples: time (s, video clock), latitude and longitude (deg), altitude (m), 2D speed (m/s)."""

    t: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    speed: np.ndarray
    fix: int  # 0 none, 2 2D, 3 3D (GPSF, the best seen)
    dop: float  # dilution of precision (GPSP / 100, the median)


@dataclass(frozen=True)
class GoProTelemetry:
    imu: ImuSamples
    gravity_t: np.ndarray
    gravity: np.ndarray  # unit vectors, OpenCV camera axes, pointing down
    orientation_t: np.ndarray
    orientation: np.ndarray  # GoPro CORI quaternions (w, x, y, z) as written, relative to the start
    image_orientation_t: np.ndarray
    image_orientation: np.ndarray  # GoPro IORI quaternions (w, x, y, z): camera axes to stabilised image axes
    gps: GpsTrack | None
    frame_times: np.ndarray
    fps: float
    channel_order: str  # ACCL/GYRO channel order in GoPro's axes, e.g. "ZXY"
    channel_order_source: str  # where it came from: the file's ORIO or ORIN tag, or GoPro's table for a model
    camera_name: str  # DVNM and firmware, e.g. "GoPro Max (H19.03.01.30.00)"


def channels_to_camera(order: str) -> np.ndarray:
    """3 x 3 matrix taking ACCL/GYRO channels in `order` (e.g. "ZXY") to OpenCV camera axes."""
    if sorted(order.upper()) != ["X", "Y", "Z"]:
        raise InputError(f"unexpected GoPro channel order {order!r}")
    matrix = np.zeros((3, 3))
    for channel, letter in enumerate(order):
        row, sign = _GOPRO_TO_OPENCV[letter.upper()]
        matrix[row, channel] = sign * (1.0 if letter.isupper() else -1.0)
    return matrix


def _gpmf_parser():
    """py-gpmf-parser's module and extractor: in the video extra, not in a robot's install."""
    try:
        from py_gpmf_parser import pgfp
        from py_gpmf_parser.gopro_telemetry_extractor import GoProTelemetryExtractor
    except ImportError:
        raise InputError(
            "reading a GoPro's telemetry needs py-gpmf-parser, which this environment lacks: pip install "
            "py-gpmf-parser (in egotrav's video extra), or give the world's up direction"
        ) from None
    return pgfp, GoProTelemetryExtractor


def read_gopro_telemetry(path: str | Path) -> GoProTelemetry:
    """Read IMU, gravity, orientation and GPS from a GoPro MP4, all timed on the video clock."""
    path = Path(path)
    video = VideoFrames(path)  # validates that the file is a readable video first
    pgfp, GoProTelemetryExtractor = _gpmf_parser()
    extractor = GoProTelemetryExtractor(str(path))
    extractor.open_source()
    if not extractor.handle:
        raise NoTelemetry(f"{path} has no GoPro telemetry (GPMF) track")
    try:
        with output_to():  # the C parser prints progress
            accel, accel_t = extractor.extract_data("ACCL")
            gyro, gyro_t = extractor.extract_data("GYRO")
            gravity, gravity_t = extractor.extract_data("GRAV")
            orientation, orientation_t = extractor.extract_data("CORI")
            image_orientation, image_orientation_t = extractor.extract_data("IORI")
            gps, gps_t = extractor.extract_data("GPS5")
            fix, _ = extractor.extract_data("GPSF")
            precision, _ = extractor.extract_data("GPSP")
            tags = {key: _first_string(pgfp, extractor.handle, key) for key in ("ORIO", "ORIN", "DVNM")}
    finally:
        extractor.close()
    if len(accel) == 0 or len(gyro) == 0:
        raise InputError(f"{path} has a GoPro telemetry track without accelerometer or gyroscope data")
    firmware = str(video.metadata.get("firmware", "")).strip()
    order, order_source = channel_order_of(tags["ORIO"], tags["ORIN"], tags["DVNM"] or "", firmware)
    count = min(len(accel), len(gyro))
    to_camera = channels_to_camera(order)
    imu = ImuSamples(accel_t[:count], accel[:count] @ to_camera.T, gyro[:count] @ to_camera.T)
    if len(gravity):
        gravity = gravity / np.linalg.norm(gravity, axis=1, keepdims=True)
    track = None
    if len(gps):
        track = GpsTrack(
            gps_t,
            gps[:, 0],
            gps[:, 1],
            gps[:, 2],
            gps[:, 3],
            int(fix.max()) if len(fix) else 0,
            float(np.median(precision)) / 100 if len(precision) else float("nan"),
        )
    return GoProTelemetry(
        imu,
        gravity_t,
        gravity,
        orientation_t,
        orientation,
        image_orientation_t,
        image_orientation,
        track,
        video.timestamps(),
        video.fps or 0.0,
        order,
        order_source,
        f"{tags['DVNM'] or 'GoPro'} ({firmware or 'firmware unknown'})",
    )


#: A joint between two chapters may leave at most this many IMU sample intervals without a sample: more is a
#: stretch of the recording that no chapter holds (a chapter cut short), less than none an overlap.
MAX_JOINT_GAP_SAMPLES = 10


def read_recording_telemetry(source: VideoFrames) -> GoProTelemetry:
    """A GoPro video's telemetry; for a recording in chapters (ChapterFrames) every chapter's, joined on the
    recording's continuous clock."""
    from egotrav.io.chapters import ChapterFrames

    if not isinstance(source, ChapterFrames):
        return read_gopro_telemetry(source.path)
    parts: list[GoProTelemetry | None] = []
    for chapter in source.chapters:
        try:
            parts.append(read_gopro_telemetry(chapter.path))
        except NoTelemetry:
            parts.append(None)
    if all(part is None for part in parts):
        raise NoTelemetry(f"the chapters of {source.path.name} have no GoPro telemetry (GPMF) track")
    if any(part is None for part in parts):
        bare = source.chapters[parts.index(None)].path.name
        raise InputError(
            f"chapter {bare} has no GoPro telemetry track while the other chapters have one: the "
            "recording's IMU would have a hole there (a re-encoded chapter?)"
        )
    return join_chapters(
        [part for part in parts if part is not None], source.offsets, [chapter.path.name for chapter in source.chapters]
    )


def join_chapters(parts: list[GoProTelemetry], offsets: list[float], names: list[str]) -> GoProTelemetry:
    """Chapters' telemetry as one recording's: every time offset by its chapter's start on the recording's clock.
    The IMU at each joint must run on without overlap and without a gap of more than MAX_JOINT_GAP_SAMPLES
    sample intervals: otherwise the chapters are not one continuous recording, which is one sentence."""
    _check_joints(parts, offsets, names)

    def joined(field: str) -> np.ndarray:
        return np.concatenate([getattr(part, field) + offset for part, offset in zip(parts, offsets, strict=True)])

    def stacked(field: str) -> np.ndarray:
        return np.concatenate([getattr(part, field) for part in parts])

    imu = ImuSamples(
        np.concatenate([part.imu.t + offset for part, offset in zip(parts, offsets, strict=True)]),
        np.concatenate([part.imu.accel for part in parts]),
        np.concatenate([part.imu.gyro for part in parts]),
    )
    tracks = [(part.gps, offset) for part, offset in zip(parts, offsets, strict=True) if part.gps is not None]
    gps = None
    if tracks:
        t, lat, lon, alt, speed = (
            np.concatenate([getattr(track, name) + (offset if name == "t" else 0) for track, offset in tracks])
            for name in ("t", "lat", "lon", "alt", "speed")
        )
        gps = GpsTrack(
            t,
            lat,
            lon,
            alt,
            speed,
            max(track.fix for track, _ in tracks),
            float(np.median([track.dop for track, _ in tracks])),
        )
    first = parts[0]
    return GoProTelemetry(
        imu,
        joined("gravity_t"),
        stacked("gravity"),
        joined("orientation_t"),
        stacked("orientation"),
        joined("image_orientation_t"),
        stacked("image_orientation"),
        gps,
        joined("frame_times"),
        first.fps,
        first.channel_order,
        first.channel_order_source,
        first.camera_name,
    )


def _check_joints(parts: list[GoProTelemetry], offsets: list[float], names: list[str]) -> None:
    interval = float(np.median(np.concatenate([np.diff(part.imu.t) for part in parts])))
    for k in range(1, len(parts)):
        step = (offsets[k] + parts[k].imu.t[0]) - (offsets[k - 1] + parts[k - 1].imu.t[-1])
        if step <= 0 or step > MAX_JOINT_GAP_SAMPLES * interval:
            what = (
                f"overlaps the one before by {-step:.3f} s"
                if step <= 0
                else f"starts {step:.3f} s after the one before ends"
            )
            raise InputError(
                f"the IMU of chapter {names[k]} {what}, so {names[k - 1]} and {names[k]} are not one "
                "continuous recording (a chapter cut or edited?)"
            )


def channel_order_of(orio: str | None, orin: str | None, device_name: str, firmware: str) -> tuple[str, str]:
    """ACCL/GYRO channel order and where it came from: the ORIO tag (the parser has applied MTRX), else
    ORIN, else GoPro's documented order for the model; a model GoPro does not document is one sentence."""
    if orio:
        return orio, "the file's ORIO tag"
    if orin:
        return orin, "the file's ORIN tag"
    named = device_name.upper().replace(" ", "")
    model = next((m for m in DOCUMENTED_CHANNEL_ORDERS if m in named), None)
    model = model or FIRMWARE_MODELS.get(firmware[:3].upper())
    if model not in DOCUMENTED_CHANNEL_ORDERS:
        raise InputError(
            f"the GoPro {device_name or 'camera'} (firmware {firmware or 'unknown'}) writes no ORIO axis "
            "order and GoPro documents none for it (HERO5-HERO8 and Fusion only), so its IMU axes "
            "are unknown"
        )
    return DOCUMENTED_CHANNEL_ORDERS[model], f"GoPro's documented order for the {model}"


def in_image_axes(telemetry: GoProTelemetry) -> GoProTelemetry:
    """The telemetry in the stabilised image's axes (unchanged without IORI): accelerometer and gravity turned
    by IORI (Q, camera axes to image axes), and the image's own angular rate, Q w - w_Q, where w_Q is the
    stabilisation's turning rate (Q(t+h) Q(t-h)^-1 / 2h): the image turns as the camera does, less what the
    stabilisation takes out. Measured on the bundled walk over 1 s between keyframes: that rate leaves 0.24
    degrees of the reconstruction's turning unexplained, Q w alone 2.9 (the turning itself is 2.2)."""
    if len(telemetry.image_orientation) < 2:
        return telemetry
    key_times = telemetry.image_orientation_t
    keys = quaternions_to_rotations(telemetry.image_orientation[:, [1, 2, 3, 0]])  # IORI is (w, x, y, z)
    first, last = key_times[0], key_times[-1]

    def orientation(times: np.ndarray) -> np.ndarray:
        return interpolate_rotations(key_times, keys, np.clip(times, first, last))

    def turn(times: np.ndarray, vectors: np.ndarray) -> np.ndarray:
        return np.einsum("nij,nj->ni", orientation(times), vectors)

    imu, h = telemetry.imu, 1e-3
    t = np.clip(imu.t, first + h, last - h)
    stabilisation_rate = rotations_to_rotvecs(orientation(t + h) @ np.swapaxes(orientation(t - h), -1, -2)) / (2 * h)
    gyro = turn(t, imu.gyro) - stabilisation_rate
    turned = ImuSamples(imu.t, turn(imu.t, imu.accel), gyro, "stabilised image (OpenCV axes)")
    gravity = turn(telemetry.gravity_t, telemetry.gravity) if len(telemetry.gravity) else telemetry.gravity
    return dataclasses.replace(telemetry, imu=turned, gravity=gravity)


def image_axes_telemetry(source) -> GoProTelemetry | None:
    """The telemetry of a GoPro video source (its chapters joined) in its stabilised image's axes, or None for
    anything else (image folders, bags, videos without a GPMF track): what is compared with the video itself. A
    track that is there but cannot be used (axes unknown, no IMU data) is an InputError, not silence."""
    if not isinstance(source, VideoFrames):
        return None
    try:
        return in_image_axes(read_recording_telemetry(source))
    except NoTelemetry:
        return None


def gravity_of(telemetry: GoProTelemetry) -> tuple[np.ndarray, np.ndarray]:
    """Gravity directions over time: GoPro's own GRAV, or the averaged accelerometer where it has none."""
    if len(telemetry.gravity):
        return telemetry.gravity_t, telemetry.gravity
    return gravity_from_accelerometer(telemetry.imu)


def _first_string(pgfp, handle, key: str) -> str | None:
    """The first string value stored under `key` (e.g. ORIO) in the telemetry, if any."""
    for index in range(pgfp.GetNumberPayloads(handle)):
        size = pgfp.GetPayloadSize(handle, index)
        resource = pgfp.GetPayloadResource(handle, 0, size)
        payload = pgfp.GetPayload(handle, resource, index, size)
        ok, stream = pgfp.GPMF_Init(payload, size)
        if ok != pgfp.GPMF_ERROR.GPMF_OK:
            continue
        if (
            pgfp.GPMF_FindNext(stream, pgfp.Str2FourCC(key), pgfp.GPMF_RECURSE_LEVELS_AND_TOLERANT)
            == pgfp.GPMF_ERROR.GPMF_OK
        ):
            raw = pgfp.GPMF_RawData(stream)
            return (raw if isinstance(raw, bytes) else bytes(raw)).split(b"\0")[0].decode("ascii", "replace").strip()
    return None


def gyro_gravity_residual(imu: ImuSamples, gravity_t: np.ndarray, gravity: np.ndarray) -> float:
    """How well the gyroscope explains the turning of the gravity vector, as a fraction of that turning.

    Gravity is fixed in the world, so in the camera it turns as d g / dt = -w x g. A right axis mapping
    leaves a small residual (GoPro's GRAV is filtered, so not zero); a wrong one is of the order of 1.
    """
    rate = np.gradient(gravity, gravity_t, axis=0)
    w = np.column_stack([np.interp(gravity_t, imu.t, imu.gyro[:, i]) for i in range(3)])
    residual = rate + np.cross(w, gravity)
    return float(np.linalg.norm(residual, axis=1).mean() / np.linalg.norm(rate, axis=1).mean())
