"""Prompt segmentation (paper step 3): mask proposals from positive points, then the area and contour filters.

The offline default is a classical promptable segmenter with no learned weights. It offers two
proposals, as SAM offers several granularities:
1. GrabCut seeded with sure foreground at the prompts, probable foreground inside their convex hull and
   (given the footsteps) along the walker's swept corridor, and sure background along the top rows (sky
   and far field never hold the walker's next steps);
2. a flood fill from each prompt over pixels within a grey-level tolerance of the seed.
GrabCut models foreground and background grey levels as mixtures and cuts along image edges, which suits
a sidewalk bounded by kerbs and planting. Measured with benchmarks/prompt_segmenter.py (x86_64, 2 cores):
IoU 0.88 and 0.92 on the two hand-labelled GoPro frames and 0.98-0.99 on the synthetic walk, against
0.50-0.53 for the flood fill; seeding GrabCut at the prompts alone, without the hull, gave 0.01 on the
GoPro frames and was dropped. On CamVid's car views, whose narrow, dark pavements look like the road,
both stay below 0.22 (0.42 once for the flood fill): a classical method is not SAM.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from egotrav import weights
from egotrav.config import PromptConfig
from egotrav.errors import InputError
from egotrav.io.dataset import write_png


def parse_points(text: str) -> np.ndarray:
    """`"u,v;u,v"` to an N x 2 array of pixels."""
    try:
        points = np.array([[float(c) for c in pair.split(",")] for pair in text.split(";") if pair.strip()])
    except ValueError:
        points = np.zeros((0, 3))
    if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0 or not np.isfinite(points).all():
        raise InputError(f'--points must look like "u,v;u,v;u,v", got {text!r}')
    return points


def _grey(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


def _inside(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Which N x 2 pixels lie inside a width x height image (NaN pixels do not)."""
    with np.errstate(invalid="ignore"):
        return (points[:, 0] >= 0) & (points[:, 0] < width) & (points[:, 1] >= 0) & (points[:, 1] < height)


def _check_inside(points: np.ndarray, width: int, height: int) -> None:
    inside = _inside(points, width, height)
    if not inside.all():
        raise InputError(f"prompt {points[~inside][0].tolist()} lies outside the {width}x{height} image")


class ClassicalSegmenter:
    """A promptable segmenter without learned weights (see the module docstring)."""

    name = "classical"

    def __init__(self, config: PromptConfig):
        self.config = config

    def propose(self, image: np.ndarray, points: np.ndarray, corridor: np.ndarray | None = None) -> list[np.ndarray]:
        """Mask proposals (bool, image size) for a BGR or grey image and N x 2 positive points.

        `corridor` (optional, image size) marks pixels that are probably foreground, such as the walker's
        swept path from `walked_corridor`.
        """
        grey = _grey(image)
        height, width = grey.shape
        _check_inside(points, width, height)
        scale = min(1.0, self.config.working_width / width)
        small = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else grey
        seeds = np.clip(np.round(points * scale), 0, [small.shape[1] - 1, small.shape[0] - 1])
        if corridor is not None and scale < 1:
            corridor = cv2.resize(corridor.astype(np.uint8), small.shape[::-1], interpolation=cv2.INTER_NEAREST) > 0
        masks = [self._grabcut(small, seeds, corridor), self._flood(small, seeds)]
        return [cv2.resize(m.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST) > 0 for m in masks]

    def propose_batch(self, images: list, points: list, corridors: list) -> list[list[np.ndarray]]:
        return [self.propose(i, p, c) for i, p, c in zip(images, points, corridors, strict=True)]

    def _grabcut(self, grey: np.ndarray, seeds: np.ndarray, corridor: np.ndarray | None) -> np.ndarray:
        height, width = grey.shape
        labels = np.full((height, width), cv2.GC_PR_BGD, np.uint8)
        if corridor is not None:
            labels[corridor] = cv2.GC_PR_FGD
        if len(seeds) >= 3:
            cv2.fillConvexPoly(labels, cv2.convexHull(seeds.astype(np.float32)).astype(np.int32), cv2.GC_PR_FGD)
        labels[: max(2, int(self.config.sky_rows * height))] = cv2.GC_BGD  # sure background: sky, not path
        radius = max(2, round(self.config.seed_radius * width))
        for u, v in seeds:
            cv2.circle(labels, (round(u), round(v)), radius, cv2.GC_FGD, -1)
        background, foreground = np.zeros((1, 65)), np.zeros((1, 65))
        cv2.setRNGSeed(0)  # GrabCut's mixture initialisation is random: keep proposals repeatable
        cv2.grabCut(
            cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR),
            labels,
            None,
            background,
            foreground,
            self.config.grabcut_iterations,
            cv2.GC_INIT_WITH_MASK,
        )
        return (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)

    def _flood(self, grey: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        smooth = cv2.GaussianBlur(grey, (5, 5), 0)
        mask = np.zeros((grey.shape[0] + 2, grey.shape[1] + 2), np.uint8)
        tolerance = (self.config.flood_tolerance,)
        flags = 4 | cv2.FLOODFILL_MASK_ONLY | cv2.FLOODFILL_FIXED_RANGE | (255 << 8)
        for u, v in seeds:
            cv2.floodFill(smooth, mask, (round(u), round(v)), 0, tolerance, tolerance, flags)
        return mask[1:-1, 1:-1] > 0


def extended_track(
    pixels: np.ndarray, depths: np.ndarray, camera, shape: tuple[int, int], length_m: float, step_m: float = 0.25
) -> tuple[np.ndarray, np.ndarray]:
    """The footstep track (pixels and depths) carried on past its last footstep, straight along the
    direction of its later half, for up to `length_m` metres while it stays in front of the camera and in
    view: the horizon ends the footsteps, not the path, so the corridor prior should not end there."""
    if length_m <= 0 or len(pixels) < 2:
        return pixels, depths
    points = camera.unproject(pixels) * depths[:, None]
    later = points[len(points) // 2 :]
    direction = later[-1] - later[0]
    if np.linalg.norm(direction) < 1e-6:
        return pixels, depths
    direction /= np.linalg.norm(direction)
    ahead = points[-1] + np.arange(1, int(length_m / step_m) + 1)[:, None] * step_m * direction
    projected, in_front = camera.project(ahead, min_depth=0.3)
    inside = np.logical_and.accumulate(in_front & _inside(projected, shape[1], shape[0]))  # until it leaves the view
    return np.vstack([pixels, projected[inside]]), np.concatenate([depths, ahead[inside, 2]])


def walked_corridor(
    shape: tuple[int, int], pixels: np.ndarray, depths: np.ndarray, fx: float, width_m: float
) -> np.ndarray | None:
    """The image region a walker of `width_m` sweeps along the footstep track (each footstep's half width
    projected at its depth, joined segment by segment); None without footsteps or width."""
    if width_m <= 0 or len(pixels) == 0:
        return None
    region = np.zeros(shape, np.uint8)
    radii = np.maximum(1, np.round(fx * width_m / 2 / depths)).astype(int)
    centres = np.round(pixels).astype(int)
    for i, ((u, v), radius) in enumerate(zip(centres, radii, strict=True)):
        cv2.circle(region, (int(u), int(v)), int(radius), 1, -1)
        if i + 1 < len(centres):
            thickness = int(max(1, radius + radii[i + 1]))
            cv2.line(region, (int(u), int(v)), tuple(int(c) for c in centres[i + 1]), 1, thickness)
    return region > 0


def area_filter(proposals: list[np.ndarray], min_area_fraction: float) -> np.ndarray | None:
    """The first proposal (in the segmenter's order of preference) covering more than the threshold."""
    for mask in proposals:
        if mask.mean() > min_area_fraction:
            return mask
    return None


def largest_contour(mask: np.ndarray, fill_holes: bool = True) -> np.ndarray:
    """Only the largest outer contour of a mask, so small separately segmented pieces are dropped."""
    contours, hierarchy = cv2.findContours(mask.astype(np.uint8), cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros_like(mask, dtype=bool)
    outer = [i for i in range(len(contours)) if hierarchy[0][i][3] < 0]
    biggest = max(outer, key=lambda i: cv2.contourArea(contours[i]))
    result = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(result, contours, biggest, 1, thickness=cv2.FILLED)
    return result > 0 if fill_holes else (result > 0) & mask.astype(bool)


def run_prompt(image_path: Path, points: str, out: Path, config: PromptConfig) -> float:
    """`egotrav prompt`: one image's mask from "u,v;u,v" prompts written to `out` (0/255); the share it covers."""
    if not Path(image_path).is_file():
        raise InputError(f"{image_path} does not exist")
    picture = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if picture is None:
        raise InputError(f"{image_path} is not a readable image")
    mask = segment(load_segmenter(config), picture, parse_points(points), config)
    if mask is None:
        raise InputError(f"no proposal covers more than {config.min_area_fraction:.0%} of the image")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    write_png(Path(out), mask.astype(np.uint8) * 255)
    return float(mask.mean())


def filter_proposals(proposals: list[np.ndarray], config: PromptConfig) -> np.ndarray | None:
    """The area filter, then the contour filter: the prompt mask, or None when no proposal is large enough."""
    chosen = area_filter(proposals, config.min_area_fraction)
    return None if chosen is None else largest_contour(chosen, config.fill_holes)


def segment(
    segmenter, image: np.ndarray, points: np.ndarray, config: PromptConfig, corridor: np.ndarray | None = None
) -> np.ndarray | None:
    """Step 3 whole: proposals, area filter, contour filter; None when no proposal is large enough."""
    return filter_proposals(segmenter.propose(image, points, corridor), config)


class SamSegmenter:
    """SAM through transformers' SamModel (SAM ViT-B/L/H and checkpoints converted to its format).

    Prompted on the greyscale frame, as the paper does (SAM's masks were too colour-sensitive); one image
    embedding per frame serves all three multimask proposals, ordered by SAM's predicted IoU.
    """

    def __init__(self, model: str, device: str | None = None):
        import torch
        from transformers import SamModel, SamProcessor

        self.model = weights.load(SamModel, model, "SAM model").eval()
        with weights.quiet_transformers():
            try:
                self.processor = SamProcessor.from_pretrained(model)
            except OSError:
                raise InputError(
                    f"the SAM model {model} has no processor settings (preprocessor_config.json)"
                ) from None
        self.name = model
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        self.model.to(self.device)

    def propose(self, image: np.ndarray, points: np.ndarray, corridor: np.ndarray | None = None) -> list[np.ndarray]:
        """Mask proposals for positive points; SAM takes point prompts only, so `corridor` is not used."""
        return self.propose_batch([image], [points], [corridor])[0]

    def propose_batch(self, images: list, points: list, corridors: list | None = None) -> list[list[np.ndarray]]:
        """Proposals for several frames: their image embeddings in one forward pass, then one mask decoding
        (three multimask proposals) per frame's prompt set. The same image object given several times (one
        frame with several prompt sets) is embedded once."""
        import torch

        slot: dict[int, int] = {}  # id(image) -> its row among the embedded images
        for image in images:
            slot.setdefault(id(image), len(slot))
        unique = list({id(image): image for image in images}.values())
        greys = [_grey(image) for image in unique]
        for image, prompts in zip(images, points, strict=True):
            _check_inside(prompts, image.shape[1], image.shape[0])
        inputs = self.processor.image_processor(
            [cv2.cvtColor(g, cv2.COLOR_GRAY2RGB) for g in greys], return_tensors="pt"
        )
        dtype = self.model.dtype  # a float16 checkpoint runs in float16
        with torch.no_grad():
            embeddings = self.model.get_image_embeddings(inputs["pixel_values"].to(self.device, dtype=dtype))
        results = []
        for image, prompts in zip(images, points, strict=True):
            i = slot[id(image)]
            original, resized = inputs["original_sizes"][i : i + 1], inputs["reshaped_input_sizes"][i : i + 1]
            # Each axis by its own ratio, as the processor resizes them (rounding makes them differ).
            scale = np.array(
                [float(resized[0, 1]) / float(original[0, 1]), float(resized[0, 0]) / float(original[0, 0])]
            )
            scaled = torch.tensor(prompts * scale, dtype=dtype)[None, None].to(self.device)
            with torch.no_grad():
                outputs = self.model(image_embeddings=embeddings[i : i + 1], input_points=scaled, multimask_output=True)
            masks = self.processor.image_processor.post_process_masks(outputs.pred_masks.cpu(), original, resized)[0][0]
            order = torch.argsort(outputs.iou_scores[0, 0].cpu(), descending=True)
            results.append([masks[j].numpy().astype(bool) for j in order])
        return results


def load_segmenter(config: PromptConfig):
    """The prompt segmenter config.model names: `classical`, or a SAM model id or folder."""
    return ClassicalSegmenter(config) if config.model == "classical" else SamSegmenter(config.model)


def prompts_inside(region: np.ndarray, count: int = 3, margin: int = 4) -> np.ndarray:
    """`count` prompts spread by farthest point sampling over the largest part of a labelled region,
    starting from its lowest pixel (nearest the camera, where a walker's first footstep falls).

    For measuring a segmenter against hand labels with prompts a walker could have produced.
    """
    from egotrav.geometry import farthest_point_sampling

    eroded = cv2.erode(region.astype(np.uint8), np.ones((2 * margin + 1, 2 * margin + 1), np.uint8))
    count_parts, parts, stats, _ = cv2.connectedComponentsWithStats(eroded)
    if count_parts < 2:
        raise InputError("the region is too small to place prompts inside it")
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    v, u = np.nonzero(parts == largest)
    order = np.argsort(-v, kind="stable")
    pixels = np.column_stack([u, v])[order].astype(float)
    return pixels[farthest_point_sampling(pixels, count)]
