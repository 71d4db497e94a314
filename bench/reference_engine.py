"""Frozen reference of the secondary cameras, marching and MST merge (as at commit efdcd34).

A verbatim copy of that day's ``secondary.sample_secondary_cameras`` (opening of the full
primary polygon), ``raymarch.render_rays`` and ``merge.merge_mst``: fixed uniform
samples marched in chunks of 32, rays dropped once their transmittance is below 1e-4, every
rendered vertex handed to the MST. A plain module: ``reference_layout.py`` calls the three
where ``density_to_layout`` calls the engine's, ``bench_layout.py`` measures the engine against
that in the same run, on the same CPU and load, and ``tests/bench/test_reference_engine.py``
compares the three with the engine's. Do not optimise this file.
"""

from __future__ import annotations

import cv2
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import Delaunay, QhullError

from seg2reg.service.core.errors import InvalidDensityError, InvalidParameterError, NoValidLayoutError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.merge import DEFAULT_DEDUP_GRID, simple_polygon, tree_diameter_path
from seg2reg.service.core.geometry.raymarch import (
    DEFAULT_CHUNK_SAMPLES,
    DEFAULT_STOP_TRANSMITTANCE,
    FAR_CANONICAL,
    _float_array,
    uniform_sample_distances,
)
from seg2reg.service.core.geometry.vector_math import (
    numpy_softplus_in_place as _softplus_in_place,  # that day's softplus (the engine's float32 path now uses OpenCV)
)

FloatArray = NDArray[np.floating]

_RAY_BLOCK = 8192


class _PlaneLookup:
    """Bilinear lookup of one half of a logit map; columns wrap circularly, rows clamp."""

    def __init__(self, logits: FloatArray, plane_z: float) -> None:
        height, width = logits.shape
        half = height // 2
        rows = logits[half:] if plane_z > 0 else logits[:half]
        # One wrapped column on each side: padded column j + 1 is image column j.
        self.table = np.ascontiguousarray(np.concatenate([rows[:, -1:], rows, rows[:, :1]], axis=1))
        self.row_offset = half if plane_z > 0 else 0
        self.col_scale = width / (2.0 * np.pi)
        self.col_offset = width / 2.0 - 0.5 + 1.0
        self.row_scale = height / np.pi
        self.row_shift = height / 2.0 - 0.5 - self.row_offset

    def __call__(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Interpolated logits at azimuths u and elevations v (same shape, radians)."""
        return self.sample_in_place(np.array(u), np.array(v))

    def sample_in_place(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Like calling the lookup, but overwrites ``u`` and ``v`` with pixel coordinates."""
        cols, rows = u, v
        cols *= self.col_scale
        cols += self.col_offset
        rows *= self.row_scale
        rows += self.row_shift
        if self.table.dtype == np.float32:
            return cv2.remap(self.table, cols, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return self._exact(rows, cols)

    def _exact(self, rows: FloatArray, cols: FloatArray) -> FloatArray:
        """Bilinear gather in NumPy (float64); overwrites ``rows`` and ``cols``."""
        n_rows, n_cols = self.table.shape
        np.clip(rows, 0.0, n_rows - 1.0, out=rows)
        index = np.minimum(rows.astype(np.intp), n_rows - 2)
        col0 = np.minimum(cols.astype(np.intp), n_cols - 2)
        rows -= index  # fractional parts
        cols -= col0
        index *= n_cols
        index += col0
        flat = self.table.ravel()
        top, top_right = flat.take(index), flat.take(index + 1)
        bottom, bottom_right = flat.take(index + n_cols), flat.take(index + n_cols + 1)
        top_right -= top
        top_right *= cols
        top += top_right
        bottom_right -= bottom
        bottom_right *= cols
        bottom += bottom_right
        bottom -= top
        bottom *= rows
        top += bottom
        return top


def render_rays(
    logits: ArrayLike,
    origins: ArrayLike,
    directions: ArrayLike,
    n_samples: int = 1024,
    far: float = FAR_CANONICAL,
    plane_z: float = equirect.CANONICAL_CAMERA_HEIGHT,
    *,
    stop_transmittance: float = DEFAULT_STOP_TRANSMITTANCE,
    chunk_samples: int = DEFAULT_CHUNK_SAMPLES,
) -> FloatArray:
    """Depths of every direction from every origin on the plane z = plane_z (secondary cameras).

    Samples t_k = far·k/K (``uniform_sample_distances``), bilinear logits of the plane's half
    of the map, Δ from the exact segment angles (module docstring). Rays are marched in
    chunks of ``chunk_samples``; a ray whose transmittance has fallen below
    ``stop_transmittance`` is dropped and its remaining transmittance (< ε) is put at the
    sample after its last marched one, which changes its depth by less than ε·far;
    ``stop_transmittance=0`` marches every ray to the end (exact).

    Args:
        logits: (H, W) density logits (float32 fast path, float64 exact path).
        origins: (N, 2) camera positions on the plan, canonical units.
        directions: (M, 2) unit ray directions.
        n_samples: K samples per ray.
        far: distance of the last sample.
        plane_z: the plane (> 0 floor half of the map, < 0 ceiling half).

    Returns:
        (N, M) depths along each direction, canonical units, logits' dtype.

    Raises:
        InvalidDensityError: ``logits`` is not a 2-D map.
        InvalidParameterError: non-positive counts or ``far``, ``plane_z`` = 0, negative ε.
    """
    logits = _float_array(logits)
    _check_ray_arguments(logits, n_samples, far, plane_z, stop_transmittance, chunk_samples)
    dtype = logits.dtype
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    lookup = _PlaneLookup(logits, plane_z)
    t_all = uniform_sample_distances(n_samples, far).astype(dtype)
    ray_o = np.repeat(origins, len(directions), axis=0)
    ray_d = np.tile(directions, (len(origins), 1))
    depth = np.empty(len(ray_o), dtype=dtype)
    for start in range(0, len(ray_o), _RAY_BLOCK):
        block = slice(start, start + _RAY_BLOCK)
        depth[block] = _march_block(
            lookup, ray_o[block], ray_d[block], t_all, plane_z, stop_transmittance, chunk_samples
        )
    return depth.reshape(len(origins), len(directions))


def _check_ray_arguments(
    logits: FloatArray, n_samples: int, far: float, plane_z: float, stop_transmittance: float, chunk_samples: int
) -> None:
    """Raise typed errors for arguments ``render_rays`` cannot march."""
    if logits.ndim != 2 or logits.shape[0] < 4:
        raise InvalidDensityError(f"density logits must be a 2-D (H ≥ 4, W) array, got shape {logits.shape}")
    if n_samples < 1 or chunk_samples < 1 or not far > 0 or plane_z == 0 or not stop_transmittance >= 0:
        raise InvalidParameterError(
            "render_rays needs n_samples ≥ 1, chunk_samples ≥ 1, far > 0, plane_z ≠ 0 and "
            f"stop_transmittance ≥ 0; got {n_samples}, {chunk_samples}, {far}, {plane_z}, {stop_transmittance}"
        )


def _march_block(
    lookup: _PlaneLookup,
    ray_o: NDArray[np.float64],
    ray_d: NDArray[np.float64],
    t_all: FloatArray,
    plane_z: float,
    stop_transmittance: float,
    chunk_samples: int,
) -> FloatArray:
    """Depths (R,) of R rays; see ``render_rays``. Arrays are (samples, rays) inside."""
    dtype = t_all.dtype
    rays = _RayBlock(ray_o, ray_d, plane_z, dtype)
    step = t_all[-1] / len(t_all)  # far / K
    depth = np.full(len(ray_o), t_all[0], dtype=dtype)  # t_1 + Σ_{k≥2} T_k·step
    transmittance = np.ones(len(ray_o), dtype=dtype)
    active = np.arange(len(ray_o))
    for first in range(0, len(t_all), chunk_samples):
        t = t_all[first : first + chunk_samples]
        t_before = t_all[first - 1] if first else dtype.type(0.0)
        decay = np.exp(-rays.optical_depth(lookup, t, t_before))  # (C, A): T_{k+1} / T at chunk start
        counted = decay[:-1] if first + chunk_samples >= len(t_all) else decay
        depth[active] += step * transmittance * counted.sum(axis=0)
        transmittance *= decay[-1]
        keep = transmittance >= stop_transmittance
        if not keep.all():
            active, transmittance = active[keep], transmittance[keep]
            rays = rays.subset(keep)
        if len(active) == 0:
            break
    return depth


class _RayBlock:
    """Per-ray constants of a block of rays o + t·d on the plane z = plane_z, as (1, A) rows."""

    def __init__(self, ray_o: NDArray[np.float64], ray_d: NDArray[np.float64], plane_z: float, dtype: np.dtype) -> None:
        along = np.einsum("ij,ij->i", ray_o, ray_d)  # the line's foot is at t = −o·d
        offset = np.sqrt(plane_z**2 + (ray_o[:, 0] * ray_d[:, 1] - ray_o[:, 1] * ray_d[:, 0]) ** 2)
        columns = (ray_o[:, 0], ray_o[:, 1], ray_d[:, 0], ray_d[:, 1], along, 1.0 / offset)
        self.constants = np.stack(columns).astype(dtype)  # (6, A)
        self.plane_z = dtype.type(plane_z)

    def subset(self, keep: NDArray[np.bool_]) -> _RayBlock:
        block = object.__new__(_RayBlock)
        block.constants, block.plane_z = self.constants[:, keep], self.plane_z
        return block

    def optical_depth(self, lookup: _PlaneLookup, t: FloatArray, t_before: float) -> FloatArray:
        """(C, A) running sums Σ_{j≤k} ρ_j Δ_j over the chunk's samples t (C,).

        ``t_before`` is the distance of the sample before the chunk (0 for the first).
        """
        ox, oy, dx, dy, along, inv_offset = self.constants[:, None, :]
        x = dx * t[:, None]
        x += ox
        y = dy * t[:, None]
        y += oy
        azimuth = np.arctan2(x, y)
        elevation = np.arctan2(self.plane_z, cv2.magnitude(x, y, magnitude=x), out=x)
        rho = _softplus_in_place(lookup.sample_in_place(azimuth, elevation))
        theta = np.concatenate([[t_before], t]).astype(t.dtype)[:, None] + along
        theta *= inv_offset
        np.arctan(theta, out=theta)  # (C + 1, A) angles seen from the camera
        rho *= np.subtract(theta[1:], theta[:-1], out=y)
        rho *= lookup.row_scale  # Δ in pixels: H/π per radian
        return _prefix_sum_rows(rho)


def _prefix_sum_rows(x: FloatArray) -> FloatArray:
    """In-place inclusive prefix sum along axis 0 (Hillis–Steele: log₂(C) vectorised passes)."""
    shift = 1
    while shift < len(x):
        x[shift:] += x[:-shift]
        shift *= 2
    return x


def deduplicate_on_grid(vertices: ArrayLike, cell: float) -> NDArray[np.float64]:
    """Replace the vertices in each occupied grid cell by their mean.

    Args:
        vertices: (P, 2) points.
        cell: grid cell size > 0 (same units).

    Returns:
        (Q, 2) float64 cell means, Q ≤ P, ordered by cell.
    """
    points = np.asarray(vertices, dtype=np.float64)
    cells = np.floor(points / cell).astype(np.int64)
    cells -= cells.min(axis=0)
    keys = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.stack([np.bincount(inverse, weights=points[:, axis], minlength=len(counts)) for axis in (0, 1)], axis=1)
    return sums / counts[:, None]


def _delaunay_mst(points: NDArray[np.float64]) -> csr_matrix:
    """Euclidean MST of (n, 2) points as a sparse (n, n) matrix of edge lengths."""
    try:
        triangulation = Delaunay(points)
    except QhullError as error:
        raise NoValidLayoutError("the rendered layout vertices are degenerate (collinear)") from error
    indptr, neighbours = triangulation.vertex_neighbor_vertices
    sources = np.repeat(np.arange(len(points)), np.diff(indptr))
    upper = sources < neighbours
    sources, targets = sources[upper], neighbours[upper]
    lengths = np.hypot(*(points[sources] - points[targets]).T)
    graph = coo_matrix((lengths, (sources, targets)), shape=(len(points), len(points))).tocsr()
    return minimum_spanning_tree(graph)


def merge_mst(vertices: ArrayLike, dedup_grid: float = DEFAULT_DEDUP_GRID) -> NDArray[np.float64]:
    """Merge rendered layout vertices by MST + tree diameter (supplementary E).

    Args:
        vertices: (P, 2) all rendered vertices (primary and secondary), any order.
        dedup_grid: cell size > 0 of the grid merge done first.

    Returns:
        (K, 2) float64 simple counter-clockwise polygon, units of the input.

    Raises:
        NoValidLayoutError: fewer than 3 distinct vertices, or they are collinear.
    """
    points = deduplicate_on_grid(vertices, dedup_grid)
    if len(points) < 3:
        raise NoValidLayoutError("fewer than 3 distinct layout vertices were rendered")
    path = tree_diameter_path(_delaunay_mst(points))
    return simple_polygon(points[path])


_DEFAULT_SHRINK = 0.9
_DEFAULT_LOBE_RADIUS = 0.5
_MIN_OPENED_FRACTION = 0.3
_MAX_ROUNDS = 64


def sample_secondary_cameras(
    primary_polygon: ArrayLike,
    n_cameras: int,
    rng: np.random.Generator,
    shrink: float = _DEFAULT_SHRINK,
    lobe_radius: float = _DEFAULT_LOBE_RADIUS,
) -> NDArray[np.float64]:
    """Draw ``n_cameras`` points uniformly inside the shrunk, opened primary polygon.

    The result depends only on the polygon, ``n_cameras``, ``shrink``, ``lobe_radius`` and
    the generator's state, so a seeded generator makes it reproducible.

    Args:
        primary_polygon: (K, 2) polygon star-shaped around the origin (any orientation).
        n_cameras: number of positions N ≥ 0.
        rng: the random source (e.g. ``np.random.default_rng(seed)``).
        shrink: scale factor in (0, 1] applied about the origin before sampling.
        lobe_radius: opening radius, units of the polygon (≥ 0; 0 samples the whole scaled
            polygon, as training does on ground-truth rooms).

    Returns:
        (N, 2) float64 positions, units of the polygon.

    Raises:
        NoValidLayoutError: the polygon has (almost) no area to sample from.
    """
    region = shapely.Polygon(np.asarray(primary_polygon, dtype=np.float64) * shrink)
    if not region.is_valid or region.area <= 0.0:
        raise NoValidLayoutError("the primary layout polygon has no interior to place secondary cameras in")
    region = _without_narrow_lobes(region, lobe_radius)
    shapely.prepare(region)
    x_min, y_min, x_max, y_max = region.bounds
    batch = max(4 * n_cameras, 64)
    accepted: list[NDArray[np.float64]] = []
    n_accepted = 0
    for _ in range(_MAX_ROUNDS):
        if n_accepted >= n_cameras:
            break
        candidates = rng.uniform((x_min, y_min), (x_max, y_max), size=(batch, 2))
        inside = candidates[shapely.contains_xy(region, candidates[:, 0], candidates[:, 1])]
        accepted.append(inside)
        n_accepted += len(inside)
    if n_accepted < n_cameras:
        raise NoValidLayoutError("the primary layout polygon is too thin to place secondary cameras in")
    return np.concatenate(accepted)[:n_cameras] if accepted else np.empty((0, 2))


def _without_narrow_lobes(region: shapely.Polygon, radius: float) -> shapely.Geometry:
    """The part of the morphological opening of ``region`` (by a disc of ``radius``) that holds
    the camera (else its largest part), or ``region`` itself when that part keeps less than
    ``_MIN_OPENED_FRACTION`` of its area.

    Keeping one part drops what lies past a narrow neck, e.g. the floor of the next room seen
    through a doorway, even where that floor is wider than the lobes."""
    if radius <= 0.0:
        return region
    opened = region.buffer(-radius).buffer(radius)
    parts = list(getattr(opened, "geoms", [opened]))
    holding_camera = [part for part in parts if part.contains(shapely.Point(0.0, 0.0))]
    core = holding_camera[0] if holding_camera else max(parts, key=lambda part: part.area)
    if core.is_empty or core.area < _MIN_OPENED_FRACTION * region.area:
        return region
    return core
