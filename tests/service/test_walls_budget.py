"""The wall fit's work is bounded: a noise panorama's jagged polygon costs no more than a room.

A jagged density (walls at 1–8 rows from the horizon at random, column by column, as a noise
panorama gives) merges into a polygon of hundreds of vertices and 224 walls after the first merge.
The excursion removal made about one pass per wall, each evaluating every candidate's corners:
3–5 s of CPU for a polygon that is no room. Above ``MAX_FIT_WALLS`` walls the fit is not tried.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import shapely

import seg2reg.service.core.geometry.walls as walls_module
from seg2reg.service.core.geometry.walls import MAX_FIT_WALLS, MIN_FIT_IOU, regularize_walls
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.options import LayoutOptions

WALL_TIME_BOUND_S = 2.0
"""Generous for 2 shared cores: the fall-back takes about 0.15 s there; the full fit took 3.1 s."""


def _jagged_density(height: int = 512, seed: int = 0) -> np.ndarray:
    """(H, 2H) logits: free floor and ceiling, walls in a band of 1–8 rows from the horizon that
    changes at random from column to column."""
    rng = np.random.default_rng(seed)
    logits = np.full((height, 2 * height), -8.0, dtype=np.float32)
    band = rng.integers(1, 9, size=2 * height)
    rows = np.arange(height)[:, None]
    logits[(rows >= height // 2 - band) & (rows < height // 2 + band)] = 8.0
    return logits


@pytest.fixture(scope="module")
def jagged_polygon() -> np.ndarray:
    """The merged polygon of the jagged density, canonical units (camera 1.6 m above the floor)."""
    layout = density_to_layout(_jagged_density(), LayoutOptions(polygon="raw", camera_height_m=1.6))
    return layout.floor_polygon


def test_the_jagged_polygon_has_more_walls_than_a_fit_is_tried_on(jagged_polygon: np.ndarray) -> None:
    assert len(jagged_polygon) > 3 * MAX_FIT_WALLS


def test_the_wall_fit_of_a_jagged_polygon_is_bounded(
    jagged_polygon: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    passes = []
    candidates = walls_module._candidates
    monkeypatch.setattr(walls_module, "_candidates", lambda *args: passes.append(1) or candidates(*args))
    start = time.perf_counter()
    fitted = regularize_walls(jagged_polygon)
    elapsed = time.perf_counter() - start
    assert len(passes) <= MAX_FIT_WALLS, f"{len(passes)} excursion passes"
    assert elapsed <= WALL_TIME_BOUND_S, f"{elapsed:.2f} s"
    assert fitted.fallback
    result, dense = shapely.Polygon(fitted.corners), shapely.Polygon(jagged_polygon)
    assert result.is_valid
    shared = result.intersection(dense).area
    assert shared >= MIN_FIT_IOU * (result.area + dense.area - shared)


def test_the_layout_of_a_jagged_density_spends_little_on_its_walls() -> None:
    layout = density_to_layout(_jagged_density(), LayoutOptions(polygon="walls"))
    assert layout.timings_ms["walls"] <= WALL_TIME_BOUND_S * 1000
    assert shapely.Polygon(layout.floor_polygon).is_valid
