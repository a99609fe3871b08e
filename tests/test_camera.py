import cv2
import numpy as np
import pytest

from egotrav.camera import CameraModel

MODELS = {
    "pinhole": CameraModel(400.0, 410.0, 320.5, 240.5, width=640, height=480),
    "radtan": CameraModel(400.0, 410.0, 320.5, 240.5, "radtan", (-0.28, 0.07, 0.001, -0.0005, -0.008), 640, 480),
    "radtan4": CameraModel(400.0, 410.0, 320.5, 240.5, "radtan", (-0.2, 0.05, 0.0008, 0.0003), 640, 480),
    "kannala_brandt": CameraModel(300.0, 300.0, 424.0, 240.0, "kannala_brandt", (0.05, -0.01, 0.003, -0.0007), 848, 480),
}


def pixel_grid(camera: CameraModel, step: int = 16) -> np.ndarray:
    u, v = np.meshgrid(np.arange(0, camera.width, step), np.arange(0, camera.height, step))
    return np.stack([u.ravel(), v.ravel()], axis=1).astype(float)


@pytest.mark.parametrize("name", MODELS)
def test_unproject_then_project_returns_the_pixel(name):
    camera = MODELS[name]
    pixels = pixel_grid(camera)
    rays = camera.unproject(pixels)
    depths = np.linspace(0.5, 30, len(rays))[:, None]
    again, in_front = camera.project(rays * depths)
    assert in_front.all()
    assert np.abs(again - pixels).max() < 1e-6


def test_radtan_matches_opencv_projection():
    camera = MODELS["radtan"]
    points = np.random.default_rng(0).uniform([-2, -1.5, 2], [2, 1.5, 8], (200, 3))
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.matrix, np.array(camera.distortion))
    pixels, _ = camera.project(points)
    assert np.abs(pixels - expected[:, 0]).max() < 1e-9


def test_kannala_brandt_matches_opencv_fisheye_projection():
    camera = MODELS["kannala_brandt"]
    points = np.random.default_rng(1).uniform([-3, -2, 0.5], [3, 2, 6], (200, 3))
    expected, _ = cv2.fisheye.projectPoints(points[:, None], np.zeros(3), np.zeros(3), camera.matrix, np.array(camera.distortion))
    pixels, _ = camera.project(points)
    assert np.abs(pixels - expected[:, 0]).max() < 1e-8


def test_points_behind_the_camera_are_reported_not_projected():
    camera = MODELS["radtan"]
    pixels, in_front = camera.project(np.array([[0.1, 0.2, 3.0], [0.1, 0.2, -3.0], [1.0, 0.0, 0.0]]))
    assert in_front.tolist() == [True, False, False]
    assert np.isfinite(pixels[0]).all() and np.isnan(pixels[1:]).all()


def test_in_image_checks_the_bounds():
    camera = MODELS["pinhole"]
    inside = camera.in_image(np.array([[0, 0], [639, 479], [639.5, 10], [-0.1, 10], [np.nan, np.nan]]))
    assert inside.tolist() == [True, True, False, False, False]


def test_wrong_number_of_coefficients_is_refused():
    with pytest.raises(ValueError, match="kannala_brandt model takes 4"):
        CameraModel(1, 1, 0, 0, "kannala_brandt", (0.1, 0.2))
