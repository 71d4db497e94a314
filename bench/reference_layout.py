"""The layout engine with the frozen secondary cameras, marching and MST merge of ``reference_engine``.

``reference_layout`` runs ``density_to_layout``'s stages as they are today (primary depths, plan
and height, the merge's choice of vertices, walls, confidence) and calls ``reference_engine``'s
``sample_secondary_cameras``, ``render_rays`` (every sample marched: that day's marching knew no
coarse pass) and ``merge_mst`` where the engine calls its own: the reference is a plain module
called directly, no name of ``seg2reg.service.core.layout`` is replaced. ``bench_layout.py`` times it
against the engine in the same run; ``tests/bench/test_reference_engine.py`` compares the two.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for the sibling module below

import reference_engine  # noqa: E402

from seg2reg.service.core import layout as engine  # noqa: E402
from seg2reg.service.core.confidence import confidence_signals, wall_support  # noqa: E402
from seg2reg.service.core.geometry import equirect, raymarch  # noqa: E402
from seg2reg.service.core.geometry.merge import merge_union, simplify_polygon  # noqa: E402
from seg2reg.service.core.geometry.polygon import orient_counterclockwise  # noqa: E402
from seg2reg.service.core.geometry.walls import regularize_walls  # noqa: E402
from seg2reg.service.core.options import LayoutOptions  # noqa: E402


class ReferenceLayout(NamedTuple):
    """What the bench reads of a layout: the floor polygon (K, 2) metres, and per-stage ms as in
    ``Layout.timings_ms`` ("primary", "height", "secondary", "merge", "walls", "confidence", "total")."""

    floor_polygon: NDArray[np.float64]
    timings_ms: dict[str, float]


def reference_layout(logits: ArrayLike, options: LayoutOptions) -> ReferenceLayout:
    """``density_to_layout(logits, options)`` with the reference's cameras, marching and MST merge,
    timed by the engine's clock (``engine.time.perf_counter``, which ``bench_layout --clock cpu`` sets)."""
    clock = engine.time.perf_counter
    timings: dict[str, float] = {}
    start = mark = clock()

    def lap(stage: str) -> None:
        nonlocal mark
        now = clock()
        timings[stage], mark = (now - mark) * 1e3, now

    logits = engine.validate_logits(logits)
    floor_depth = engine._floor_depths(logits)
    ceiling_depth = raymarch.render_ceiling_primary(logits).astype(np.float64)
    lap("primary")
    plan = engine._choose_plan(floor_depth, ceiling_depth, options)
    lap("height")
    polygons = _secondary_polygons(logits, plan, options)
    lap("secondary")
    merged = _merge(plan.primary, polygons, options)
    lap("merge")
    floor = regularize_walls(merged).corners if options.polygon == "walls" else merged
    lap("walls")
    confidence_signals(logits, floor_depth, ceiling_depth, plan.agreement, plan.primary, merged)
    if options.polygon == "walls":
        wall_support(floor, floor_depth, raymarch.median_ceiling_scale(floor_depth, ceiling_depth) * ceiling_depth)
    lap("confidence")
    timings["total"] = (clock() - start) * 1e3
    return ReferenceLayout(equirect.canonical_to_metres(floor, options.camera_height_m), timings)


def _secondary_polygons(
    logits: NDArray[np.floating], plan: engine._Plan, options: LayoutOptions
) -> list[NDArray[np.float64]]:
    """The engine's ``_secondary_polygons`` on the reference's cameras and marching."""
    if not options.secondary or options.n_secondary == 0:
        return []
    rng = np.random.default_rng(options.seed)
    cameras = reference_engine.sample_secondary_cameras(
        plan.primary, options.n_secondary, rng, options.camera_shrink, options.camera_lobe_radius_canonical
    )
    directions = raymarch.ray_directions(options.secondary_rays)
    far = raymarch.FAR_CANONICAL / plan.scale
    depths = reference_engine.render_rays(
        logits,
        cameras / plan.scale,
        directions,
        options.secondary_samples,
        far,
        plan.plane_z,
        stop_transmittance=raymarch.LAYOUT_STOP_TRANSMITTANCE,
    )
    depths = depths.astype(np.float64) * plan.scale
    hits = depths < raymarch.NO_WALL_FRACTION * raymarch.FAR_CANONICAL  # the others met no wall: not merged
    return [origin + directions[hit] * depth[hit, None] for origin, depth, hit in zip(cameras, depths, hits)]


def _merge(
    primary: NDArray[np.float64], secondary: list[NDArray[np.float64]], options: LayoutOptions
) -> NDArray[np.float64]:
    """The engine's ``_merge`` with the reference's ``merge_mst``."""
    if not secondary:
        merged = orient_counterclockwise(primary)
    elif options.merge == "mst":
        points = np.concatenate([primary, engine._beyond_primary(secondary, primary)])
        merged = reference_engine.merge_mst(points, options.dedup_grid_canonical)
    else:
        merged = merge_union([primary, *secondary])
    return simplify_polygon(merged, options.simplify_canonical)
