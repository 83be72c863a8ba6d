"""The synthetic ceiling camera: geometry is exact and frames are reproducible."""

import cv2
import numpy as np

from host.sim.camera_render import (
    ARENA_CORNERS_M,
    FRAME_SIZE,
    Lighting,
    RenderOptions,
    apply_homography,
    default_distractors,
    metre_to_pixel_homography,
    pixel_to_metre_homography,
    project,
    render_frame,
)


def _red_centroid(frame: np.ndarray, near: tuple[float, float]) -> tuple[float, float]:
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    red = ((hsv[..., 0] < 10) | (hsv[..., 0] > 170)) & (hsv[..., 1] > 120) & (hsv[..., 2] > 60)
    vv, uu = np.nonzero(red)
    close = np.hypot(uu - near[0], vv - near[1]) < 40
    return float(uu[close].mean()), float(vv[close].mean())


def test_homographies_are_inverse_and_arena_is_in_view():
    fwd, back = metre_to_pixel_homography(), pixel_to_metre_homography()
    corners = np.array(ARENA_CORNERS_M)
    px = apply_homography(fwd, corners)
    assert np.allclose(apply_homography(back, px), corners, atol=1e-9)
    w, h = FRAME_SIZE
    assert (px[:, 0] > 20).all() and (px[:, 0] < w - 20).all()
    assert (px[:, 1] > 20).all() and (px[:, 1] < h - 20).all()
    # Perspective, not a similarity: opposite edges differ in length.
    top = np.linalg.norm(px[2] - px[3])
    bottom = np.linalg.norm(px[1] - px[0])
    assert abs(top - bottom) > 1.0


def test_patch_centroid_maps_back_to_the_true_position():
    rng = np.random.default_rng(3)
    opts = RenderOptions(distractors=default_distractors(), lighting=Lighting(0.75, 0.4, 30.0))
    back = pixel_to_metre_homography()
    for x, y in [(0.0, 0.0), (-1.7, 1.2), (2.1, -1.3), (1.0, 0.5)]:
        frame = render_frame(x, y, rng, options=opts, heading_deg=45.0)
        assert frame.shape == (FRAME_SIZE[1], FRAME_SIZE[0], 3) and frame.dtype == np.uint8
        u, v = _red_centroid(frame, project(x, y))
        xe, ye = apply_homography(back, np.array([[u, v]]))[0]
        assert np.hypot(xe - x, ye - y) < 0.002


def test_same_rng_state_gives_the_same_frame():
    a = render_frame(0.3, -0.2, np.random.default_rng(7))
    b = render_frame(0.3, -0.2, np.random.default_rng(7))
    c = render_frame(0.3, -0.2, np.random.default_rng(8))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
