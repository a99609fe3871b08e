"""GoPro chapters: found beside one another, ordered, refused with a chapter missing, joined on one clock; the
bundled walk cut into three chapters plays the whole walk's frames and telemetry, and gets its labels."""

import json

import cv2
import numpy as np
import pytest

from egotrav.config import load_profile
from egotrav.errors import InputError
from egotrav.io.chapters import ChapterFrames, chapter_of, chapters_beside, checked_chapters, write_chapters
from egotrav.io.gopro import (GoProTelemetry, image_axes_telemetry, join_chapters, read_gopro_telemetry,
                              read_recording_telemetry)
from egotrav.io.imu import ImuSamples
from egotrav.io.recording import Recording
from egotrav.io.video import VideoFrames

from .test_video import write_plain_video


def touch(folder, *names):
    for name in names:
        (folder / name).write_bytes(b"")
    return [folder / name for name in names]


def test_gopro_chapter_names():
    assert (chapter_of("GX020042.MP4").recording, chapter_of("GX020042.MP4").number) == ("GX0042", 2)
    assert (chapter_of("gh010007.mp4").recording, chapter_of("gh010007.mp4").number) == ("GH0007", 1)
    assert (chapter_of("GOPR0042.MP4").recording, chapter_of("GOPR0042.MP4").number) == ("GOPR0042", 1)
    assert (chapter_of("GP010042.MP4").recording, chapter_of("GP010042.MP4").number) == ("GOPR0042", 2)
    assert chapter_of("walk.mp4") is None and chapter_of("GX0100421.MP4") is None
    assert Recording(path="GX030042.MP4").name == "GX0042" and Recording(path="a/walk.mp4").name == "walk"


def test_one_chapter_finds_its_siblings_in_chapter_order(tmp_path, capsys):
    touch(tmp_path, "GX030042.MP4", "GX010042.MP4", "GX020042.MP4", "GX010043.MP4", "GH010042.MP4", "notes.txt")
    found = chapters_beside(tmp_path / "GX030042.MP4")
    assert [p.name for p in found] == ["GX010042.MP4", "GX020042.MP4", "GX030042.MP4"]
    assert "3 chapters of GoPro recording GX0042" in capsys.readouterr().err
    assert chapters_beside(tmp_path / "GX010043.MP4") == [tmp_path / "GX010043.MP4"]  # one chapter: a plain video
    touch(tmp_path, "GOPR0050.MP4", "GP020050.MP4", "GP010050.MP4")
    found = chapters_beside(tmp_path / "GP010050.MP4")
    assert [p.name for p in found] == ["GOPR0050.MP4", "GP010050.MP4", "GP020050.MP4"]


def test_a_set_with_a_chapter_missing_is_refused(tmp_path):
    first, third = touch(tmp_path, "GX010042.MP4", "GX030042.MP4")
    with pytest.raises(InputError, match="chapter 2 of GoPro recording GX0042 is missing .*hole in its clock"):
        Recording(path=third).frames()
    with pytest.raises(InputError, match="chapter 2 of GoPro recording GX0042 is missing among the files given"):
        checked_chapters([third, first])
    with pytest.raises(InputError, match="2 GoPro recordings"):
        checked_chapters(touch(tmp_path, "GX010001.MP4", "GX020002.MP4"))
    with pytest.raises(InputError, match="walk.mp4 is not named as a GoPro chapter"):
        Recording(path=[first, *touch(tmp_path, "walk.mp4")]).frames()


def test_chapters_play_as_one_video_on_one_clock(tmp_path):
    for name in ("GX010007.MP4", "GX020007.MP4", "GX030007.MP4"):
        write_plain_video(tmp_path / name, frames=5)  # 10 fps: each chapter lasts 0.5 s
    recording = Recording(path=tmp_path / "GX020007.MP4")
    frames = recording.frames()
    assert isinstance(frames, ChapterFrames) and frames.offsets == pytest.approx([0.0, 0.5, 1.0])
    assert frames.timestamps() == pytest.approx(np.arange(15) / 10)
    assert [(f.index, round(f.timestamp, 6)) for f in frames] == [(i, round(i / 10, 6)) for i in range(15)]
    assert frames.declared_frames == 15
    clock = recording.clock()  # what poses.json keeps: every chapter, so later verbs read the same frames
    assert [p.name for p in clock.chapters] == ["GX010007.MP4", "GX020007.MP4", "GX030007.MP4"]
    assert Recording.model_validate(clock.model_dump(mode="json")).same_source(recording)
    given = Recording(path=[tmp_path / "GX020007.MP4", tmp_path / "GX010007.MP4"])  # a list: just these two
    assert given.frames().timestamps() == pytest.approx(np.arange(10) / 10) and given.name == "GX0007"


def part(imu_t):
    n = len(imu_t)
    imu = ImuSamples(np.asarray(imu_t, float), np.zeros((n, 3)), np.zeros((n, 3)))
    empty, quaternions = np.zeros(0), np.zeros((0, 4))
    return GoProTelemetry(imu, empty, np.zeros((0, 3)), empty, quaternions, empty, quaternions, None, np.arange(3) / 3,
                          3.0, "ZXY", "the file's ORIO tag", "GoPro")


def test_joined_telemetry_runs_on_and_a_gap_or_an_overlap_is_refused():
    chapter = part(np.arange(200) * 0.005)  # 1 s at 200 Hz
    joined = join_chapters([chapter, chapter], [0.0, 1.0], ["GX010001.MP4", "GX020001.MP4"])
    assert joined.imu.t == pytest.approx(np.arange(400) * 0.005) and len(joined.frame_times) == 6
    with pytest.raises(InputError, match="GX020001.MP4 overlaps the one before by 0.095 s"):
        join_chapters([chapter, chapter], [0.0, 0.9], ["GX010001.MP4", "GX020001.MP4"])
    with pytest.raises(InputError, match="GX020001.MP4 starts 0.505 s after the one before ends"):
        join_chapters([chapter, chapter], [0.0, 1.5], ["GX010001.MP4", "GX020001.MP4"])


# --- the bundled walk in chapters ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def walk_chapters(gopro_video, tmp_path_factory):
    """The walk in three chapters, cut at 3.003 s and 7.007 s (frames 90 and 210)."""
    return write_chapters(gopro_video, tmp_path_factory.mktemp("chapters"), [3.0, 7.0])


def test_chapters_play_the_whole_walks_frames_on_its_clock(walk_chapters, gopro_video):
    whole, chapters = list(VideoFrames(gopro_video)), list(Recording(path=walk_chapters[1]).frames())
    assert len(chapters) == len(whole) == 315
    for ours, theirs in zip(chapters, whole, strict=True):  # decoded from each chapter's first keyframe on
        assert ours.index == theirs.index and ours.timestamp == pytest.approx(theirs.timestamp, abs=1e-9)
        assert np.array_equal(ours.image, theirs.image), ours.index


#: One frame in each chapter.
LABELLED_FRAMES = (60, 150, 250)


def test_each_chapter_keeps_its_telemetry_and_they_join_into_the_walks(walk_chapters, gopro_video):
    whole = read_gopro_telemetry(gopro_video)
    chapters = [read_gopro_telemetry(path) for path in walk_chapters]
    assert [len(c.frame_times) for c in chapters] == [90, 120, 105]
    assert all(len(c.imu.t) > 500 and len(c.gravity_t) for c in chapters)
    joined = read_recording_telemetry(Recording(path=walk_chapters[0]).frames())
    assert len(joined.imu.t) == len(whole.imu.t) and np.array_equal(joined.imu.gyro, whole.imu.gyro)
    # GoPro's parser times a chapter's samples from that chapter's payloads alone: within a millisecond or two.
    assert np.abs(joined.imu.t - whole.imu.t).max() < 0.003
    assert np.abs(joined.frame_times - whole.frame_times).max() < 1e-9
    # What `egotrav poses` reads of them, in the image's axes: the same gravity; the image's turning rate is
    # the same but where a sample's 2 ms moves it across a step of the stabilisation's rate (30 Hz IORI): measured
    # 99 of 2082 samples off by more than 0.01 rad/s.
    ours, theirs = (image_axes_telemetry(frames) for frames in (Recording(path=walk_chapters[2]).frames(),
                                                                VideoFrames(gopro_video)))
    assert np.array_equal(ours.gravity, theirs.gravity)
    assert np.mean(np.abs(ours.imu.gyro - theirs.imu.gyro).max(axis=1) > 0.01) < 0.06


def test_the_walk_in_chapters_gets_the_whole_walks_labels(walk_chapters, gopro_poses, tmp_path):
    """The walk's poses with the chapters' frames, against the walk itself: the same labels, bit for bit. The
    chapters' frames, clock and telemetry are the walk's (above; the IMU's samples timed within 3 ms), which is
    what `egotrav poses` maps: mapping them again took 143 s of the suite."""
    from egotrav.annotate.pipeline import run_annotate
    from egotrav.io.posed import PosedRecording

    whole, _ = gopro_poses
    (tmp_path / "frames.txt").write_text("".join(f"{i}\n" for i in LABELLED_FRAMES))
    labels = {}
    for name, recording in (("chapters", Recording(path=walk_chapters[1])), ("whole", None)):
        summary = run_annotate(PosedRecording.open(recording, poses=whole), tmp_path / name, load_profile("urban"),
                               select=f"list:{tmp_path / 'frames.txt'}")
        assert summary.written == len(LABELLED_FRAMES)
        records = [json.loads(line) for line in (tmp_path / name / "manifest.jsonl").read_text().splitlines()]
        labels[name] = {r["frame"]: (r, cv2.imread(str(tmp_path / name / "labels" / f"{r['id']}.png"), 0))
                        for r in records}
        assert {r["recording"] for r in records} == {"GX0042" if name == "chapters" else "max-heromode"}
    for frame in LABELLED_FRAMES:
        (ours, mine), (whole_record, theirs) = labels["chapters"][frame], labels["whole"][frame]
        assert ours["timestamp"] == pytest.approx(whole_record["timestamp"], abs=1e-9)
        assert ours["footsteps"] == whole_record["footsteps"] and np.array_equal(mine, theirs), frame
