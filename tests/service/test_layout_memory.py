"""The layout engine's memory does not grow with how far a jagged density puts its walls (issue 35).

A noise panorama makes the network put the walls at the horizon row in a jagged pattern, so the
primary polygon reaches 250 canonical units from the camera. The secondary cameras' region was
rasterised at a fixed 0.03-unit cell for its opening: 0.2 G cells, 1.8 GiB of traced NumPy
arrays and over a minute for the map below. The raster now has at most ``_MAX_CELLS`` cells.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import shapely

from seg2reg.service.core.geometry.secondary import _CELLS_PER_RADIUS, _MAX_CELLS, _OpenedCore, sample_secondary_cameras
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.options import LayoutOptions

PEAK_BOUND_BYTES = 48 * 2**20
"""What one layout of a 256 × 512 map may trace at its peak: the marching holds about 13 MiB (8192
rays at a time), the capped raster about 12 MiB."""


def _jagged_density(height: int = 256, seed: int = 0) -> np.ndarray:
    """(H, 2H) logits: free floor and ceiling, walls in a band of 1–8 rows from the horizon that
    changes at random from column to column (floor and ceiling alike)."""
    rng = np.random.default_rng(seed)
    logits = np.full((height, 2 * height), -8.0, dtype=np.float32)
    band = rng.integers(1, 9, size=2 * height)
    rows = np.arange(height)[:, None]
    half = height // 2
    logits[(rows >= half - band) & (rows < half + band)] = 8.0
    return logits


def test_the_jagged_density_reaches_far() -> None:
    """The map is the pathology: its primary polygon spans hundreds of canonical units."""
    layout = density_to_layout(_jagged_density(), LayoutOptions(polygon="raw", camera_height_m=1.6))
    assert np.abs(layout.primary_polygon).max() > 200.0


def test_layout_peak_memory_is_bounded_on_a_jagged_density() -> None:
    logits = _jagged_density()
    tracemalloc.start()
    try:
        layout = density_to_layout(logits, LayoutOptions(polygon="raw"))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(layout.secondary_cameras) == LayoutOptions().n_secondary
    assert peak < PEAK_BOUND_BYTES, f"peak traced {peak / 2**20:.0f} MiB"


def test_a_huge_region_is_rasterised_on_at_most_the_cell_cap() -> None:
    """A 600 × 600 square (0.36 G cells at the fine cell) gets coarser cells; its opening by 0.5 is
    still the square, within a cell along each side."""
    side = 600.0
    square = shapely.box(-side / 2, -side / 2, side / 2, side / 2)
    core = _OpenedCore.of(square, 0.5)
    assert core is not None
    rows, cols = core.mask.shape
    assert rows * cols <= _MAX_CELLS * 1.02  # the cap and three cells of padding a side
    area = core.mask.sum() * core.cell**2
    assert abs(area - side**2) <= 4 * side * core.cell
    assert core.contains(np.array([[0.0, 0.0], [side, 0.0]])).tolist() == [True, False]


def test_a_room_keeps_the_fine_cell() -> None:
    """A 10 × 8 room is far below the cap: its raster cell is the radius / 16 it always was."""
    core = _OpenedCore.of(shapely.box(-5.0, -4.0, 5.0, 4.0), 0.5)
    assert core is not None
    assert core.cell == 0.5 / _CELLS_PER_RADIUS


def test_cameras_of_a_huge_region_lie_inside_it() -> None:
    side = 600.0
    square = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * side / 2
    cameras = sample_secondary_cameras(square, 200, np.random.default_rng(3), shrink=0.9)
    assert cameras.shape == (200, 2)
    assert np.abs(cameras).max() <= 0.9 * side / 2
    assert np.abs(cameras).max() > 0.5 * 0.9 * side / 2  # spread over the region, not one corner
