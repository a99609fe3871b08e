"""Pictures shared by every stage: overlays of footsteps and labels on frames (OpenCV), and plots of
telemetry, trajectories, training and maps (matplotlib).

A robot's install (the `robot` extra) has no matplotlib: it maps and plans without their pictures, and says so."""

from __future__ import annotations

import importlib.util

import cv2
import numpy as np

from egotrav.errors import InputError

#: What a map or plan says when matplotlib is not there to draw its pictures.
NO_PLOTS = "its pictures are left out: matplotlib is not installed (pip install matplotlib draws them)"


def can_plot() -> bool:
    """Whether matplotlib is installed: the plots need it, a robot's install leaves it out."""
    return importlib.util.find_spec("matplotlib") is not None


def _pyplot():
    """matplotlib's pyplot on the file-only Agg backend (no screen on servers and CI)."""
    if not can_plot():
        raise InputError("this picture needs matplotlib, which this environment lacks: pip install matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_footsteps(image: np.ndarray, footsteps, horizon: float) -> np.ndarray:
    """The frame with its footsteps coloured from near (yellow) to far in time (purple), prompts ringed."""
    picture = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    scale = max(1, round(max(picture.shape[:2]) / 640))
    if len(footsteps.pixels):
        ahead = np.clip((footsteps.times - footsteps.timestamp) / horizon, 0, 1)
        colours = cv2.applyColorMap((255 * (1 - ahead)).astype(np.uint8).reshape(-1, 1), cv2.COLORMAP_PLASMA)[:, 0]
        for (u, v), colour in zip(footsteps.pixels, colours, strict=True):
            cv2.circle(picture, (round(u), round(v)), 3 * scale, tuple(int(c) for c in colour), -1, cv2.LINE_AA)
    for number, (u, v) in enumerate(footsteps.prompts, start=1):
        centre = (round(u), round(v))
        cv2.circle(picture, centre, 8 * scale, (255, 255, 255), 2 * scale, cv2.LINE_AA)
        cv2.putText(
            picture,
            str(number),
            (centre[0] + 9 * scale, centre[1] - 9 * scale),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5 * scale,
            (255, 255, 255),
            scale,
            cv2.LINE_AA,
        )
    caption = (
        f"frame {footsteps.frame}  t={footsteps.timestamp:.2f}s  {len(footsteps.pixels)} footsteps, "
        f"{len(footsteps.prompts)} prompts"
    )
    cv2.rectangle(picture, (0, 0), (picture.shape[1], 22 * scale), (0, 0, 0), -1)
    cv2.putText(
        picture, caption, (6, 16 * scale), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * scale, (255, 255, 255), scale, cv2.LINE_AA
    )
    return picture


def plot_telemetry(telemetry, path) -> None:
    """One picture of a GoPro recording: accelerometer, gyroscope and the GPS track."""
    plt = _pyplot()
    imu = telemetry.imu
    figure, axes = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    for column, name in enumerate("xyz"):
        axes[0].plot(imu.t, imu.accel[:, column], lw=0.8, label=f"a{name}")
        axes[1].plot(imu.t, imu.gyro[:, column], lw=0.8, label=f"g{name}")
    axes[0].set(title="accelerometer (camera axes)", xlabel="video time (s)", ylabel="m/s²")
    axes[1].set(title="gyroscope (camera axes)", xlabel="video time (s)", ylabel="rad/s")
    for axis in axes[:2]:
        axis.legend(loc="upper right", fontsize=8)
        axis.grid(alpha=0.3)
    gps = telemetry.gps
    if gps is not None:
        from egotrav.geometry import gps_to_local

        east, north = gps_to_local(gps.lat, gps.lon).T
        points = axes[2].scatter(east, north, c=gps.t, s=8, cmap="viridis")
        figure.colorbar(points, ax=axes[2], label="video time (s)")
        axes[2].set(
            title=f"GPS track ({gps.fix}D fix)" if gps.fix else "GPS track (no fix)",
            xlabel="east (m)",
            ylabel="north (m)",
            aspect="equal",
        )
        axes[2].grid(alpha=0.3)
    else:
        axes[2].set_axis_off()
        axes[2].text(0.5, 0.5, "no GPS in this recording", ha="center", va="center")
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_trajectory(trajectory, gps_xy, path) -> None:
    """Top view of a metric trajectory (x, y in metres), with the GPS track beside it when there is one."""
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(6, 6), constrained_layout=True)
    xy = trajectory.positions[:, :2]
    if gps_xy is not None:
        axis.plot(gps_xy[:, 0], gps_xy[:, 1], ".", color="0.6", ms=3, label="GPS (rigidly aligned)")
    points = axis.scatter(xy[:, 0], xy[:, 1], c=trajectory.timestamps, s=14, cmap="viridis", label="keyframes")
    figure.colorbar(points, ax=axis, label="video time (s)")
    axis.set(xlabel="x (m)", ylabel="y (m)", title="camera trajectory, top view")
    axis.set_aspect("equal", adjustable="datalim")
    axis.grid(alpha=0.3)
    axis.legend(loc="best", fontsize=8)
    figure.savefig(path, dpi=100)
    plt.close(figure)


#: Overlay colours (BGR) of the label rule's roles in the semantic panel.
ROLE_COLOURS = {"crosswalk": (80, 220, 80), "road": (60, 60, 230), "vegetation": (40, 160, 40)}


def draw_annotation(
    image: np.ndarray,
    footsteps,
    mask: np.ndarray,
    label: np.ndarray,
    horizon: float,
    roles: dict[str, np.ndarray] | None = None,
) -> np.ndarray:
    """Panels like the paper's Fig. 3: footsteps and prompts, the prompt mask, the semantic roles (when a
    semantic model ran) and the final label."""
    panels = [draw_footsteps(image, footsteps, horizon)]
    tinted = image.copy()
    tinted[mask] = (0.5 * tinted[mask] + np.array([0, 160, 255]) * 0.5).astype(np.uint8)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    cv2.drawContours(tinted, contours, -1, (0, 160, 255), 2)
    panels.append(_caption(tinted, "prompt mask"))
    if roles is not None:
        semantic = image.copy()
        for role, region in roles.items():
            colour = np.array(ROLE_COLOURS.get(role, (200, 200, 0)))
            semantic[region] = (0.4 * semantic[region] + 0.6 * colour).astype(np.uint8)
        panels.append(_caption(semantic, "semantic: " + ", ".join(sorted(roles))))
    heat = cv2.applyColorMap(np.round(255 * label).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    panels.append(_caption(cv2.addWeighted(image, 0.4, heat, 0.6, 0), "label (0 purple .. 1 yellow)"))
    return np.concatenate(panels, axis=1)


def _caption(panel: np.ndarray, text: str) -> np.ndarray:
    cv2.putText(panel, text, (8, panel.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    return panel


def draw_traversability(image: np.ndarray, prediction: np.ndarray) -> np.ndarray:
    """The frame beside itself tinted by predicted traversability (purple 0 .. yellow 1)."""
    heat = cv2.applyColorMap(np.round(255 * np.clip(prediction, 0, 1)).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    return np.concatenate([image, cv2.addWeighted(image, 0.45, heat, 0.55, 0)], axis=1)


def plot_training_curve(metrics_csv, path) -> None:
    """Training and validation loss, and validation IoU, per epoch from a run's metrics.csv."""
    import csv

    plt = _pyplot()
    with open(metrics_csv) as stream:
        rows = list(csv.DictReader(stream))
    epochs = [int(r["epoch"]) for r in rows]
    figure, (losses, iou) = plt.subplots(1, 2, figsize=(10, 3.5), constrained_layout=True)
    losses.plot(epochs, [float(r["train_loss"]) for r in rows], label="training loss")
    losses.plot(epochs, [float(r["val_loss"]) for r in rows], label="validation loss")
    losses.set(xlabel="epoch", ylabel="loss", title="loss")
    losses.legend()
    iou.plot(epochs, [float(r["val_iou"]) for r in rows], color="tab:green")
    iou.set(xlabel="epoch", ylabel="IoU", title="validation IoU", ylim=(0, 1))
    for axis in (losses, iou):
        axis.grid(alpha=0.3)
    figure.savefig(path, dpi=100)
    plt.close(figure)


#: Colour maps and ranges of the map layers drawn by plot_layer (None: the layer's own range).
MAP_LAYER_STYLE = {
    "elevation": ("terrain", None),
    "elevation_mean": ("terrain", None),
    "count": ("magma", None),
    "semantic": ("RdYlGn", (0, 1)),
    "semantic_count": ("magma", None),
    "slope": ("inferno", (0, 45)),
    "step": ("inferno", (0, 0.3)),
    "roughness": ("inferno", (0, 0.1)),
    "geometric": ("RdYlGn", (0, 1)),
    "observed": ("gray", (0, 1)),
}


def _map_axes(axis, saved, name: str, title: str | None = None):
    """Draw one layer of a MapFile seen from above: forward (x) up the page, left (y) to the left, metres."""
    cmap, limits = MAP_LAYER_STYLE.get(name, ("viridis", None))
    layer = saved[name]
    low, high = saved.grid.bounds
    extent = (low[1], high[1], low[0], high[0])
    finite = layer[np.isfinite(layer)]
    vmin, vmax = limits if limits else ((float(finite.min()), float(finite.max())) if finite.size else (0, 1))
    image = axis.imshow(layer, origin="lower", extent=extent, cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
    axis.set_xlim(extent[1], extent[0])  # y points left
    axis.set(xlabel="y (m, left)", ylabel="x (m, forward)", title=title or name)
    x, y, heading = saved.robot
    axis.plot([y], [x], marker="o", color="tab:blue", markersize=6)
    axis.arrow(y, x, 0.8 * np.sin(heading), 0.8 * np.cos(heading), color="tab:blue", width=0.05)
    return image


def plot_layer(saved, name: str, path) -> None:
    """One layer of a MapFile as a PNG with its colour bar."""
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(6, 6), constrained_layout=True)
    figure.colorbar(_map_axes(axis, saved, name), ax=axis, shrink=0.8)
    figure.savefig(path, dpi=100)
    plt.close(figure)


def plot_map(
    saved, image_bgr: np.ndarray | None, path, path_xy: np.ndarray | None = None, goal: np.ndarray | None = None
) -> None:
    """The camera frame (when given), elevation, geometric and semantic layers side by side; a planned path
    and its goal drawn on the traversability layers (the paper's Fig. 6 layout)."""
    plt = _pyplot()
    panels = (["frame"] if image_bgr is not None else []) + [
        n for n in ("elevation", "geometric", "semantic") if n in saved.layers
    ]
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5), constrained_layout=True, squeeze=False)
    for axis, name in zip(axes[0], panels, strict=True):
        if name == "frame":
            axis.imshow(cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB))
            axis.set(title="camera frame", xticks=[], yticks=[])
            continue
        figure.colorbar(_map_axes(axis, saved, name), ax=axis, shrink=0.7)
        if path_xy is not None and len(path_xy) and name != "elevation":
            axis.plot(path_xy[:, 1], path_xy[:, 0], color="tab:blue", linewidth=2.5)
        if goal is not None:
            axis.plot([goal[1]], [goal[0]], marker="*", color="black", markersize=14)
    figure.savefig(path, dpi=90)
    plt.close(figure)
