"""Typed configuration for every stage. Every threshold lives here, with its meaning and unit.

Profiles (configs/urban.yaml, configs/field.yaml) set the paper's values; command-line flags override a
profile field by field, and each command writes the resolved config beside its outputs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from egotrav.errors import InputError
from egotrav.files import write_text

PROFILE_DIR = Path(__file__).parent / "configs"
#: Every config model: unknown fields and non-finite numbers (NaN, infinity) are refused before any work.
STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


class FootstepsConfig(BaseModel):
    """Where the walker's future footsteps fall in each frame (paper eq. 1-2)."""

    model_config = STRICT

    height: float | None = Field(
        None,
        gt=0,
        description="H: camera height above the ground, metres. No default: a wrong height moves every footstep.",
    )
    horizon: float = Field(
        3.0,
        gt=0,
        description="T': seconds of future trajectory after each frame whose "
        "positions become footsteps (urban 3 s, field 4.5 s).",
    )
    prompts: int = Field(3, ge=1, description="n_p: footsteps chosen by farthest point sampling as prompts.")
    min_depth: float = Field(
        0.3,
        gt=0,
        description="Footsteps nearer than this many metres in front of the camera (or behind it) are dropped.",
    )
    up: tuple[float, float, float] | None = Field(
        None, description="World up direction; None takes the trajectory's own (z, or -y for KITTI)."
    )


class PosesConfig(BaseModel):
    """Keyframes, structure from motion (COLMAP), gravity and metric scale for `egotrav poses`."""

    model_config = STRICT

    keyframes_per_second: float = Field(5.0, gt=0, description="Keyframes taken per second of video (at most).")
    min_keyframes: int = Field(
        20,
        ge=3,
        description="A clip shorter than this many keyframes at "
        "keyframes_per_second is sampled faster, up to every frame: measured on the "
        "11-frame KITTI 06 clip, 6 keyframes gave the incremental mapper no model, 11 "
        "registered with 0.04 % ATE.",
    )
    min_parallax_px: float = Field(
        1.0,
        ge=0,
        description="A candidate keyframe whose median optical flow from "
        "the last keyframe is below this many pixels (standing still) is skipped.",
    )
    mapper: Literal["auto", "incremental", "global"] = Field(
        "auto",
        description="COLMAP's mapper. 'auto': incremental (retried with mapping_attempts seeds, then, when too "
        "few keyframes register, on denser keyframes: retry_keyframe_factor), and the global one (GLOMAP) as "
        "well when no incremental reconstruction is acceptable (it registers less than "
        "min_registered_fraction, or disagrees with the gravity vector or a level track beyond its check's "
        "limit), keeping the better. Measured "
        "here at default flags: both registered every keyframe of the GoPro walk, its re-encoded copy and "
        "kitti_turn, incremental in 70-80 % of the global one's time and with 0.59 against 0.65 % ATE on "
        "kitti_turn; on 6 keyframes of KITTI 06 only the global one made a model.",
    )
    retry_keyframe_factor: float = Field(
        2.0,
        ge=1,
        description="A clip (or chunk) whose incremental reconstructions all "
        "register fewer than min_registered_fraction of its keyframes is mapped once more on keyframes chosen at "
        "this many times keyframes_per_second (up to every frame) before any "
        "other mapper is tried; poses.json's keyframe_retry says so. 1: no "
        "retry. Measured: KITTI 06 at 6 keyframes gave the incremental mapper no "
        "model; retried on its 11 frames, it registered all.",
    )
    min_registered_fraction: float = Field(
        0.95,
        gt=0,
        le=1,
        description="Share of the keyframes a reconstruction "
        "must register; below it 'auto' tries the other mapper and the "
        "registered check fails.",
    )
    camera_model: str = Field(
        "RADIAL_FISHEYE",
        description="COLMAP camera model estimated without --calib. "
        "The fisheye models fit action-camera lenses (measured on the bundled GoPro walk); "
        "SIMPLE_RADIAL suits phones.",
    )
    focal_prior: float = Field(
        0.44,
        gt=0,
        description="Starting focal length as a fraction of the image width "
        "(0.44 for a GoPro's wide mode; about 0.8 for a phone).",
    )
    sequential_overlap: int = Field(10, ge=1, description="Each keyframe is matched with this many following ones.")
    init_min_tri_angle: float = Field(
        4.0,
        gt=0,
        description="Degrees of triangulation angle the initial pair "
        "needs; COLMAP's default (16) rejects short walking clips.",
    )
    min_model_size: int = Field(5, ge=3, description="Smallest number of registered keyframes kept as a model.")
    mapping_attempts: int = Field(
        3,
        ge=1,
        description="Incremental mapping is seeded and repeated with the next "
        "seed, up to this many times, while its reconstruction is not acceptable (see "
        "mapper).",
    )
    max_gravity_spread_deg: float = Field(
        5.0,
        gt=0,
        description="Mean angle between the per-keyframe up "
        "directions (reconstructed rotation times measured gravity) above "
        "which a reconstruction is retried; a good one measures about 2.",
    )
    ground_image_fraction: float = Field(
        0.4,
        gt=0,
        le=1,
        description="Points seen in this bottom fraction of the images are the ground candidates for the plane fit.",
    )
    ground_image_width_fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description="... and in this central fraction of "
        "their width, where the path ahead is (hedges, planters and parked "
        "cars stand at the sides). Measured on a re-encoded copy of the "
        "walk: the full width found a plane 0.4 m above the sidewalk (the "
        "walk came out 45 % long), the central half the sidewalk.",
    )
    ground_inlier_fraction: float = Field(
        0.02,
        gt=0,
        description="RANSAC inlier distance for the ground plane, "
        "as a fraction of the camera's median height above it.",
    )
    max_ground_tilt_deg: float = Field(
        10.0,
        gt=0,
        le=90,
        description="The ground plane is sought within this "
        "many degrees of the up direction (gravity, or the track's), and the "
        "ground_vs_up check fails beyond it.",
    )
    track_up_prior_weight: float = Field(
        0.1,
        gt=0,
        description="Without gravity data, the weight of the cameras' "
        "own image-up axis against the level-motion constraint in the track's "
        "up direction (see egotrav.poses.scale.track_up).",
    )
    track_up_span_s: float = Field(
        1.0,
        gt=0,
        description="Seconds between the camera positions whose "
        "displacements the track's up is judged by (a step or two, so a walker's bob "
        "and sway average out).",
    )
    scale_tolerance: float = Field(
        0.15,
        gt=0,
        description="Relative disagreement between scale sources above "
        "which poses.json marks them inconsistent (the scale_sources check), and "
        "between the metric scales of a recording's chunks, chained through their "
        "shared keyframes (the scale_along_track check).",
    )
    camera_height_range_m: tuple[float, float] = Field(
        (0.8, 2.2),
        description="Plausible camera heights above the ground, metres (walking: chest to head "
        "height); a height outside fails the camera_height check. A car's camera is about 1.2-1.8 m.",
    )
    max_reprojection_error_px: float = Field(
        2.0,
        gt=0,
        description="Mean reprojection error above which the "
        "reprojection check fails (good reconstructions here: 0.3-0.8 px).",
    )
    max_track_slope_deg: float = Field(
        5.0,
        gt=0,
        description="Slope of the camera heights over the distance "
        "travelled, against the fitted ground, above which the track_level check "
        "fails: a walker keeps the camera's height; a wrong ground plane does not "
        "(the failure this catches fell 22 degrees).",
    )
    min_ground_support: float = Field(
        0.08,
        ge=0,
        le=1,
        description="Share of the ground candidates the fitted "
        "ground plane must hold (the ground_support check). Measured on copies of the "
        "bundled walk: 0.15-0.22 where the walk's length came out within 5 %; 0.02-0.04 "
        "where it came out 30-150 % off (an upside-down camera, a frozen stretch, a "
        "blurred re-encoding, every third frame: the reconstruction or its ground was "
        "wrong).",
    )
    height_windows: int = Field(
        3,
        ge=2,
        description="The height_along_track check splits the keyframes into this many runs of consecutive ones.",
    )
    max_height_spread: float = Field(
        0.15,
        gt=0,
        description="The height_along_track check: the camera's height above the ground under it, measured in "
        "each run of keyframes (height_windows), its largest over its smallest less 1. The height does not change "
        "along a walk, so a spread is the map's scale changing along the track, which one height scale hides. "
        "Measured: 0.003-0.014 on the 640x360 walk's 60 s chunks as mapped, 0.011-0.039 on 20 s ones; on the "
        "synthetic walk with the "
        "map's scale growing by k from start to end, 0.004 at k = 0, 0.07 at 0.1, 0.14 at 0.2, 0.21 at 0.3 "
        "and 0.27 at 0.4 (the runs' medians sit at a sixth, a half and five sixths of the track).",
    )
    height_excursion_window_s: float = Field(
        5.0,
        gt=0,
        description="The height_excursion check compares each keyframe's camera height with the median of the "
        "keyframes within half this many seconds of it.",
    )
    max_height_excursion: float = Field(
        0.5,
        gt=0,
        description="The height_excursion check: the farthest a keyframe's camera height strays from its "
        "neighbours' (height_excursion_window_s), as a fraction of the camera height; above it mapping tries "
        "another seed, then the check fails. Measured: 0.02-0.06 on good reconstructions (the 640x360 walk, its "
        "20 s chunks played forward and back, the synthetic loop's corner); 1.57 on a chunk the mapper folded "
        "(ten cameras 2.6 m below the rest, its path 20 % long, every other check passing); a stair climbed "
        "at 0.3 m/s for 4 s, 0.01 (the running median follows it).",
    )
    max_step_ratio: float = Field(
        6.0,
        gt=1,
        description="The step_consistency check: the longest step between "
        "consecutive keyframes per pixel of optical flow between them, against the median "
        "step per pixel. Measured: 1.5-1.9 on good reconstructions of the walk, 1.4-4.1 on "
        "the KITTI clips (a car turning sees more flow per metre), 7.4-11 on "
        "the broken ones above (a step the images do not show).",
    )
    max_focal_change: float = Field(
        0.10,
        ge=0,
        description="The camera_estimate check: refining an estimated "
        "camera may move its focal length further than this fraction from the prior "
        "only while it improves the reprojection error by at least "
        "min_refinement_gain. Measured: the GoPro walk and its copies moved 0.2-3 % "
        "(6-9 % gain), a 70 % crop of it 41 % (15 %, the prior was wrong), its first "
        "4 s 15 % for 3.5 % (focal and distortion traded off: the path came out 17 % "
        "long).",
    )
    min_refinement_gain: float = Field(0.10, ge=0, lt=1, description="See max_focal_change.")
    max_imu_rotation_residual_deg: float = Field(
        1.0,
        gt=0,
        description="Mean angle per keyframe interval the "
        "gyroscope leaves unexplained in the video's rotation, above "
        "which the imu_vs_video check fails (wrong axes or clock).",
    )
    chunk_seconds: float = Field(
        60.0,
        gt=0,
        description="A recording longer than this is mapped in chunks of "
        "this many seconds, each on its own (its own COLMAP database, scale and checks, "
        "in chunks/NNN/), chained into one trajectory by a similarity fitted on their "
        "shared keyframes; memory and time per keyframe then stay those of a chunk. "
        "Measured (2-core EPYC, the 640x360 walk played forward and back): 60 s chunks mapped "
        "the 16x copy (168 s, 840 keyframes) at 1.44 s per keyframe, 659 MB in the largest "
        "process and 740 MB in all; 20 s chunks the 8x copy at 1.88 s (each keyframe mapped "
        "1.7 times). Longer chunks map fewer keyframes twice but cost more per keyframe "
        "(incremental mapping 0.37 s per keyframe of a 100-keyframe chunk, 0.50 of a "
        "300-340 one): on that line 120 s chunks (not measured) would be about as fast, with "
        "twice the memory and half the chunks to spread over machines.",
    )
    chunk_overlap_seconds: float = Field(
        6.0,
        gt=0,
        description="Seconds consecutive chunks share: every frame's "
        "footstep horizon must lie whole inside one chunk, so at least the "
        "longest profile's horizon (4.5 s field) plus a margin for keyframes "
        "that do not register at a chunk's ends. Each keyframe of an overlap is mapped twice "
        "(its features and matches are copied): measured on the 8x walk in 20 s chunks, "
        "6 s gave 1.46 times the 1x clip's seconds per keyframe and 10 s 1.76 times, "
        "every check passing and the junction residuals at most 0.05 % and 0.11 % of "
        "the shared path.",
    )
    max_junction_residual: float = Field(
        0.05,
        gt=0,
        description="The junction check between two chunks: the "
        "RMS distance of their shared keyframes after the similarity fit, as a "
        "fraction of the path those keyframes span.",
    )

    @model_validator(mode="after")
    def _overlap_inside_chunk(self) -> PosesConfig:
        if self.chunk_overlap_seconds >= self.chunk_seconds:
            raise ValueError(
                f"chunk_overlap_seconds ({self.chunk_overlap_seconds}) must be shorter than "
                f"chunk_seconds ({self.chunk_seconds})"
            )
        return self


class PromptConfig(BaseModel):
    """Prompt segmentation (paper step 3): proposals from the prompts, then the area and contour filters."""

    model_config = STRICT

    model: str = Field("classical", description="'classical' (no learned weights) or a Hugging Face SAM id or folder.")
    batch_size: int = Field(
        4, ge=1, description="Frames given to the prompt model at once (SAM embeds them in one forward pass)."
    )
    working_width: int = Field(
        424,
        ge=64,
        description="The classical segmenter works at this image width "
        "(GrabCut's cost grows with the pixel count); masks come back at full size.",
    )
    seed_radius: float = Field(
        0.012,
        gt=0,
        description="Each prompt marks a disk of sure foreground with this radius, as a fraction of the image width.",
    )
    grabcut_iterations: int = Field(5, ge=1, description="GrabCut refinement iterations per proposal.")
    corridor_width_m: float = Field(
        1.2,
        ge=0,
        description="The walker's swept path: this many metres around "
        "the footstep track (projected with each footstep's depth) seed GrabCut as "
        "probable foreground. 0 seeds only the prompts' convex hull. On the two hand-labelled GoPro "
        "frames with footstep prompts: IoU 0.48/0.74 at 0, 0.65/0.93 at 0.8, "
        "0.88/0.93 at 1.2 (chosen there, so not a held-out score).",
    )
    sky_rows: float = Field(
        0.05,
        ge=0,
        lt=1,
        description="GrabCut takes this top fraction of the image's rows "
        "as sure background (sky or facades, never the path; at least 2 rows).",
    )
    corridor_extension_m: float = Field(
        0.0,
        ge=0,
        description="The corridor goes on this many metres past "
        "the last footstep, straight along the track, while in view (the "
        "horizon ends the footsteps, not the path). 0: it ends there. "
        "Measured through annotate: the synthetic walk's mean IoU 0.943 at 0, "
        "0.948 at 3 m, 0.944 at 6 m; the two GoPro frames 0.884/0.927 at all "
        "three (their labels were not cut at the last footstep), so 0 stays.",
    )
    flood_tolerance: int = Field(8, ge=1, description="Grey-level tolerance of the flood-fill proposal.")
    min_area_fraction: float = Field(
        0.02,
        ge=0,
        lt=1,
        description="Area filter: a proposal must cover more than this fraction of the image to be kept.",
    )
    fill_holes: bool = Field(
        True,
        description="Contour filter: fill holes inside the largest contour (True), "
        "or keep them (False: a manhole or a leaf on the sidewalk stays unlabelled).",
    )


class SceneConfig(BaseModel):
    """What the scene's 3D points (points.ply from `egotrav poses`, or --points) and depth images (--depth) say
    about each frame: which footsteps are hidden behind something, and which pixels are not on the ground;
    see annotate/scene.py. Without either, both steps are skipped and the manifest says so."""

    model_config = STRICT

    max_depth_m: float = Field(
        15.0,
        gt=0,
        description="Points farther than this from the camera are left out "
        "(far points are few per pixel and their heights are the least certain).",
    )
    ground_tolerance_m: float = Field(
        0.1,
        ge=0,
        description="A point within this height of the local ground "
        "(the ground under the walker's next footsteps) is ground.",
    )
    occlusion_radius: float = Field(
        0.02,
        gt=0,
        description="A footstep is hidden when points lie in front of "
        "it within this radius of its pixel (a fraction of the image width). On "
        "the synthetic walk's scene points (footsteps put 1 m behind obstacles, and "
        "on the sidewalk): 0.012 with 3 points hid 39 % behind and 0.2 % on the "
        "sidewalk; 0.02 with 2 points 82 % and 0.2 %; 0.03 with 3 points 87 % and 0.8 %.",
    )
    occlusion_min_points: int = Field(
        2,
        ge=1,
        description="Points needed in front of a footstep to call it hidden (one stray point must not hide it).",
    )
    occlusion_margin_m: float = Field(
        0.5, ge=0, description="A point is in front of a footstep when it is at least this much nearer to the camera."
    )
    depth_scale: float = Field(
        1000.0,
        gt=0,
        description="Units per metre of 16-bit depth images (--depth): 1000 for millimetres, 256 for KITTI.",
    )
    off_ground: bool = Field(
        False,
        description="Remove from the label the pixels where points stand above the "
        "ground (a planter's top or a bench is grey like the path but not on its plane). "
        "Off by default: on the two hand-labelled GoPro frames, whose labels do not "
        "bleed, it cut vegetation-edge pixels the hand labels count as path (IoU "
        "0.884/0.927 off, 0.874/0.924 on, 0.881/0.927 at radius 0.003 and 3 points). "
        "Meant for corridor_extension_m > 0, whose corridor can reach a planter.",
    )
    off_ground_height_m: float = Field(
        0.3,
        gt=0,
        description="Points at least this high above the local ground "
        "mark their pixels off the ground (above a kerb's height).",
    )
    off_ground_radius: float = Field(
        0.006, gt=0, description="Each off-ground point marks a disk of this radius (a fraction of the image width)."
    )
    off_ground_min_points: int = Field(
        2,
        ge=1,
        description="Off-ground disks count only where at least this "
        "many overlap, so a single mismatched point does not cut the path.",
    )


class ConfidenceConfig(BaseModel):
    """A label's confidence (manifest `confidence`): the weighted mean of the signals below, each in [0, 1] and
    recorded on its own (`confidence_signals`); see annotate/confidence.py. A weight of 0 skips that signal."""

    model_config = STRICT

    # Weights measured with benchmarks/label_confidence.py --every-signal on the synthetic walk with injected
    # failures (90 labels, seeds 0-2, the scene's points standing in for SfM points; Spearman rank correlation
    # of the signal or confidence with IoU): neighbour_agreement alone 0.65, footstep_visibility 0.28,
    # colour_consistency 0.25, footstep_coverage -0.15. The old 0.3/0.7 coverage/colour gave 0.15; these
    # weights 0.65, chosen on those labels; on seeds 3-5, held out, see the README. Coverage keeps a little
    # weight for the failure the walk does not inject: a refinement that cuts the walked path away.
    # prompt_agreement added +0.01 for four times the prompt segmenter's time, so it is off.
    prompt_agreement: float = Field(
        0.0,
        ge=0,
        description="Weight of the mean IoU between the label's mask and "
        "the masks from each leave-one-out subset of the prompts (a prompt on a "
        "shrub or a car makes them disagree). Costs one more segmentation per "
        "prompt, so 0 (not computed) by default.",
    )
    footstep_coverage: float = Field(
        0.1,
        ge=0,
        description="Weight of the share of the frame's in-view "
        "footsteps that the final label covers (a mask that floods elsewhere or "
        "a refinement that cut the walked path leaves footsteps outside).",
    )
    colour_consistency: float = Field(
        0.2,
        ge=0,
        description="Weight of the share of the label's pixels whose "
        "colour is like the colours under the footsteps (see colour_sigmas).",
    )
    footstep_visibility: float = Field(
        0.1,
        ge=0,
        description="Weight of the share of in-view footsteps not hidden behind the scene's points (needs points).",
    )
    on_ground: float = Field(
        0.0,
        ge=0,
        description="Weight of the share of the label that looks at the ground "
        "plane (not above the horizon) within ground_max_distance_m; 0, as it caps the "
        "confidence instead (see caps).",
    )
    caps: list[Literal["on_ground", "footstep_coverage", "colour_consistency", "footstep_visibility"]] = Field(
        ["on_ground"],
        description="Signals the confidence may not exceed. on_ground bounds the label's precision "
        "(a pixel above the horizon cannot be path): on the GoPro walk's 43 keyframe labels it was 0.994-1.0, "
        "and 0.85-0.86 on two labels flooding hedges and trees after the poses were turned 25 degrees, whose "
        "weighted mean stayed at 0.96, inside the clean labels' 0.95-0.99.",
    )
    ground_max_distance_m: float = Field(
        50.0,
        gt=0,
        description="Ground farther than this counts as above the "
        "horizon for on_ground (the plane is local; far off it is a guess).",
    )
    neighbour_agreement: float = Field(
        1.0,
        ge=0,
        description="Weight of the mean IoU with the nearest earlier "
        "and later samples' labels, carried over by the ground plane and the poses.",
    )
    neighbour_count: int = Field(
        3,
        ge=1,
        description="Neighbours on each side. On the synthetic walk (samples "
        "0.5 s apart) the signal alone ranked IoU at 0.44 with the mean of 1 per side, "
        "0.59 with 2, 0.65 with 3; the best single neighbour instead of the mean gave "
        "0.38-0.41: a label is judged by the consensus around it.",
    )
    neighbour_min_gap_s: float = Field(
        0.15,
        ge=0,
        description="Samples nearer in time than this are skipped as "
        "neighbours (with --select all, the next frame agrees with any label).",
    )
    neighbour_max_gap_s: float = Field(
        2.0,
        gt=0,
        description="Samples further apart in time than this are not "
        "neighbours (the ground they share shrinks and pose drift grows).",
    )
    neighbour_max_distance_m: float = Field(
        8.0,
        gt=0,
        description="Only ground nearer than this to the camera "
        "is compared (far off, a small tilt of the plane moves it a lot).",
    )
    neighbour_min_pixels: int = Field(
        50,
        ge=1,
        description="Fewer traversable grid pixels than this on the "
        "common ground (160 grid columns per image) leave the signal unmeasured.",
    )
    colour_sigmas: float = Field(
        3.0,
        gt=0,
        description="A label pixel is like the walked surface when each of "
        "its Lab channels lies within this many standard deviations of the footstep "
        "pixels' mean.",
    )
    colour_sample_radius: float = Field(
        0.01,
        gt=0,
        description="The walked surface's colours are sampled in "
        "disks of this radius (a fraction of the image width) around each footstep.",
    )
    colour_min_spread: float = Field(
        5.0,
        gt=0,
        description="Lab units: the least standard deviation per "
        "channel, so a uniform surface does not make every shade an outlier.",
    )

    @model_validator(mode="after")
    def _some_weight(self):
        if sum(self.weights().values()) <= 0:
            raise ValueError("at least one confidence weight must be above 0")
        return self

    def weights(self) -> dict[str, float]:
        return {
            "prompt_agreement": self.prompt_agreement,
            "footstep_coverage": self.footstep_coverage,
            "colour_consistency": self.colour_consistency,
            "footstep_visibility": self.footstep_visibility,
            "on_ground": self.on_ground,
            "neighbour_agreement": self.neighbour_agreement,
        }


class RefineConfig(BaseModel):
    """Semantic refinement and the label rule (paper step 4)."""

    model_config = STRICT

    semantic_model: str = Field(
        "none",
        description="'none' (the paper's variant without refinement, the "
        "offline default) or a Hugging Face Mask2Former / Segformer id or folder.",
    )
    class_map: str = Field(
        "auto",
        description="Class names -> roles: a shipped map (mapillary, cityscapes, "
        "ade20k), a YAML file, or 'auto' (the shipped map matching the model's classes best).",
    )
    add_roles: list[str] = Field(["crosswalk"], description="Semantic roles added to the prompt mask.")
    remove_roles: list[str] = Field(
        ["road"], description="Semantic roles removed from the prompt mask (urban: road; field: vegetation)."
    )
    footsteps_inside_fraction: float = Field(
        0.5,
        ge=0,
        le=1,
        description="If at least this fraction of the "
        "footsteps lies in the refined mask, it is labelled 1; otherwise "
        "the walker used a removed class (the road).",
    )
    removed_value: float = Field(
        0.25, ge=0, le=1, description="Label of the removed class inside the prompt mask when the walker used it."
    )

    @model_validator(mode="after")
    def _class_map_needs_a_model(self):
        if self.class_map != "auto" and self.semantic_model == "none":
            raise ValueError(
                f"the class map {self.class_map!r} names a semantic model's classes, but no semantic "
                "model refines these labels: give a semantic model too"
            )
        return self


class TrainConfig(BaseModel):
    """Fine-tuning the estimator (paper Section III-C). Flag defaults are the paper's settings but image_size."""

    model_config = STRICT

    init: str = Field(
        "scratch",
        description="'scratch' (random mit-b0) or a Segformer id or folder (the paper: "
        "nvidia/segformer-b0-finetuned-ade-512-512).",
    )
    adaptor: Literal["conv1x1", "unet"] = Field("conv1x1", description="conv1x1 (the paper's) or unet (its ablation).")
    backbone: Literal["segformer", "sam"] = Field(
        "segformer",
        description="segformer (the paper's) or sam (its MobileSAM ablation: a SAM "
        "ViT image encoder, MobileSAM-sized from scratch, or a SAM-format checkpoint as init).",
    )
    freeze_backbone: bool = Field(False, description="Train the adaptor only (the paper's frozen ablation).")
    epochs: int = Field(100, ge=1, description="Passes over the training split.")
    steps: int | None = Field(
        None,
        ge=1,
        description="Stop after this many optimiser steps (one global batch "
        "each), within `epochs`; the epoch they end in is cut short. Unlike a time budget "
        "this gives the same model on every machine. None: run every epoch.",
    )
    batch_size: int = Field(48, ge=1, description="Global batch size (split over processes under torchrun).")
    lr: float = Field(1e-5, gt=0, description="AdamW learning rate.")
    micro_batch_size: int | None = Field(
        None,
        ge=1,
        description="Split each process's batch into micro-batches "
        "whose gradients add up (less memory, same step). None: no split.",
    )
    image_size: int = Field(
        160,
        ge=32,
        description="Training crops are image_size squared; frames are resized "
        "so their shorter side is this long, in training and at prediction. 160 (the paper: "
        "512), the demo's: in benchmarks/estimator_front.py at the demo's 80 steps it scored within "
        "0.01 of 240 px on both held-out sets at under half the pixels (see the README).",
    )
    decoder_width: int | None = Field(
        None,
        ge=4,
        description="Hidden size of Segformer's decode head; its cost "
        "grows with it times the pixels at 1/4 of the input. None: an init "
        "checkpoint's own, 256 (mit-b0's) from scratch; another width than the "
        "checkpoint's takes its encoder only.",
    )
    val_fraction: float = Field(0.1, ge=0, lt=1, description="Share of samples held out for validation.")
    val_recordings: int | None = Field(
        None,
        ge=1,
        description="Hold this many whole recordings (a campaign's "
        "recordings, or dataset folders), drawn with the seed, out for validation "
        "instead of val_fraction of the samples, so no walk is on both sides.",
    )
    seed: int = Field(0, description="Seeds the split, the data order, the augmentations and the weights.")
    loss: Literal["bce", "paper"] = Field(
        "bce",
        description="'paper': L2 on non-zero labels plus zero_weight x L1 on zero labels "
        "(the paper's, for long fine-tuning from pretrained weights); 'bce': binary cross-entropy "
        "with the soft labels, the default by measurement (benchmarks/loss_choice.py: 90 s from "
        "scratch on the GoPro walk's labels, IoU on its hand labels 0.71 paper, 0.87 bce).",
    )
    zero_weight: float = Field(0.05, ge=0, description="Weight of the L1 term on zero-labelled pixels (paper loss).")
    augment: bool = Field(True, description="Flips, rotations, resized crops and colour jitter (kornia).")
    dropout: bool = Field(
        True,
        description="Segformer's dropout and stochastic depth. Off, training is exactly "
        "the same on any number of processes (each process draws its own dropout masks).",
    )
    rotation_deg: float = Field(10.0, ge=0, description="Largest random rotation, degrees.")
    crop_scale: tuple[float, float] = Field((0.5, 1.0), description="Area range of the random resized crops.")
    time_budget_s: float | None = Field(
        None,
        gt=0,
        description="A cap: stop after the epoch that passes this "
        "many seconds of this invocation, and say so (the model then depends on "
        "the machine's speed). None: no cap.",
    )
    min_confidence: float | None = Field(
        None,
        ge=0,
        le=1,
        description="Leave out samples whose label confidence "
        "(manifest.jsonl) is below this; None keeps every sample. Samples a person "
        "rejected in `egotrav review` are always left out.",
    )
    weight_by_confidence: bool = Field(False, description="Weigh each sample's loss by its label confidence.")
    val_threshold: float = Field(
        0.5,
        ge=0,
        le=1,
        description="Predictions at or above this count as traversable in the validation IoU of metrics.csv.",
    )
    teacher: str | None = Field(
        None,
        description="A trained run or model folder (a larger estimator) whose soft "
        "predictions on every frame of the datasets' recordings near a training keyframe "
        "are learnt beside the automatic labels (distillation). None: labels only.",
    )
    teacher_weight: float = Field(
        1.0,
        ge=0,
        description="Weight of each teacher-labelled frame's loss against an automatically labelled keyframe's.",
    )


class EvaluateConfig(BaseModel):
    """Scoring predictions against human labels (paper Section IV)."""

    model_config = STRICT

    threshold: float = Field(0.5, ge=0, le=1, description="Predictions at or above this are traversable.")


class MapConfig(BaseModel):
    """The robot-centric 2.5D grid map (paper Section III-D) and its geometric traversability."""

    model_config = STRICT

    depth_scale: float = Field(
        1000.0,
        gt=0,
        description="Integer depth images hold this many units per metre "
        "(1000: millimetres; 256: KITTI and ORFD); float images and .npy are metres.",
    )

    size: float = Field(10.0, gt=0, description="Side of the square map, metres (paper: 10 m).")
    resolution: float = Field(0.025, gt=0, description="Side of one cell, metres (paper: 0.025 m).")
    min_depth: float = Field(0.3, ge=0, description="Depths nearer than this many metres are ignored.")
    max_depth: float = Field(
        40.0, gt=0, description="Depths farther than this many metres are ignored (depth noise grows with range)."
    )
    footprint_radius: float = Field(
        0.3,
        gt=0,
        description="Radius of the robot's footprint, metres: the "
        "neighbourhood over which slope, step and roughness are measured.",
    )
    max_slope_deg: float = Field(30.0, gt=0, description="Slope at which a cell becomes untraversable, degrees.")
    max_step: float = Field(
        0.2,
        gt=0,
        description="Height difference inside the footprint at which a cell "
        "becomes untraversable, metres (a kerb is about 0.1-0.15 m).",
    )
    max_roughness: float = Field(
        0.05,
        gt=0,
        description="Standard deviation of the heights about their local "
        "mean at which a cell becomes untraversable, metres.",
    )
    unobserved_geometric: float = Field(
        0.5, ge=0, le=1, description="Geometric traversability of a cell whose footprint no depth has reached."
    )
    unobserved_semantic: float = Field(
        0.5,
        ge=0,
        le=1,
        description="Semantic traversability of a cell whose footprint no traversability value has reached.",
    )
    ground_image_fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description="`--up ground`: the ground plane is fitted to "
        "the depths of this bottom fraction of the first frame.",
    )
    ground_max_tilt_deg: float = Field(
        25.0,
        gt=0,
        le=90,
        description="`--up ground`: planes tilted more than this "
        "from the camera's -y are not the ground (walls, cars).",
    )
    ground_samples: int = Field(5000, ge=3, description="`--up ground`: depths drawn at random for the plane fit.")
    sync_tolerance: float = Field(
        0.02,
        ge=0,
        description="A ROS bag's colour frame is paired with the depth image "
        "whose header stamp is nearest, if within this many seconds (a 30 Hz camera's "
        "frames are 0.033 s apart); frames without one are left out and counted.",
    )
    pipeline: bool = Field(
        True,
        description="Run the estimator on the next frame (and read the one after) in "
        "threads while the current frame updates the map; the map is the same either way.",
    )


class PlanConfig(BaseModel):
    """RRT* on the grid map: a motion costs length plus the integrals of (1 - traversability) along it."""

    model_config = STRICT

    w_length: float = Field(1.0, ge=0, description="Cost per metre of path.")
    w_geometric: float = Field(2.0, ge=0, description="Cost per metre of (1 - geometric traversability).")
    w_semantic: float = Field(4.0, ge=0, description="Cost per metre of (1 - semantic traversability).")
    geometric_limit: float = Field(
        0.2, ge=0, le=1, description="Cells whose geometric traversability is below this are obstacles."
    )
    ahead: float = Field(4.0, gt=0, description="Default waypoint distance ahead of the robot, metres (paper: 4 m).")
    iterations: int = Field(
        200,
        ge=1,
        description="RRT* iterations (samples drawn) before it stops improving "
        "its path: a budget in steps, so a plan does not depend on how busy the machine is. "
        "In benchmarks/planner.py 200 kept 10 of 10 paths within 5 % of the grid optimum "
        "(100: 9 of 10, worst 1.069).",
    )
    time_budget_s: float | None = Field(
        None,
        gt=0,
        description="A cap in seconds on top of the iterations (None: "
        "none); a plan it cuts short says so, and is no longer repeatable.",
    )
    planner_range: float | None = Field(
        None,
        gt=0,
        description="Longest single RRT* motion, metres; None: "
        "OMPL's choice, a fifth of the map's diagonal (shorter ranges converged "
        "slower in benchmarks/planner.py).",
    )
    seed: int = Field(
        1, ge=1, description="Seeds OMPL's sampler (OMPL takes a seed once per process, before its first plan)."
    )


#: The rows of the paper's Table I, in its order: egotrav's names for them.
BENCHMARK_ROWS = (
    "ours",
    "point_labels",
    "autoencoder",
    "segformer_heuristic",
    "mask2former_heuristic",
    "no_refinement",
    "scratch",
    "frozen_conv1x1",
    "frozen_unet",
    "mobilesam",
)


class AutoencoderConfig(BaseModel):
    """The autoencoder baseline (Schmid et al., as in the paper's Table I): a denoising autoencoder trained
    to reconstruct only the walked areas, so a pixel it reconstructs well is traversable."""

    model_config = STRICT

    threshold: float = Field(
        0.05, gt=0, description="Reconstruction MSE below which a pixel is traversable (paper: 0.05)."
    )
    steps: int | None = Field(
        None,
        ge=1,
        description="Optimiser steps. None: the trained rows' `train.steps` (or their `train.epochs` "
        "when those are not set); their time budget, if any, caps it as it caps them.",
    )
    noise: float = Field(
        0.1,
        ge=0,
        description="Standard deviation of the Gaussian noise added to the input "
        "(images in [0, 1]): what makes it denoising.",
    )
    walked_label: float = Field(
        0.5,
        ge=0,
        le=1,
        description="Label at or above which a pixel counts as walked and is reconstructed in training.",
    )
    batch_size: int = Field(8, ge=1, description="Images per optimizer step.")
    lr: float = Field(1e-3, gt=0, description="Adam learning rate.")


class BenchmarkConfig(BaseModel):
    """`egotrav benchmark --config FILE`: the comparison table of the paper's Table I on one dataset.

    Relative paths are taken from the config file's folder.
    """

    model_config = STRICT

    dataset: Path = Field(description="Annotated dataset (egotrav annotate) every trained row learns from.")
    labelled: Path = Field(description="Human-labelled evaluation set (images/ and labels/, 128 = ignore).")
    rows: list[str] = Field(list(BENCHMARK_ROWS), description="Rows to run, by name: " + ", ".join(BENCHMARK_ROWS))
    train: TrainConfig = Field(
        TrainConfig(),
        description="Training settings shared by every trained row; each "
        "row changes only what defines it (init, adaptor, freezing, backbone, labels).",
    )
    init: str = Field(
        "scratch",
        description="Pretrained Segformer (id or folder) for every row but 'scratch' (the "
        "paper: nvidia/segformer-b0-finetuned-ade-512-512). 'scratch' offline; the rows say so.",
    )
    segformer_semantic: str | None = Field(
        None,
        description="ADE20K Segformer for 'segformer_heuristic' (the paper: "
        "nvidia/segformer-b0-finetuned-ade-512-512). None: random weights of the "
        "same architecture, so the row reports time and size only.",
    )
    mask2former_semantic: str | None = Field(
        None,
        description="Mapillary Mask2Former for 'mask2former_heuristic' "
        "(facebook/mask2former-swin-large-mapillary-vistas-semantic or smaller). "
        "None: random Swin-T weights, time and size only.",
    )
    segformer_values: str = Field(
        "ade20k",
        description="Value table of 'segformer_heuristic': ade20k (urban) or "
        "ade20k_rellis (the paper's field values), or a YAML file.",
    )
    mask2former_values: str = Field(
        "mapillary",
        description="Value table of 'mask2former_heuristic': mapillary or mapillary_rellis, or a YAML file.",
    )
    sam_init: str = Field(
        "scratch",
        description="SAM-format checkpoint for 'mobilesam' (e.g. a SlimSAM or converted "
        "MobileSAM); 'scratch': a MobileSAM-sized random ViT encoder.",
    )
    point_radius_px: int = Field(
        30, ge=1, description="Radius of each footstep's disc in the point labels (paper: 30 px)."
    )
    autoencoder: AutoencoderConfig = Field(AutoencoderConfig(), description="The autoencoder row's training.")
    evaluate: EvaluateConfig = Field(EvaluateConfig(), description="How every row is scored.")
    latency_width: int = Field(640, ge=32, description="Frame width for the timing column.")
    latency_height: int = Field(360, ge=32, description="Frame height for the timing column.")
    latency_repeats: int = Field(10, ge=1, description="Timed runs per row (the median is reported).")


class DemoConfig(BaseModel):
    """`egotrav demo`: what the bundled samples need beyond the profile (their own cameras and scenes)."""

    model_config = STRICT

    kitti_camera_height_m: float = Field(1.65, gt=0, description="KITTI's camera 0 above the road (its set-up).")
    held_out_s: float = Field(
        1.0,
        ge=0,
        description="Keyframes this close (seconds) to a hand-labelled frame are "
        "left out of training, so the scores are on frames the estimator did not see.",
    )
    train: TrainConfig = Field(
        TrainConfig(loss="bce", epochs=1000, steps=80, batch_size=8, lr=1e-3),
        description="Training from scratch for a fixed number of steps, so every machine "
        "trains the same model, at the training default's 160 px (the walk is "
        "848x480): 80 steps, 40 "
        "epochs of the walk's 22 training samples (a quiet 2-core CPU trained 38 "
        "in 2 minutes). A time budget, if set, is only a cap.",
    )
    map: MapConfig = Field(
        MapConfig(size=30, resolution=0.1, depth_scale=256),
        description="The KITTI RGB-D frame's map: a car's camera sees the road from about 6 m, "
        "so 30 m at 0.1 m cells; KITTI depth PNGs hold 256 units per metre.",
    )
    goal: tuple[float, float] = Field(
        (14.0, 8.0), description="A goal on the sidewalk left of the road, metres ahead and left of the camera."
    )
    plan: PlanConfig = Field(
        PlanConfig(),
        description="RRT* to that goal (its iterations, not seconds: with 0.5 s a busy machine found no path).",
    )


class Profile(BaseModel):
    """One named set of stage configs, as in configs/*.yaml."""

    model_config = STRICT

    name: str = "urban"
    footsteps: FootstepsConfig = FootstepsConfig()
    poses: PosesConfig = PosesConfig()
    prompt: PromptConfig = PromptConfig()
    refine: RefineConfig = RefineConfig()
    scene: SceneConfig = SceneConfig()
    confidence: ConfidenceConfig = ConfidenceConfig()
    train: TrainConfig = TrainConfig()
    evaluate: EvaluateConfig = EvaluateConfig()
    map: MapConfig = MapConfig()
    plan: PlanConfig = PlanConfig()


def shipped_file(name_or_path: str | Path, folder: Path, what: str) -> Path:
    """A YAML file shipped in `folder` by name (no suffix), or the file given; one sentence if neither exists."""
    path = Path(name_or_path)
    if not path.suffix:
        path = folder / f"{name_or_path}.yaml"
    if not path.is_file():
        shipped = ", ".join(p.stem for p in sorted(folder.glob("*.yaml")))
        raise InputError(f"{what} {str(name_or_path)!r} does not exist (shipped: {shipped})")
    return path


class InvalidValue(InputError):
    """A value a config model refused, under its field's dotted path (`field`; empty for a rule across fields),
    so that each caller names it its own way: the CLI by its flag, a campaign plan by its entry."""

    def __init__(self, field: str, problem: str, got: object = None):
        self.field, self.problem, self.got = field, problem, got
        super().__init__(f"{field} {problem} (got {got!r})" if field else problem, field.split(".")[0] or None)

    def __reduce__(self):  # raised in a Ray task, it comes back whole
        return InvalidValue, (self.field, self.problem, self.got)


def validated(model_type, values: dict):
    """`model_type` made from `values`, or an InvalidValue for the first problem pydantic found."""
    try:
        return model_type.model_validate(values)
    except ValidationError as error:
        problem = error.errors()[0]
        if not problem["loc"]:  # a rule across fields: its own sentence says what is wrong
            raise InvalidValue("", problem["msg"].removeprefix("Value error, ")) from None
        field = ".".join(map(str, problem["loc"]))
        raise InvalidValue(field, problem["msg"].lower(), problem.get("input")) from None


def with_values(base: BaseModel, **values):
    """A stage's config `base` with each of `values` that is set (not None) in its place, validated."""
    return validated(type(base), {**base.model_dump(), **{k: v for k, v in values.items() if v is not None}})


def read_yaml(path: str | Path, shape, what: str):
    """A YAML file validated as `shape` (a pydantic model or a type such as dict[str, list[str]]), or one
    sentence naming the file and its first problem."""
    from pydantic import TypeAdapter

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {path} does not exist")
    try:
        return TypeAdapter(shape).validate_python(yaml.safe_load(path.read_text()))
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise InputError(f"{path} is not valid YAML{where}: fix it, or give another {what}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path} is not a text file: give a YAML {what}") from None
    except ValidationError as error:
        problem = error.errors()[0]
        where = ".".join(map(str, problem["loc"])) or "the file"
        raise InputError(f"{path} is not a valid {what}: {where}: {problem['msg'].lower()}") from None


def load_profile(name_or_path: str | Path = "urban") -> Profile:
    """A shipped profile by name (urban, field) or a YAML file of the same shape."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PROFILE_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            shipped = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.yaml")))
            raise InputError(f"no profile named {name_or_path!r} (shipped: {shipped})")
    return read_yaml(path, Profile, "egotrav config")


def dump_config(model: BaseModel, path: str | Path) -> None:
    """Write a resolved config as YAML (atomically) so the run can be repeated exactly."""
    write_text(path, yaml.safe_dump(model.model_dump(mode="json"), sort_keys=False))


def require_same_settings(model: BaseModel, saved_yaml: str | Path, what: str, free: tuple[str, ...] = ()) -> None:
    """Continuing a folder with other settings mixes two runs in one: one sentence naming the first setting
    that differs from the folder's saved config (`free` settings may change, e.g. a longer time budget)."""
    path = Path(saved_yaml)
    if not path.is_file():
        return
    try:
        saved = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError:
        raise InputError(f"{path} is damaged: pass --fresh to start {what} over") from None
    difference = _first_difference(saved, model.model_dump(mode="json"), free)
    if difference is not None:
        name, before, now = difference
        if before is _MISSING:
            raise InputError(
                f"{path.parent} was made by an egotrav without the setting {name}: resuming would mix "
                f"two versions' settings in one {what}; pass --fresh to start over, or use another folder"
            )
        raise InputError(
            f"{path.parent} was made with {name} = {before!r}, not {now!r}: resuming would mix two "
            f"settings in one {what}; pass --fresh to start over, or use another folder"
        )


#: A setting the saved config does not have at all (it was written by an older egotrav).
_MISSING = object()


def _first_difference(saved, current, free: tuple[str, ...], prefix: str = ""):
    if isinstance(saved, dict) and isinstance(current, dict):
        for key in list(current) + [k for k in saved if k not in current]:
            name = f"{prefix}{key}"
            if name in free:
                continue
            found = _first_difference(saved.get(key, _MISSING), current.get(key), free, name + ".")
            if found is not None:
                return found
        return None
    return None if saved == current else (prefix.rstrip("."), saved, current)
