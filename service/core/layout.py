"""The Seg2Reg layout engine: density logit map → floor-plan polygon and height (paper §3.1).

Stages (each timed in ``Layout.timings_ms``):

1. **primary** — floor and ceiling depths from the camera, one ray per image column, each given
   that the ray met a wall (``raymarch.primary_wall_depths``: the weight a column lets past the
   horizon row is not a wall 260 units away); a column that met none is put on the chord between
   its neighbours that did (``polygon.fill_star_gaps``), as a secondary ray that met no wall is
   left out. Each primary polygon has one vertex per column.
2. **height** — the plan's source plane and the floor-to-ceiling height. The ceiling
   boundary, seen on the temporary plane z = −1, is the floor plan scaled by 1/s (s: the
   ceiling's distance above the camera); s is the median per-ray ratio of floor to ceiling
   depth (``raymarch.median_ceiling_scale``). With ``plan_source="ceiling"`` (default) the
   plan is traced from the ceiling, scaled by s, and the height is 1.6 + s: the ceiling line
   is rarely hidden, while furniture stands in front of the floor line. When the two primary
   polygons disagree (their IoU, ``Layout.plane_agreement``, is below
   ``min_plane_agreement``), or with ``plan_source="floor"``, the plan comes from the floor as
   in the paper and the height from the least-squares scale of eq. 7.
3. **secondary** — N cameras drawn inside the primary polygon (seeded) away from its narrow
   lobes (``secondary.sample_secondary_cameras``), each rendering ``secondary_rays`` rays of
   ``secondary_samples`` samples up to ``far`` on the plan's source plane (on the ceiling
   plane at the cameras' positions / s, the depths × s), the free floor before each wall at
   every 4th sample (``raymarch.DEFAULT_COARSE``, ``geometry.marching``), each ray stopped once
   its transmittance is below 10⁻² and the rest of its depth extrapolated
   (``raymarch.LAYOUT_STOP_TRANSMITTANCE``).
4. **merge** — primary and secondary vertices merged into one simple polygon by MST + tree
   diameter (``merge="mst"``, supplementary E) or by polygon union (``merge="union"``);
   secondary rays that reach ``far`` without meeting a wall contribute no vertex. An
   optional Douglas–Peucker pass (``LayoutOptions.simplify_m``) reduces the vertex count.
5. **walls** — with ``polygon="walls"`` (default) the simplified polygon is fitted
   with straight walls (Manhattan where the evidence supports it, Atlanta walls kept, doorway
   spikes dropped) and replaced by the room's corners (``geometry.walls.regularize_walls``;
   the Douglas–Peucker polygon when the fit fails). ``polygon="raw"`` keeps the merged polygon.
6. **confidence** — the estimated 2D IoU of the layout and the support of each wall from the
   signals above (``seg2reg.service.core.confidence``).

A map is rejected with ``NoValidLayoutError`` when it does not describe a room around the
camera: more than half of the primary rays cross the whole floor half without meeting a
wall, or the median primary depth is below 0.05 (the camera stands on "exterior" floor).

All geometry is computed in canonical units (camera 1.6 above the floor) and converted to
metres at the end by the exact factor ``camera_height / 1.6``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Optional

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.allocator import retain_freed_memory
from seg2reg.service.core.confidence import ConfidenceSignals, confidence_signals, estimate_confidence, wall_support
from seg2reg.service.core.errors import InvalidDensityError, NoValidLayoutError
from seg2reg.service.core.geometry import equirect, raymarch
from seg2reg.service.core.geometry.merge import merge_mst, merge_union, simplify_polygon
from seg2reg.service.core.geometry.polygon import (
    edge_lengths,
    fill_star_gaps,
    orient_counterclockwise,
    signed_area,
    star_polygon_iou,
)
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL
from seg2reg.service.core.geometry.secondary import sample_secondary_cameras
from seg2reg.service.core.geometry.upright import Alignment
from seg2reg.service.core.geometry.walls import regularize_walls
from seg2reg.service.core.options import LayoutOptions, checked_options

MIN_HEIGHT = 16
"""Smallest accepted logit map height H (rows); the width must be 2H."""

_MAX_OPEN_FRACTION = 0.5
"""The room is rejected when more floor columns than this see no wall (``raymarch.OPEN_RESIDUAL``)."""

_MIN_MEDIAN_DEPTH = 0.05
"""The room is rejected when its median primary depth is below this (canonical units)."""

_INTERIOR_MARGIN = 0.05
"""Secondary vertices deeper than this inside the primary polygon are not merged (canonical units)."""


@dataclass(frozen=True, eq=False)  # arrays have no single truth value: two layouts are equal only if one
class Layout:
    """A reconstructed room layout (paper axes: x = r·sin u, y = r·cos u; camera at the origin).

    Attributes:
        floor_polygon: (K, 2) float64 metres, counter-clockwise, the floor plan: the room's
            corners (``polygon="walls"``) or the merged polygon (``polygon="raw"``).
        layout_height: floor-to-ceiling height, metres.
        camera_height: camera-to-floor height the caller gave, metres.
        primary_polygon: (W, 2) float64 metres, one vertex per image column (camera rays only,
            on the plan's source plane), in column order (clockwise seen from above).
        ceiling_polygon: (W, 2) float64 **canonical units** on the temporary plane z = −1,
            column order; its scale to the floor polygon gives the height (eq. 7).
        secondary_cameras: (N, 2) float64 metres; (0, 2) without secondary cameras.
        plan_source: the plane the floor plan was traced from, "ceiling" or "floor"
            (``PLAN_SOURCES``; "floor" also when the ceiling was asked for but disagreed).
        plane_agreement: IoU in [0, 1] of the floor and scaled ceiling primary polygons — two
            independent reads of the same room; low values flag an unreliable layout. None when
            the decoder reads the room once (``"led2"``: one horizon depth per column serves
            floor and ceiling alike, so there is nothing to compare).
        timings_ms: per-stage wall time, ms: "primary", "height", "secondary", "merge", "walls"
            (the regularisation; ≈ 0 for "raw"), "total".
        alignment: the upright-alignment estimate of the panorama (``geometry.upright``), set
            by ``LayoutPredictor``; None when none was made (``align="off"``, or a layout made
            from a density map).
        alignment_applied: the network saw the panorama levelled by ``alignment.rotation``: the
            layout is in the gravity-aligned frame (same azimuth origin, the Manhattan yaw is only
            reported), and outputs drawn on the input image map its pixels back
            (``geometry.rectify.aligned_to_input_pixels``).
        decoder: the decoder whose outputs made the layout (``seg2reg.service.core.decoders.DECODERS``):
            ``"seg2reg"`` (this module), or a baseline (``seg2reg.service.core.decoders``), which has no
            secondary cameras and its own ``timings_ms`` stages.
        confidence: the estimated 2D IoU in [0, 1] with the true room (``service.confidence``);
            None for a baseline decoder.
        wall_confidence: (K,) float64 in [0, 1], wall i (``floor_polygon`` vertex i → i + 1): the
            share of it the camera sees and both reads confirm; None with ``confidence`` and for
            ``polygon="raw"``.
        confidence_signals: what ``confidence`` was made from; None with it.

    The arrays are stored as read-only float64 copies, so a ``Layout`` is immutable.
    """

    floor_polygon: NDArray[np.float64]
    layout_height: float
    camera_height: float
    primary_polygon: NDArray[np.float64]
    ceiling_polygon: NDArray[np.float64]
    secondary_cameras: NDArray[np.float64]
    plan_source: str
    plane_agreement: Optional[float]
    timings_ms: Mapping[str, float] = field(default_factory=dict)
    alignment: Optional[Alignment] = None
    alignment_applied: bool = False
    decoder: str = "seg2reg"
    confidence: Optional[float] = None
    wall_confidence: Optional[NDArray[np.float64]] = None
    confidence_signals: Optional[ConfidenceSignals] = None

    def __post_init__(self) -> None:
        for name in ("floor_polygon", "primary_polygon", "ceiling_polygon", "secondary_cameras", "wall_confidence"):
            if getattr(self, name) is None:
                continue
            owner = np.array(getattr(self, name), dtype=np.float64)  # a private copy, read-only
            owner.flags.writeable = False
            object.__setattr__(self, name, owner.view())  # a view of it: its flag cannot be set back
        if self.alignment_applied and self.alignment is None:
            raise ValueError("alignment_applied needs the alignment that was applied")

    def __reduce__(self) -> tuple[object, tuple[dict[str, object]]]:
        """Pickled with the timings as a plain dict (a mappingproxy cannot be pickled): layouts come
        back from the service's inference processes (``seg2reg.service.rest.workers``)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["timings_ms"] = dict(self.timings_ms)
        return _unpickle_layout, (values,)

    @property
    def area_m2(self) -> float:
        """Floor area of ``floor_polygon``, m²."""
        return abs(signed_area(self.floor_polygon))

    @property
    def wall_lengths_m(self) -> NDArray[np.float64]:
        """(K,) float64 metres: wall i runs from ``floor_polygon`` vertex i to vertex i + 1."""
        return edge_lengths(self.floor_polygon)

    @property
    def n_vertices(self) -> int:
        """Number of vertices of ``floor_polygon``."""
        return int(len(self.floor_polygon))


def _unpickle_layout(values: dict[str, object]) -> Layout:
    """The ``Layout`` of ``Layout.__reduce__``'s field values, its timings read-only again."""
    return Layout(**{**values, "timings_ms": MappingProxyType(dict(values["timings_ms"]))})  # type: ignore[arg-type]


def validate_logits(logits: ArrayLike) -> NDArray[np.floating]:
    """Check a density logit map and return it as float32/float64.

    Raises:
        InvalidDensityError: not a finite floating (H, W) array with W = 2H, H even, H ≥ 16.
    """
    array = np.asarray(logits)
    if array.dtype.kind != "f":
        raise InvalidDensityError(f"density logits must be a floating-point array, got dtype {array.dtype}")
    if array.ndim != 2:
        raise InvalidDensityError(f"density logits must be a 2-D (H, W) array, got shape {array.shape}")
    height, width = array.shape
    if width != 2 * height or height % 2 or height < MIN_HEIGHT:
        raise InvalidDensityError(f"density logits must be (H, 2H) with even H ≥ {MIN_HEIGHT}, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise InvalidDensityError("density logits contain NaN or infinite values")
    return array if array.dtype in (np.float32, np.float64) else array.astype(np.float32)


@dataclass(frozen=True)
class _Plan:
    """The primary polygon the floor plan starts from, and where it came from.

    Attributes:
        source: "ceiling" or "floor".
        plane_z: the map half the secondary cameras sample (``equirect`` plane z).
        scale: source-plane units → canonical floor-plan units (1 on the floor).
        primary: (W, 2) float64 canonical primary polygon.
        height: floor-to-ceiling height, canonical units.
        agreement: IoU of the floor and scaled ceiling primary polygons.
    """

    source: str
    plane_z: float
    scale: float
    primary: NDArray[np.float64]
    height: float
    agreement: float


def _primary_depths(logits: NDArray[np.floating], plane_z: float) -> tuple[NDArray[np.float64], float]:
    """Primary depths (W,) canonical on one plane, each given that its ray met a wall, the columns
    that met none put on the chord between their neighbours that did; and the share of those."""
    depth, open_column = raymarch.primary_wall_depths(logits, plane_z)
    return fill_star_gaps(raymarch.ray_directions(len(depth)), depth, open_column), float(np.mean(open_column))


def _floor_depths(logits: NDArray[np.floating]) -> NDArray[np.float64]:
    """Primary floor depths (W,), canonical (``_primary_depths``); rejects non-rooms."""
    depth, open_fraction = _primary_depths(logits, equirect.CANONICAL_CAMERA_HEIGHT)
    if open_fraction > _MAX_OPEN_FRACTION:
        raise NoValidLayoutError("the density map does not enclose the camera (most columns see no wall)")
    if np.median(depth) < _MIN_MEDIAN_DEPTH:
        raise NoValidLayoutError("the density map puts the camera outside the room (no floor around it)")
    return depth


def _choose_plan(floor_depth: NDArray[np.float64], ceiling_depth: NDArray[np.float64], options: LayoutOptions) -> _Plan:
    """The ceiling plan when asked for and consistent with the floor, else the floor plan (paper)."""
    directions = raymarch.ray_directions(len(floor_depth))
    floor_primary = directions * floor_depth[:, None]
    scale = raymarch.median_ceiling_scale(floor_depth, ceiling_depth)
    ceiling_primary = directions * (scale * ceiling_depth)[:, None]
    agreement = star_polygon_iou(directions, floor_depth, scale * ceiling_depth)
    if options.plan_source == "ceiling" and agreement >= options.min_plane_agreement:
        height = raymarch.height_from_ceiling_scale(scale)
        return _Plan("ceiling", equirect.TEMPORARY_CEILING_Z, scale, ceiling_primary, height, agreement)
    height = raymarch.layout_height_from_depths(floor_depth, ceiling_depth)
    return _Plan("floor", equirect.CANONICAL_CAMERA_HEIGHT, 1.0, floor_primary, height, agreement)


def _secondary_polygons(
    logits: NDArray[np.floating], plan: _Plan, options: LayoutOptions
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """Secondary cameras (N, 2) and their rendered polygons (≤ M, 2), canonical units.

    The rays march on the plan's source plane, in its units (positions and ``far`` / scale,
    depths × scale). Rays that met no wall before ``far`` are left out of their polygon.
    """
    if not options.secondary or options.n_secondary == 0:
        return np.empty((0, 2)), []
    rng = np.random.default_rng(options.seed)
    cameras = sample_secondary_cameras(
        plan.primary, options.n_secondary, rng, options.camera_shrink, options.camera_lobe_radius_canonical
    )
    directions = raymarch.ray_directions(options.secondary_rays)
    depths = raymarch.render_rays(
        logits,
        cameras / plan.scale,
        directions,
        options.secondary_samples,
        FAR_CANONICAL / plan.scale,
        plan.plane_z,
        stop_transmittance=raymarch.LAYOUT_STOP_TRANSMITTANCE,
        coarse=raymarch.DEFAULT_COARSE,
    )
    depths = depths.astype(np.float64) * plan.scale
    polygons = []
    for origin, depth in zip(cameras, depths):
        hit = depth < raymarch.NO_WALL_FRACTION * FAR_CANONICAL  # the others met no wall: not merged
        polygons.append(origin + directions[hit] * depth[hit, None])
    return cameras, polygons


def _beyond_primary(secondary: list[NDArray[np.float64]], primary: NDArray[np.float64]) -> NDArray[np.float64]:
    """(P, 2) the secondary vertices that are not deep inside the primary polygon, all cameras'.

    The primary polygon is the floor the camera itself sees as free, so a true wall met by a
    secondary ray lies outside it or on its boundary. Vertices more than
    ``_INTERIOR_MARGIN`` inside it come from spurious density and would give the MST a
    shortcut across the room; they are dropped before the merge (one GEOS test for all of them:
    one per camera cost 1 ms more).
    """
    # GEOS buffers cost per vertex; the topology-preserving simplification cost 5× the plain one,
    # whose output is the same for a star-shaped ring this finely sampled.
    points = np.concatenate(secondary)
    outline = shapely.simplify(shapely.Polygon(primary), _INTERIOR_MARGIN / 10, preserve_topology=False)
    interior = shapely.buffer(outline, -_INTERIOR_MARGIN)
    if interior.is_empty:
        return points
    return points[~shapely.contains_xy(interior, points[:, 0], points[:, 1])]


def _merge(
    primary: NDArray[np.float64], secondary: list[NDArray[np.float64]], options: LayoutOptions
) -> NDArray[np.float64]:
    """The floor polygon (K, 2) canonical, counter-clockwise, simplified if asked."""
    if not secondary:
        merged = orient_counterclockwise(primary)
    elif options.merge == "mst":
        merged = merge_mst(np.concatenate([primary, _beyond_primary(secondary, primary)]), options.dedup_grid_canonical)
    else:
        merged = merge_union([primary, *secondary])
    return simplify_polygon(merged, options.simplify_canonical)


def density_to_layout(logits: ArrayLike, options: Optional[LayoutOptions] = None) -> Layout:
    """Reconstruct the layout from a density logit map (see the module docstring).

    On glibc the first call fixes the process's malloc thresholds so the engine's arrays reuse
    freed heap (``seg2reg.service.core.allocator``: at most 32 MiB of free heap is then kept).

    Args:
        logits: (H, W) float density logits, W = 2H (upper half ceiling, lower half floor).
        options: camera height, secondary cameras, merge, simplification, plan source and polygon kind
            (``LayoutOptions``; default: its defaults, a 1.6 m camera).

    Returns:
        The ``Layout`` in metres.

    Raises:
        InvalidDensityError: malformed logits.
        NoValidLayoutError: the density does not describe a room around the camera.
    """
    retain_freed_memory()  # the marcher's arrays reuse freed heap (``seg2reg.service.core.allocator``)
    start = time.perf_counter()
    options = checked_options(options)
    logits = validate_logits(logits)
    timings: dict[str, float] = {}

    floor_depth = _floor_depths(logits)
    ceiling_depth = _primary_depths(logits, equirect.TEMPORARY_CEILING_Z)[0]
    timings["primary"] = _elapsed_ms(start)
    mark = time.perf_counter()
    plan = _choose_plan(floor_depth, ceiling_depth, options)
    timings["height"] = _elapsed_ms(mark)
    mark = time.perf_counter()
    cameras, polygons = _secondary_polygons(logits, plan, options)
    timings["secondary"] = _elapsed_ms(mark)
    mark = time.perf_counter()
    floor = _merge(plan.primary, polygons, options)
    timings["merge"] = _elapsed_ms(mark)

    def to_metres(lengths: ArrayLike) -> NDArray[np.float64]:
        return equirect.canonical_to_metres(lengths, options.camera_height_m)

    merged = floor
    mark = time.perf_counter()
    if options.polygon == "walls":
        floor = regularize_walls(floor).corners
    timings["walls"] = _elapsed_ms(mark)
    mark = time.perf_counter()
    signals = confidence_signals(logits, floor_depth, ceiling_depth, plan.agreement, plan.primary, merged)
    walls_confirmed = None
    if options.polygon == "walls":  # a raw polygon's hundreds of edges are no walls to mark
        scaled_ceiling = raymarch.median_ceiling_scale(floor_depth, ceiling_depth) * ceiling_depth
        walls_confirmed = wall_support(floor, floor_depth, scaled_ceiling)
    timings["confidence"] = _elapsed_ms(mark)
    timings["total"] = _elapsed_ms(start)

    return Layout(
        floor_polygon=to_metres(floor),
        layout_height=float(to_metres(plan.height)),
        camera_height=float(options.camera_height_m),
        primary_polygon=to_metres(plan.primary),
        ceiling_polygon=raymarch.ray_directions(logits.shape[1]) * ceiling_depth[:, None],
        secondary_cameras=to_metres(cameras),
        plan_source=plan.source,
        plane_agreement=plan.agreement,
        timings_ms=MappingProxyType(timings),
        confidence=estimate_confidence(signals),
        wall_confidence=walls_confirmed,
        confidence_signals=signals,
    )


def _elapsed_ms(since: float) -> float:
    return (time.perf_counter() - since) * 1e3
