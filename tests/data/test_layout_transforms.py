"""LayoutTransform: the paper's Table 8 effects, composition and validation."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.data.augment import transforms as T
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import signed_area

SQUARE_ISH = np.array([[-1.0, -2.0], [3.0, -2.0], [3.0, 1.0], [-1.0, 1.0]])  # counter-clockwise


def test_rotation_decreases_every_azimuth_by_theta():
    theta = 0.4
    moved = T.rotation(theta).transform_vertices(SQUARE_ISH)
    azimuth_change = equirect.xy_to_u(moved) - equirect.xy_to_u(SQUARE_ISH)
    np.testing.assert_allclose(np.angle(np.exp(1j * azimuth_change)), -theta, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(moved, axis=1), np.linalg.norm(SQUARE_ISH, axis=1))


def test_flip_negates_x_and_keeps_counterclockwise_order():
    flipped = T.flip().transform_polygon(SQUARE_ISH)
    np.testing.assert_array_equal(flipped, [[1.0, 1.0], [-3.0, 1.0], [-3.0, -2.0], [1.0, -2.0]])
    assert signed_area(flipped) > 0 and T.flip().mirrors
    np.testing.assert_array_equal(T.flip().transform_vertices(SQUARE_ISH)[:, 0], -SQUARE_ISH[:, 0])


def test_stretch_camera_height_and_perturbation_follow_table_8():
    np.testing.assert_allclose(T.pano_stretch(2.0, 0.5).transform_vertices(SQUARE_ISH), SQUARE_ISH * [2.0, 0.5])
    camera = T.camera_height_adjustment(1.25)
    np.testing.assert_allclose(camera.transform_vertices(SQUARE_ISH), SQUARE_ISH * 1.25)
    assert camera.transform_height(2.8) == pytest.approx(3.5)
    assert T.pano_stretch(2.0, 0.5).transform_height(2.8) == 2.8
    scales = np.array([1.0, 1.1, 0.9, 1.2])
    perturbed = T.vertex_perturbation(scales).transform_vertices(SQUARE_ISH)
    np.testing.assert_allclose(perturbed, SQUARE_ISH * scales[:, None])


def test_compose_applies_left_to_right():
    scales = np.array([1.0, 1.1, 0.9, 1.2])
    steps = [
        T.vertex_perturbation(scales),
        T.pano_stretch(1.5, 0.8),
        T.flip(),
        T.rotation(1.1),
        T.camera_height_adjustment(0.9),
    ]
    sequential = SQUARE_ISH
    for step in steps:
        sequential = step.transform_vertices(sequential)
    composed = T.compose(*steps)
    np.testing.assert_allclose(composed.transform_vertices(SQUARE_ISH), sequential, atol=1e-12)
    assert composed.transform_height(3.0) == pytest.approx(2.7)
    assert composed.mirrors
    assert not T.compose(T.flip(), T.rotation(0.3), T.flip()).mirrors


def test_invalid_transforms_raise():
    with pytest.raises(InvalidParameterError):
        T.pano_stretch(0.0, 1.0)
    with pytest.raises(InvalidParameterError):
        T.camera_height_adjustment(-1.0)
    with pytest.raises(InvalidParameterError):
        T.vertex_perturbation([1.0, -0.1, 1.0])
    with pytest.raises(InvalidParameterError):
        T.LayoutTransform(np.zeros((2, 2)))
    with pytest.raises(InvalidParameterError):
        T.vertex_perturbation([1.0, 1.0, 1.0]).transform_vertices(SQUARE_ISH)
    with pytest.raises(InvalidParameterError):
        T.compose(T.vertex_perturbation([1.0, 1.0, 1.0]), T.vertex_perturbation([1.0, 1.0, 1.0, 1.0]))
