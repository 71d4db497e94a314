"""The confidence signals (``seg2reg.service.core.confidence``) against values computed independently."""

from __future__ import annotations

import math
import pickle

import cv2
import numpy as np
import pytest

from seg2reg.service.core import confidence as conf
from seg2reg.service.core.geometry import raymarch
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.options import LayoutOptions

SQUARE = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
"""Counter-clockwise; wall 0 is y = −2, wall 1 x = 2, wall 2 y = 2, wall 3 x = −2."""
L_ROOM = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.0], [5.0, 1.0], [5.0, 3.5], [-1.5, 3.5]])
"""The camera stands in the lower arm; the walls of the right arm (x = 5, y = 1 beyond x = 1.5) are hidden."""


def _square_depths(n: int) -> np.ndarray:
    """Exact distance from the origin to ``SQUARE`` along each of ``n`` primary rays."""
    d = raymarch.ray_directions(n)
    return 2.0 / np.max(np.abs(d), axis=1)


def test_exact_reads_support_every_wall_fully() -> None:
    depth = _square_depths(512)
    assert conf.wall_support(SQUARE, depth, depth) == pytest.approx(np.ones(4), abs=0.02)


def test_a_wall_read_wrong_loses_its_support() -> None:
    depth = _square_depths(512)
    d = raymarch.ray_directions(512)
    on_wall_0 = (d[:, 1] < 0) & (np.abs(d[:, 1]) >= np.abs(d[:, 0]))  # rays meeting y = −2 first
    ceiling = np.where(on_wall_0, depth * 1.25, depth)  # 25 % off: beyond the 10 % tolerance
    support = conf.wall_support(SQUARE, depth, ceiling)
    assert support[0] == pytest.approx(0.0, abs=0.02)
    assert support[1:] == pytest.approx(np.ones(3), abs=0.02)
    slightly = np.where(on_wall_0, depth * 1.05, depth)  # 5 %: within it
    assert conf.wall_support(SQUARE, depth, slightly)[0] == pytest.approx(1.0, abs=0.02)


def test_walls_hidden_from_the_camera_are_unsupported() -> None:
    layout = density_to_layout(density_logits_from_layout(L_ROOM, 2.8, 256, 512), LayoutOptions(simplify_m=0.0))
    assert layout.wall_confidence is not None and len(layout.wall_confidence) == layout.n_vertices
    middle = (layout.floor_polygon + np.roll(layout.floor_polygon, -1, axis=0)) / 2
    hidden = (middle[:, 0] > 1.7) & (middle[:, 1] < 3.3)  # the right arm's walls below its top wall
    assert hidden.any() and (~hidden).any()
    assert np.all(layout.wall_confidence[hidden] < conf.DOUBTFUL_WALL)
    assert np.all(layout.wall_confidence[~hidden] > 0.8)
    assert layout.confidence_signals is not None and layout.confidence_signals.wall_support < 0.9


def test_floor_boundary_of_a_one_row_wall() -> None:
    """A floor column empty (logit −30) up to one row of logit L: its peak weight is α = sigmoid(L)
    (paper: α = 1 − exp(−softplus(L))); the median is over the 96 of 128 columns with that wall."""
    logits = np.full((64, 128), -30.0, dtype=np.float32)
    wall_row = 64 - 1 - 10  # the 11th floor row from the nadir
    logits[wall_row, :96] = 2.0
    assert conf.floor_boundary(logits) == pytest.approx(1.0 / (1.0 + math.exp(-2.0)), rel=1e-5)


def test_a_blurred_map_reads_less_sharp() -> None:
    logits = density_logits_from_layout(SQUARE, 2.8, 256, 512)
    sharp = conf.floor_boundary(logits)
    blurred = conf.floor_boundary(cv2.GaussianBlur(logits, (0, 0), 3.0) * 0.3)
    assert sharp > 0.9 and blurred < 0.5 * sharp


def test_confidence_is_the_committed_logistic_of_the_features() -> None:
    signals = conf.ConfidenceSignals(0.8, 0.6, 0.9, 6, 0.7)
    features = {
        "plane_agreement": 0.8,
        "wall_support": 0.6,
        "secondary_consistency": 0.9,
        "log_corners": math.log(6),
        "boundary_sharpness": 0.7,
    }
    assert signals.features() == pytest.approx(features)
    z = conf.CONFIDENCE_INTERCEPT + sum(conf.CONFIDENCE_COEFFICIENTS[k] * v for k, v in features.items())
    assert conf.estimate_confidence(signals) == pytest.approx(1 / (1 + math.exp(-z)))


def test_layouts_carry_a_confidence_in_the_unit_interval() -> None:
    logits = density_logits_from_layout(SQUARE, 2.8, 256, 512)
    walls = density_to_layout(logits)
    raw = density_to_layout(logits, LayoutOptions(polygon="raw"))
    assert 0.0 <= walls.confidence <= 1.0 and walls.confidence == raw.confidence
    assert raw.wall_confidence is None and walls.wall_confidence is not None
    assert walls.wall_confidence.flags.writeable is False
    assert 4 <= walls.confidence_signals.corners <= 20  # the merged outline at 5 cm: 4 corners and jitter
    assert walls.confidence_signals.plane_agreement == pytest.approx(walls.plane_agreement)
    assert walls.confidence_signals.secondary_consistency > 0.95  # a convex room: nothing hidden
    assert "confidence" in walls.timings_ms
    again = pickle.loads(pickle.dumps(walls))
    assert again.confidence == walls.confidence and np.array_equal(again.wall_confidence, walls.wall_confidence)
