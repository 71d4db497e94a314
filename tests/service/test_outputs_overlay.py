"""The overlay PNG: the layout's lines on the panorama at its own resolution, independent of scale."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from seg2reg.service.core.errors import InvalidImageError
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs.overlay import DEFAULT_COLOR, draw_layout, overlay_png, render_overlay

ROOM_CANONICAL = np.array([[-2.0, -1.0], [2.5, -1.5], [3.0, 2.0], [-1.5, 2.5]])


def make_layout(scale: float) -> Layout:
    """The canonical room (height 2.8) for a camera 1.6·``scale`` m high."""
    polygon = ROOM_CANONICAL * scale
    return Layout(polygon, 2.8 * scale, 1.6 * scale, polygon, polygon, np.zeros((0, 2)), "ceiling", 1.0)


def panorama(height: int) -> np.ndarray:
    return np.random.default_rng(height).integers(0, 200, (height, 2 * height, 3), dtype=np.uint8)


def test_overlay_is_draw_layout_in_canonical_units_at_the_panoramas_resolution() -> None:
    image = panorama(100)
    overlaid = render_overlay(make_layout(1.5), image)
    assert overlaid.shape == image.shape and overlaid.dtype == np.uint8
    np.testing.assert_array_equal(overlaid, draw_layout(image, ROOM_CANONICAL, 2.8, DEFAULT_COLOR))
    # Metres only fix the scale: the same room seen from a taller camera draws the same lines.
    np.testing.assert_array_equal(render_overlay(make_layout(0.75), image), overlaid)
    assert not np.array_equal(overlaid, image)


def test_png_bytes_decode_to_the_rgb_overlay() -> None:
    image = panorama(64)
    data = overlay_png(make_layout(1.0), image, color=(255, 0, 0), thickness=2)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    decoded = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(decoded, render_overlay(make_layout(1.0), image, color=(255, 0, 0), thickness=2))


@pytest.mark.parametrize("bad", [np.zeros((64, 128), np.uint8), np.zeros((64, 128, 3), np.float32)])
def test_a_bad_panorama_is_an_invalid_image(bad: np.ndarray) -> None:
    with pytest.raises(InvalidImageError, match="uint8 RGB"):
        overlay_png(make_layout(1.0), bad)


def test_an_identity_rotation_draws_the_same_lines() -> None:
    # The rotated path (boundary and corner points mapped to the input image one by one) with
    # nothing to rotate: the same lines, up to the anti-aliasing of the sampled corner edges.
    image = panorama(100)
    plain = draw_layout(image, ROOM_CANONICAL, 2.8).astype(int)
    mapped = draw_layout(image, ROOM_CANONICAL, 2.8, rotation=np.eye(3)).astype(int)
    assert np.abs(mapped - plain).max() <= 32
    assert (np.abs(mapped - plain) > 0).any(axis=-1).mean() < 0.03


def test_a_layout_estimated_but_not_levelled_draws_as_before() -> None:
    import dataclasses

    from seg2reg.service.core.geometry.upright import Alignment

    image = panorama(64)
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(0.2), -np.sin(0.2)], [0.0, np.sin(0.2), np.cos(0.2)]])
    estimated = dataclasses.replace(make_layout(1.0), alignment=Alignment(tilt, 11.5, 0.0, 0.0, 0.9, 50))
    assert overlay_png(estimated, image) == overlay_png(make_layout(1.0), image)
    levelled = dataclasses.replace(estimated, alignment_applied=True)
    assert overlay_png(levelled, image) != overlay_png(make_layout(1.0), image)
