"""The Seg2Reg layout engine: density logit map → floor-plan polygon and height (paper §3.1).

Stages (each timed in ``Layout.timings_ms``):

1. **primary** — floor and ceiling depths from the camera, one ray per image column
   (``raymarch.render_primary``); each primary polygon has one vertex per column.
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
   plane at the cameras' positions / s, the depths × s).
4. **merge** — primary and secondary vertices merged into one simple polygon by MST + tree
   diameter (``merge="mst"``, supplementary E) or by polygon union (``merge="union"``);
   secondary rays that reach ``far`` without meeting a wall contribute no vertex. An
   optional Douglas–Peucker pass (``simplify_tolerance``) reduces the vertex count.

A map is rejected with ``NoValidLayoutError`` when it does not describe a room around the
camera: more than half of the primary rays cross the whole floor half without meeting a
wall, or the median primary depth is below 0.05 (the camera stands on "exterior" floor).

All geometry is computed in canonical units (camera 1.6 above the floor) and converted to
metres at the end by the exact factor ``camera_height / 1.6``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal, get_args

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.errors import InvalidDensityError, InvalidParameterError, NoValidLayoutError
from seg2reg.service.geometry import equirect, raymarch
from seg2reg.service.geometry.merge import DEFAULT_DEDUP_GRID, merge_mst, merge_union, simplify_polygon
from seg2reg.service.geometry.polygon import orient_counterclockwise, signed_area
from seg2reg.service.geometry.secondary import DEFAULT_LOBE_RADIUS, DEFAULT_SHRINK, sample_secondary_cameras
from seg2reg.service.metrics import iou_2d

MIN_HEIGHT = 16
"""Smallest accepted logit map height H (rows); the width must be 2H."""

MERGE_METHODS = ("mst", "union")

PlanSource = Literal["ceiling", "floor"]
"""The boundary the floor plan is traced from: the ceiling line (default) or the floor line (the paper's)."""

PLAN_SOURCES: tuple[str, ...] = get_args(PlanSource)

DEFAULT_PLAN_SOURCE: PlanSource = "ceiling"
"""Where every entry point (engine, predictor, CLI, REST) traces the plan unless told otherwise."""

DEFAULT_MIN_PLANE_AGREEMENT = 0.5
"""Below this IoU of the floor and scaled ceiling primary polygons the plan falls back to the floor.
On 300 synthetic test rooms (three sets) the bundled model's agreement is never below 0.556, so the
fallback only acts on panoramas unlike any training room, where the ceiling line is least trusted."""

DEFAULT_SECONDARY_SAMPLES = 512
"""Samples per secondary ray (K; the paper's 1024 is an option). A ray is marched until it meets a
wall, so the cost grows with the room: on real panoramas, larger than the synthetic test rooms,
K = 1024 took the end-to-end p90 over 100 ms. The step far/K = 3.1 canonical cm is still finer
than a 256-row map's radial pixel on the floor plane beyond 1.3 units, as in training (``rendering.n_samples``
512 in the configs); the bundled model's 2D IoU moved by at most 0.0003 on four synthetic sets."""

_MAX_OPEN_FRACTION = 0.5
"""The room is rejected when more columns than this see no wall (residual transmittance > ½)."""

_MIN_MEDIAN_DEPTH = 0.05
"""The room is rejected when its median primary depth is below this (canonical units)."""

_INTERIOR_MARGIN = 0.05
"""Secondary vertices deeper than this inside the primary polygon are not merged (canonical units)."""

_FAR_HIT_FRACTION = 0.999
"""Secondary rays rendering ≥ this × far met no wall; their vertices are not merged."""


@dataclass(frozen=True)
class Layout:
    """A reconstructed room layout (paper axes: x = r·sin u, y = r·cos u; camera at the origin).

    Attributes:
        floor_polygon: (K, 2) float64 metres, counter-clockwise, the merged floor plan.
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
            independent reads of the same room; low values flag an unreliable layout.
        timings_ms: per-stage wall time, ms: "primary", "height", "secondary", "merge", "total".

    The arrays are stored as read-only float64 copies, so a ``Layout`` is immutable.
    """

    floor_polygon: NDArray[np.float64]
    layout_height: float
    camera_height: float
    primary_polygon: NDArray[np.float64]
    ceiling_polygon: NDArray[np.float64]
    secondary_cameras: NDArray[np.float64]
    plan_source: str
    plane_agreement: float
    timings_ms: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("floor_polygon", "primary_polygon", "ceiling_polygon", "secondary_cameras"):
            array = np.array(getattr(self, name), dtype=np.float64)
            array.flags.writeable = False
            object.__setattr__(self, name, array)

    @property
    def area_m2(self) -> float:
        """Floor area of ``floor_polygon``, m²."""
        return abs(signed_area(self.floor_polygon))

    @property
    def n_vertices(self) -> int:
        """Number of vertices of ``floor_polygon``."""
        return int(len(self.floor_polygon))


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
        raise InvalidDensityError(
            f"density logits must be (H, 2H) with even H ≥ {MIN_HEIGHT}, got shape {array.shape}"
        )
    if not np.isfinite(array).all():
        raise InvalidDensityError("density logits contain NaN or infinite values")
    return array if array.dtype in (np.float32, np.float64) else array.astype(np.float32)


@dataclass(frozen=True)
class _Options:
    """The secondary-camera and merge options of ``density_to_layout``."""

    secondary: bool
    n_secondary: int
    secondary_rays: int
    secondary_samples: int
    far: float
    merge: str
    seed: int
    camera_shrink: float
    camera_lobe_radius: float
    dedup_grid: float
    simplify_tolerance: float
    plan_source: str
    min_plane_agreement: float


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


def _check_parameters(camera_height: float, options: _Options) -> None:
    """Raise ``InvalidParameterError`` for out-of-range arguments of ``density_to_layout``."""
    if not (_is_finite_number(camera_height) and camera_height > 0):
        raise InvalidParameterError(
            f"camera_height must be a positive finite number of metres, got {camera_height!r}"
        )
    if not (_is_finite_number(options.far) and options.far > 0):
        raise InvalidParameterError(f"far must be positive and finite, got {options.far!r}")
    if options.n_secondary < 0 or options.secondary_rays < 3 or options.secondary_samples < 2:
        raise InvalidParameterError(
            "need n_secondary ≥ 0, secondary_rays ≥ 3 and secondary_samples ≥ 2, got "
            f"{options.n_secondary}, {options.secondary_rays}, {options.secondary_samples}"
        )
    if options.merge not in MERGE_METHODS:
        raise InvalidParameterError(f"merge must be one of {MERGE_METHODS}, got {options.merge!r}")
    if not (_is_finite_number(options.camera_shrink) and 0 < options.camera_shrink <= 1):
        raise InvalidParameterError(f"camera_shrink must be in (0, 1], got {options.camera_shrink!r}")
    if not (_is_finite_number(options.camera_lobe_radius) and options.camera_lobe_radius >= 0):
        raise InvalidParameterError(f"camera_lobe_radius must be ≥ 0, got {options.camera_lobe_radius!r}")
    if not (_is_finite_number(options.dedup_grid) and options.dedup_grid > 0):
        raise InvalidParameterError(f"dedup_grid must be positive, got {options.dedup_grid!r}")
    if not (_is_finite_number(options.simplify_tolerance) and options.simplify_tolerance >= 0):
        raise InvalidParameterError(f"simplify_tolerance must be ≥ 0, got {options.simplify_tolerance!r}")
    if options.plan_source not in PLAN_SOURCES:
        raise InvalidParameterError(f"plan_source must be one of {PLAN_SOURCES}, got {options.plan_source!r}")
    if not (_is_finite_number(options.min_plane_agreement) and 0 <= options.min_plane_agreement <= 1):
        raise InvalidParameterError(f"min_plane_agreement must be in [0, 1], got {options.min_plane_agreement!r}")


def _is_finite_number(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and bool(np.isfinite(value))


def _floor_depths(logits: NDArray[np.floating]) -> NDArray[np.float64]:
    """Primary floor depths (W,), canonical; rejects non-rooms."""
    depth, residual = raymarch.render_primary(logits, equirect.CANONICAL_CAMERA_HEIGHT)
    depth = depth.astype(np.float64)
    if np.mean(residual > 0.5) > _MAX_OPEN_FRACTION:
        raise NoValidLayoutError("the density map does not enclose the camera (most columns see no wall)")
    if np.median(depth) < _MIN_MEDIAN_DEPTH:
        raise NoValidLayoutError("the density map puts the camera outside the room (no floor around it)")
    return depth


def _choose_plan(floor_depth: NDArray[np.float64], ceiling_depth: NDArray[np.float64], options: _Options) -> _Plan:
    """The ceiling plan when asked for and consistent with the floor, else the floor plan (paper)."""
    directions = raymarch.ray_directions(len(floor_depth))
    floor_primary = directions * floor_depth[:, None]
    scale = raymarch.median_ceiling_scale(floor_depth, ceiling_depth)
    ceiling_primary = directions * (scale * ceiling_depth)[:, None]
    agreement = iou_2d(floor_primary, ceiling_primary)  # both star-shaped around the camera, so simple
    if options.plan_source == "ceiling" and agreement >= options.min_plane_agreement:
        height = raymarch.height_from_ceiling_scale(scale)
        return _Plan("ceiling", equirect.TEMPORARY_CEILING_Z, scale, ceiling_primary, height, agreement)
    height = raymarch.layout_height_from_depths(floor_depth, ceiling_depth)
    return _Plan("floor", equirect.CANONICAL_CAMERA_HEIGHT, 1.0, floor_primary, height, agreement)


def _secondary_polygons(
    logits: NDArray[np.floating], plan: _Plan, options: _Options
) -> tuple[NDArray[np.float64], list[NDArray[np.float64]]]:
    """Secondary cameras (N, 2) and their rendered polygons (≤ M, 2), canonical units.

    The rays march on the plan's source plane, in its units (positions and ``far`` / scale,
    depths × scale). Rays that met no wall before ``far`` are left out of their polygon.
    """
    if not options.secondary or options.n_secondary == 0:
        return np.empty((0, 2)), []
    rng = np.random.default_rng(options.seed)
    cameras = sample_secondary_cameras(plan.primary, options.n_secondary, rng, options.camera_shrink,
                                       options.camera_lobe_radius)
    directions = raymarch.ray_directions(options.secondary_rays)
    depths = raymarch.render_rays(logits, cameras / plan.scale, directions, options.secondary_samples,
                                  options.far / plan.scale, plan.plane_z)
    depths = depths.astype(np.float64) * plan.scale
    polygons = []
    for origin, depth in zip(cameras, depths):
        hit = depth < _FAR_HIT_FRACTION * options.far
        polygons.append(origin + directions[hit] * depth[hit, None])
    return cameras, polygons


def _beyond_primary(secondary: list[NDArray[np.float64]], primary: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Secondary vertices that are not deep inside the primary polygon.

    The primary polygon is the floor the camera itself sees as free, so a true wall met by a
    secondary ray lies outside it or on its boundary. Vertices more than
    ``_INTERIOR_MARGIN`` inside it come from spurious density and would give the MST a
    shortcut across the room; they are dropped before the merge.
    """
    interior = shapely.buffer(shapely.Polygon(primary), -_INTERIOR_MARGIN)
    if interior.is_empty:
        return secondary
    return [points[~shapely.contains_xy(interior, points[:, 0], points[:, 1])] for points in secondary]


def _merge(
    primary: NDArray[np.float64], secondary: list[NDArray[np.float64]], options: _Options
) -> NDArray[np.float64]:
    """The floor polygon (K, 2) canonical, counter-clockwise, simplified if asked."""
    if not secondary:
        merged = orient_counterclockwise(primary)
    elif options.merge == "mst":
        merged = merge_mst(np.concatenate([primary, *_beyond_primary(secondary, primary)]), options.dedup_grid)
    else:
        merged = merge_union([primary, *secondary])
    return simplify_polygon(merged, options.simplify_tolerance)


def density_to_layout(
    logits: ArrayLike,
    camera_height: float = equirect.CANONICAL_CAMERA_HEIGHT,
    *,
    secondary: bool = True,
    n_secondary: int = 32,
    secondary_rays: int = 256,
    secondary_samples: int = DEFAULT_SECONDARY_SAMPLES,
    far: float = 16.0,
    merge: str = "mst",
    seed: int = 0,
    camera_shrink: float = DEFAULT_SHRINK,
    camera_lobe_radius: float = DEFAULT_LOBE_RADIUS,
    dedup_grid: float = DEFAULT_DEDUP_GRID,
    simplify_tolerance: float = 0.0,
    plan_source: PlanSource = DEFAULT_PLAN_SOURCE,
    min_plane_agreement: float = DEFAULT_MIN_PLANE_AGREEMENT,
) -> Layout:
    """Reconstruct the layout from a density logit map (see the module docstring).

    Args:
        logits: (H, W) float density logits, W = 2H (upper half ceiling, lower half floor).
        camera_height: camera-to-floor distance, metres; scales every output length.
        secondary: render secondary cameras and merge them (else the floor polygon is the
            primary polygon).
        n_secondary: number of secondary cameras N.
        secondary_rays: rays per secondary camera (M; ``W`` gives full resolution).
        secondary_samples: samples per secondary ray (K; ``DEFAULT_SECONDARY_SAMPLES``).
        far: distance of the last secondary sample, canonical units.
        merge: "mst" (MST + tree diameter) or "union".
        seed: seed of the secondary camera sampler (same seed → same layout).
        camera_shrink: secondary cameras are drawn inside the primary polygon scaled by this.
        camera_lobe_radius: secondary cameras avoid lobes of that polygon narrower than twice
            this (canonical units; density leaking through doorways) unless that leaves < 30 %
            of its area; 0 samples the lobes too.
        dedup_grid: grid cell (canonical units) of the vertex merge before the MST.
        simplify_tolerance: if > 0, the floor polygon is simplified (Douglas–Peucker, kept
            simple) with this tolerance in canonical units; 0 keeps every merged vertex, as
            the paper evaluates.
        plan_source: "ceiling" (default) traces the plan from the ceiling line, "floor" from
            the floor line as the paper does (``PLAN_SOURCES``; module docstring, stage 2).
        min_plane_agreement: in [0, 1]; a ceiling plan whose primary polygon has a lower IoU
            with the floor's falls back to the floor plan (0 never falls back).

    Returns:
        The ``Layout`` in metres.

    Raises:
        InvalidDensityError: malformed logits.
        InvalidParameterError: out-of-range parameters.
        NoValidLayoutError: the density does not describe a room around the camera.
    """
    start = time.perf_counter()
    options = _Options(
        secondary, n_secondary, secondary_rays, secondary_samples, far, merge, seed, camera_shrink,
        camera_lobe_radius, dedup_grid, simplify_tolerance, plan_source, min_plane_agreement,
    )
    logits = validate_logits(logits)
    _check_parameters(camera_height, options)
    timings: dict[str, float] = {}

    floor_depth = _floor_depths(logits)
    ceiling_depth = raymarch.render_ceiling_primary(logits).astype(np.float64)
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
    timings["total"] = _elapsed_ms(start)

    def to_metres(lengths: ArrayLike) -> NDArray[np.float64]:
        return equirect.canonical_to_metres(lengths, camera_height)

    return Layout(
        floor_polygon=to_metres(floor),
        layout_height=float(to_metres(plan.height)),
        camera_height=float(camera_height),
        primary_polygon=to_metres(plan.primary),
        ceiling_polygon=raymarch.ray_directions(logits.shape[1]) * ceiling_depth[:, None],
        secondary_cameras=to_metres(cameras),
        plan_source=plan.source,
        plane_agreement=plan.agreement,
        timings_ms=MappingProxyType(timings),
    )


def _elapsed_ms(since: float) -> float:
    return (time.perf_counter() - since) * 1e3
