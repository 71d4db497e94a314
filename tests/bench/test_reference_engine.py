"""The frozen reference engine (``bench/reference_engine.py``), a plain module called directly,
against today's engine: what the two must still agree on, to the bit or within the bound the
marching's early stop documents, and the layouts ``bench/reference_layout.py`` makes from it."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import reference_engine  # noqa: E402
from bench_layout import ROOMS  # noqa: E402
from reference_layout import reference_layout  # noqa: E402

from seg2reg.service.core.geometry import merge, raymarch, secondary  # noqa: E402
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout  # noqa: E402
from seg2reg.service.core.layout import density_to_layout  # noqa: E402
from seg2reg.service.core.metrics import iou_2d  # noqa: E402
from seg2reg.service.core.options import LayoutOptions  # noqa: E402

ROOM = {name: (polygon, height) for name, polygon, height in ROOMS}
CHOSEN = ("box 4×3.2", "L 6×5", "T 8×6", "corridor 12×2")


def _logits(name: str, height: int = 64, dtype: type = np.float32) -> np.ndarray:
    polygon, layout_height = ROOM[name]
    return density_logits_from_layout(polygon, layout_height, height, 2 * height).astype(dtype)


@pytest.mark.parametrize("name", CHOSEN)
def test_cameras_drawn_without_an_opening_are_the_same_draws(name: str) -> None:
    """Without the opening (radius 0) both sample the scaled polygon by the same rejection draws."""
    polygon = ROOM[name][0]
    mine = secondary.sample_secondary_cameras(polygon, 48, np.random.default_rng(3), 0.9, 0.0)
    frozen = reference_engine.sample_secondary_cameras(polygon, 48, np.random.default_rng(3), 0.9, 0.0)
    assert mine.shape == (48, 2) and np.array_equal(mine, frozen)


@pytest.mark.parametrize(("name", "plane_z"), [("L 6×5", 1.6), ("T 8×6", -1.0), ("box 4×3.2", 1.6)])
def test_float64_marching_to_the_end_is_the_same_depth(name: str, plane_z: float) -> None:
    logits = _logits(name, dtype=np.float64)
    cameras = reference_engine.sample_secondary_cameras(ROOM[name][0] * 0.5, 6, np.random.default_rng(0), 0.9, 0.0)
    directions = raymarch.ray_directions(48)
    args = (logits, cameras, directions, 256, raymarch.FAR_CANONICAL, plane_z)
    frozen = reference_engine.render_rays(*args, stop_transmittance=0.0)
    mine = raymarch.render_rays(*args, stop_transmittance=0.0, coarse=1)
    assert frozen.dtype == mine.dtype == np.float64 and mine.shape == (6, 48)
    np.testing.assert_allclose(mine, frozen, rtol=0, atol=1e-12)
    # Each stop puts the rest of a ray's transmittance (< ε) at one sample: within ε·far of the end.
    eps = 1e-4
    bound = 2 * eps * raymarch.FAR_CANONICAL
    early = reference_engine.render_rays(*args, stop_transmittance=eps)
    assert np.abs(raymarch.render_rays(*args, stop_transmittance=eps, coarse=1) - early).max() <= bound
    assert np.abs(early - frozen).max() <= eps * raymarch.FAR_CANONICAL


@pytest.mark.parametrize("name", CHOSEN)
def test_mst_merge_of_few_vertices_is_the_same_polygon(name: str) -> None:
    """Below the engine's 512-vertex cap on the triangulation both merge the same points alike."""
    polygon = ROOM[name][0]
    rng = np.random.default_rng(5)
    ring = np.concatenate([np.linspace(a, b, 40, endpoint=False) for a, b in zip(polygon, np.roll(polygon, -1, 0))])
    points = ring + rng.normal(0.0, 0.02, ring.shape)
    assert len(merge.deduplicate_on_grid(points, merge.DEFAULT_DEDUP_GRID)) <= 512
    np.testing.assert_array_equal(
        merge.deduplicate_on_grid(points, 0.05), reference_engine.deduplicate_on_grid(points, 0.05)
    )
    mine, frozen = merge.merge_mst(points), reference_engine.merge_mst(points)
    assert np.array_equal(mine, frozen)
    assert iou_2d(mine, polygon) > 0.95


@pytest.mark.parametrize("name", CHOSEN)
def test_the_reference_layout_is_the_engine_layout_within_the_camera_draws(name: str) -> None:
    logits, truth = _logits(name, height=128), ROOM[name][0]
    options = LayoutOptions()
    frozen, mine = reference_layout(logits, options), density_to_layout(logits, options)
    assert set(frozen.timings_ms) == set(mine.timings_ms)
    assert frozen.timings_ms["total"] >= frozen.timings_ms["secondary"] + frozen.timings_ms["merge"] > 0
    assert iou_2d(frozen.floor_polygon, mine.floor_polygon) > 0.97
    assert abs(iou_2d(frozen.floor_polygon, truth) - iou_2d(mine.floor_polygon, truth)) < 0.03
