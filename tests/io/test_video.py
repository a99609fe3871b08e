import types

import av
import cv2
import numpy as np
import pytest

from egotrav.errors import InputError
from egotrav.io.recording import Recording
from egotrav.io.video import ImageFolderFrames, VideoFrames, write_video
from egotrav.synthetic import CityBlockLoop


def test_gopro_video_frames_have_exact_presentation_times(gopro_video):
    video = VideoFrames(gopro_video)
    assert (video.width, video.height) == (848, 480)
    times = video.timestamps()
    assert len(times) == 315
    assert np.allclose(times, np.arange(315) * 1001 / 30000, atol=1e-9)


def test_decoding_streams_and_indexes_frames_from_zero(gopro_video, data_dir):
    frames = iter(VideoFrames(gopro_video))
    assert isinstance(frames, types.GeneratorType)
    decoded = {}
    for frame in frames:
        if frame.index in (59, 60, 61):
            decoded[frame.index] = frame
        if frame.index == 61:
            break
    # The hand-labelled image frame_060.png is the 61st decoded frame: it matches frame 60, not its neighbours.
    labelled = cv2.imread(str(data_dir / "gopro_max_walk/labels/images/frame_060.png")).astype(float)
    error = {index: np.abs(f.image.astype(float) - labelled).mean() for index, f in decoded.items()}
    assert error[60] < 1.0 and error[60] < 0.5 * min(error[59], error[61])
    assert decoded[60].timestamp == pytest.approx(60 * 1001 / 30000)


def test_image_folder_times_from_file_or_fps(kitti_dir, tmp_path):
    frames = ImageFolderFrames(kitti_dir / "image_0", times=kitti_dir / "times.txt")
    assert (frames.width, frames.height) == (1226, 370)
    assert frames.timestamps()[1] == pytest.approx(0.1044989)
    first = next(iter(frames))
    assert first.index == 0 and first.image.shape == (370, 1226, 3)
    assert ImageFolderFrames(kitti_dir / "image_0", fps=10).timestamps()[-1] == pytest.approx(1.0)
    with pytest.raises(InputError, match="--times FILE or --fps"):
        ImageFolderFrames(kitti_dir / "image_0")
    (tmp_path / "short_times.txt").write_text("0\n0.1\n")
    with pytest.raises(InputError, match="2 timestamps for 11 images"):
        ImageFolderFrames(kitti_dir / "image_0", times=tmp_path / "short_times.txt")


def test_bad_videos_get_one_sentence(gopro_video, tmp_path):
    truncated = tmp_path / "truncated.mp4"
    truncated.write_bytes(gopro_video.read_bytes()[:1_000_000])
    with pytest.raises(InputError, match="not a readable video"):
        VideoFrames(truncated)
    (tmp_path / "notes.mp4").write_text("not a video")
    with pytest.raises(InputError, match="not a readable video"):
        VideoFrames(tmp_path / "notes.mp4")
    with pytest.raises(InputError, match="does not exist"):
        Recording(path=tmp_path / "missing.mp4").frames()
    with pytest.raises(InputError, match="holds no images"):
        Recording(path=tmp_path).frames()


def write_plain_video(path, frames=5, size=(64, 48)) -> None:
    """An MP4 with no telemetry track, as a phone or a webcam writes."""
    with av.open(str(path), "w") as container:
        stream = container.add_stream("mpeg4", rate=10)
        stream.width, stream.height, stream.pix_fmt = size[0], size[1], "yuv420p"
        for index in range(frames):
            image = np.full((size[1], size[0], 3), 40 * index, np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)


def test_a_plain_video_decodes_every_frame(tmp_path):
    write_plain_video(tmp_path / "plain.mp4")
    frames = list(VideoFrames(tmp_path / "plain.mp4"))
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert np.allclose([f.timestamp for f in frames], np.arange(5) / 10)


def test_an_image_folder_of_several_sizes_is_one_sentence(tmp_path):
    """Refused at once from the files' headers; an image whose decoded size differs (a JPEG turned by its EXIF
    orientation) is refused when it is read."""
    folder = tmp_path / "mixed"
    folder.mkdir()
    for name, size in (("a.png", (40, 60)), ("b.png", (40, 60)), ("c.png", (30, 60))):
        cv2.imwrite(str(folder / name), np.zeros((*size, 3), np.uint8))
    with pytest.raises(InputError, match=r"c.png is 60x30, but a.png is 60x40"):
        ImageFolderFrames(folder, fps=5)
    (folder / "c.png").unlink()
    frames = ImageFolderFrames(folder, fps=5)
    frames.files[1] = folder / "b_turned.png"  # as the decoder would see it after an EXIF turn
    cv2.imwrite(str(frames.files[1]), np.zeros((60, 40, 3), np.uint8))
    with pytest.raises(InputError, match=r"b_turned.png is 40x60, but a.png is 60x40"):
        list(frames)


def test_the_same_frames_encode_to_the_same_bytes(tmp_path):
    """A clip written twice is one clip: benchmarks and tests compare what COLMAP makes of it."""
    walk = CityBlockLoop(duration=3.0, start=70.0)
    frames = [walk.render(t).rgb for t in walk.frame_times]
    first, second = (write_video(frames, tmp_path / f"{name}.mp4", 10.0) for name in ("a", "b"))
    assert first.read_bytes() == second.read_bytes()
