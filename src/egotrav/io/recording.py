"""One value for everything a verb reads about a recording: its frames and their clock, its IMU, and (for
the verbs after `poses`) the camera trajectory and calibration with their formats.

A video carries its own clock (a GoPro recording split into chapter files is one video: given one chapter,
its siblings in the same folder are found and joined, see egotrav.io.chapters); an image folder needs a
times file or a frame rate; a ROS bag needs its image topic (and its IMU topic for metric scale).
`egotrav poses` writes the recording into poses.json, so a later verb given the poses folder reads the same
frames on the same clock without the flags being repeated, and takes the trajectory and calibration from
that folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from egotrav.errors import InputError
from egotrav.io.chapters import ChapterFrames, chapters_beside, checked_chapters, recording_name
from egotrav.io.rosbag import BagFrames, is_bag
from egotrav.io.video import ImageFolderFrames, VideoFrames

#: What Recording.frames opens (a GoPro recording's chapters are a VideoFrames too: ChapterFrames).
FrameSource = VideoFrames | ImageFolderFrames | BagFrames

TrajectoryFormat = Literal["tum", "kitti", "orbslam3"]
CalibrationFormat = Literal["orbslam3", "opencv", "kitti", "intrinsics", "orfd"]


class Recording(BaseModel):
    """A video file, an image folder (with `times` or `fps`) or a ROS 1/2 bag (with `image_topic`), and what
    is known of its camera's motion and model."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    path: Path = Field(
        description="Video file, image folder or ROS bag (for a GoPro recording in chapters, its first chapter)."
    )
    chapters: tuple[Path, ...] | None = Field(
        None,
        description="The chapter files of a GoPro recording (GX010042.MP4, "
        "GX020042.MP4, ...), in order, joined into one recording; None: a "
        "chapter's siblings are found in its folder.",
    )
    times: Path | None = Field(None, description="Timestamps file for an image folder (one per image, seconds).")
    fps: float | None = Field(None, gt=0, description="Frame rate of an image folder without a times file.")
    image_topic: str | None = Field(None, description="Image topic of a ROS bag.")
    imu_topic: str | None = Field(None, description="IMU topic of a ROS bag (sensor_msgs/Imu), for metric scale.")
    depth_topic: str | None = Field(
        None,
        description="Depth image topic of a ROS bag (sensor_msgs/Image, 16UC1 in "
        "map.depth_scale units per metre or 32FC1 metres), pixel-aligned with the images.",
    )
    pose_topic: str | None = Field(
        None,
        description="Pose topic of a ROS bag: nav_msgs/Odometry (carried to the "
        "camera by /tf_static) or geometry_msgs/PoseStamped (the camera's pose).",
    )
    trajectory: Path | None = Field(None, description="Camera trajectory file.")
    trajectory_format: TrajectoryFormat = Field("tum", description="tum, kitti (with times) or orbslam3.")
    calibration: Path | None = Field(None, description="Calibration file.")
    calibration_format: CalibrationFormat | None = Field(None, description="None: told from the file's content.")
    camera: int = Field(0, ge=0, le=3, description="KITTI camera 0..3 (P0..P3) in a KITTI calib.txt.")
    points: Path | None = Field(
        None,
        description="3D points (PLY) in the trajectory's world, for hidden "
        "footsteps and off-ground pixels; `egotrav poses` writes points.ply.",
    )
    depth: Path | None = Field(
        None,
        description="Folder of depth images aligned with the frames, one per frame "
        "in name order (16-bit, scene.depth_scale units per metre, or float metres), for "
        "hidden footsteps.",
    )

    @model_validator(mode="before")
    @classmethod
    def _chapter_list(cls, values):
        """`path` may be a list of files: one is the recording, several are a GoPro recording's chapters."""
        if isinstance(values, dict) and isinstance(values.get("path"), (list, tuple)):
            files = list(values["path"])
            values = {
                **values,
                "path": files[0] if files else None,
                "chapters": tuple(files) if len(files) > 1 else None,
            }
        return values

    @property
    def name(self) -> str:
        """The recording's name (GX0042 for a GoPro recording's chapters, else the file's stem or the folder's
        name): the dataset's `recording` column."""
        return recording_name(self.path)

    def video_files(self) -> list[Path]:
        """The video's files: its chapters in order (given, or found beside the one given), else the one file;
        files that are not one GoPro recording's chapters, or a set missing one, are one sentence."""
        return checked_chapters(self.chapters) if self.chapters else chapters_beside(self.path)

    def frames(self, tolerant: bool = False):
        """The frame source, opened and checked: VideoFrames, ImageFolderFrames or BagFrames (which needs its
        image topic). `tolerant`: an image folder yields unreadable images as None instead of stopping (a
        video cannot go on past a damaged stretch, so it still stops with one sentence)."""
        if not self.path.exists():
            raise InputError(f"{self.path} does not exist")
        if is_bag(self.path):
            if self.image_topic is None:
                raise InputError(f"{self.path} is a ROS bag: pass --image-topic to say which images to use")
            return BagFrames(self.path, self.image_topic)
        if self.path.is_dir():
            return ImageFolderFrames(self.path, self.times, self.fps, tolerant)
        files = self.video_files()
        return ChapterFrames(files) if len(files) > 1 else VideoFrames(self.path)

    def clock(self) -> Recording:
        """Only where the frames and their clock come from, with absolute paths: what poses.json keeps."""
        files = self.video_files() if self.path.is_file() else [self.path]
        chapters = tuple(f.resolve() for f in files) if len(files) > 1 else None
        return Recording(
            path=files[0].resolve(),
            chapters=chapters,
            times=self.times.resolve() if self.times else None,
            fps=self.fps,
            image_topic=self.image_topic,
            imu_topic=self.imu_topic,
        )

    def same_source(self, other: Recording) -> bool:
        mine, theirs = self.clock(), other.clock()
        return (mine.path, mine.chapters) == (theirs.path, theirs.chapters)
