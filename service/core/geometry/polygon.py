"""Vectorised 2D polygon primitives on the floor plan (paper frame, any length unit).

Polygons are (K, 2) float arrays of (x, y) vertices, implicitly closed (vertex K−1
connects back to vertex 0), with no repeated closing vertex.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.geometry.equirect import col_to_u, u_to_direction

_PARALLEL_EPS = 1e-12

DEFAULT_VISIBILITY_RAYS = 4096
"""Rays of ``visibility_polygon``: 0.088° apart, a 1.5 cm gap between rays at 10 m."""


def polygon_edges(polygon: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(K, 2) polygon → (starts (K, 2), vectors (K, 2)) of its closed edges."""
    starts = np.asarray(polygon, dtype=np.float64)
    return starts, np.concatenate([starts[1:], starts[:1]]) - starts  # np.roll, without its overhead


def edge_lengths(polygon: ArrayLike) -> NDArray[np.float64]:
    """(K, 2) polygon → (K,) float64 lengths of its closed edges (vertex i → i + 1), polygon units."""
    _, vectors = polygon_edges(polygon)
    return np.hypot(vectors[:, 0], vectors[:, 1])


def signed_area(polygon: ArrayLike) -> float:
    """Shoelace area of a (K, 2) polygon; positive when counter-clockwise in (x, y)."""
    p = np.asarray(polygon, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    closing = x[-1] * y[0] - x[0] * y[-1]  # the edge from the last vertex back to the first
    return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]) + closing)


def orient_counterclockwise(polygon: ArrayLike) -> NDArray[np.float64]:
    """Return the (K, 2) polygon with counter-clockwise vertex order (x right, y up)."""
    p = np.asarray(polygon, dtype=np.float64)
    return p[::-1].copy() if signed_area(p) < 0 else p.copy()


def points_in_polygon(points: ArrayLike, polygon: ArrayLike) -> NDArray[np.bool_]:
    """Point-in-polygon test, vectorised by ``shapely.contains_xy``.

    Args:
        points: (..., 2) query points.
        polygon: (K, 2) vertices.

    Returns:
        (...) bool, True strictly inside. Points exactly on an edge or a vertex are outside
        (shapely's "contains" excludes the boundary); a polygon of fewer than 3 vertices
        contains nothing. A self-crossing polygon is read by the even-odd rule.
    """
    pts = np.asarray(points, dtype=np.float64)
    vertices = np.asarray(polygon, dtype=np.float64)
    if len(vertices) < 3:
        return np.zeros(pts.shape[:-1], dtype=bool)
    inside = shapely.contains_xy(shapely.Polygon(vertices), pts[..., 0], pts[..., 1])
    return np.asarray(inside, dtype=bool)


def ray_polygon_intersection(
    directions: ArrayLike, polygon: ArrayLike, origin: ArrayLike = (0.0, 0.0)
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Nearest intersection of rays from ``origin`` with the polygon's edges.

    Args:
        directions: (R, 2) ray directions (unit length for the distance to be metric).
        polygon: (K, 2) vertices.
        origin: (2,) shared ray origin.

    Returns:
        distance: (R,) ray parameter t ≥ 0 of the nearest hit (``inf`` where none).
        edge: (R,) index k of the hit edge (vertex k → k+1), −1 where none.
    """
    d = np.asarray(directions, dtype=np.float64)
    starts, vectors = polygon_edges(polygon)
    rel = starts - np.asarray(origin, dtype=np.float64)  # (K, 2)
    denom = d[:, None, 0] * vectors[None, :, 1] - d[:, None, 1] * vectors[None, :, 0]  # (R, K)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rel[None, :, 0] * vectors[None, :, 1] - rel[None, :, 1] * vectors[None, :, 0]) / denom
        s = (rel[None, :, 0] * d[:, None, 1] - rel[None, :, 1] * d[:, None, 0]) / denom
    valid = (np.abs(denom) > _PARALLEL_EPS) & (t >= 0.0) & (s >= 0.0) & (s < 1.0)
    t = np.where(valid, t, np.inf)
    edge = np.argmin(t, axis=1)
    distance = t[np.arange(len(d)), edge]
    return distance, np.where(np.isfinite(distance), edge, -1)


def visibility_polygon(
    polygon: ArrayLike, origin: ArrayLike = (0.0, 0.0), n_rays: int = DEFAULT_VISIBILITY_RAYS
) -> NDArray[np.float64]:
    """The part of a room's floor seen from ``origin`` through its walls alone (no furniture).

    One ray per image column of an ``n_rays``-wide panorama (u = ((j + .5)/n − .5)·2π,
    direction (sin u, cos u)) stops at the nearest wall; the hits, in column order, are the
    vertices. Where a wall hides part of the room the result closes it along the sight line.

    Args:
        polygon: (K, 2) room vertices, ``origin`` strictly inside.
        origin: (2,) camera position on the floor plan.
        n_rays: number of rays (vertices of the result), ≥ 3.

    Returns:
        (n_rays, 2) float64 vertices, same unit as ``polygon``.
    """
    directions = u_to_direction(col_to_u(np.arange(n_rays), n_rays))
    distance, _ = ray_polygon_intersection(directions, polygon, origin)
    if not np.all(np.isfinite(distance)):
        raise ValueError("visibility_polygon: the origin is not inside the polygon (a ray meets no wall)")
    return np.asarray(origin, dtype=np.float64) + directions * distance[:, None]


def star_polygon_iou(directions: ArrayLike, radii_a: ArrayLike, radii_b: ArrayLike) -> float:
    """Exact IoU of two polygons star-shaped around the origin with vertices on the same rays.

    Polygon A has vertex i at ``radii_a[i] · directions[i]`` (B likewise), the rays in angular
    order around the full circle (e.g. ``raymarch.ray_directions``), each wedge between
    consecutive rays under a half turn. In a wedge both polygons are triangles with the origin;
    where their far edges cross, the intersection is the two triangles on either side of the
    crossing point X = p·d_i + q·d_{i+1} (from p/a_i + q/a_{i+1} = 1 = p/b_i + q/b_{i+1}), else
    the triangle of the nearer ends. O(K), no polygon library (what the plane agreement needs for
    its 1,024-vertex polygons: shapely took 2–3 ms).

    Args:
        directions: (K, 2) unit ray directions, K ≥ 3.
        radii_a, radii_b: (K,) distances > 0 along them.

    Returns:
        |A ∩ B| / |A ∪ B| in [0, 1].
    """
    d = np.asarray(directions, dtype=np.float64)
    a, b = np.asarray(radii_a, dtype=np.float64), np.asarray(radii_b, dtype=np.float64)
    a_next, b_next = np.roll(a, -1), np.roll(b, -1)
    d_next = np.roll(d, -1, axis=0)
    half_sine = 0.5 * np.abs(d[:, 0] * d_next[:, 1] - d[:, 1] * d_next[:, 0])  # triangle area per r·r'
    near, near_next = np.minimum(a, b), np.minimum(a_next, b_next)
    crossing = (a - b) * (a_next - b_next) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        determinant = 1.0 / (a * b_next) - 1.0 / (a_next * b)
        p = (1.0 / b_next - 1.0 / a_next) / determinant
        q = (1.0 / a - 1.0 / b) / determinant
        wedge = np.where(crossing, near * q + p * near_next, near * near_next)  # NaN only where unused
    intersection = float(np.dot(half_sine, wedge))
    union = float(np.dot(half_sine, a * a_next + b * b_next)) - intersection
    return intersection / union


def fill_star_gaps(directions: ArrayLike, radii: ArrayLike, missing: ArrayLike) -> NDArray[np.float64]:
    """Radii of a star-shaped polygon with its missing rays put on the chord between the nearest
    rays on either side that are not missing (cyclic): the polygon of the other rays, one vertex per
    ray kept. A gap of half a turn or more has no chord in front of the centre: its rays keep their
    radii.

    Args:
        directions: (N, 2) unit ray directions, in cyclic order.
        radii: (N,) distances along them.
        missing: (N,) bool, the rays to replace.

    Returns:
        (N,) float64 radii; a copy of ``radii`` when none or all are missing.
    """
    directions, radii = np.asarray(directions, np.float64), np.array(radii, np.float64)
    missing = np.asarray(missing, bool)
    kept = np.flatnonzero(~missing)
    gaps = np.flatnonzero(missing)
    if len(gaps) == 0 or len(kept) == 0:
        return radii
    after = np.searchsorted(kept, gaps) % len(kept)
    start = directions[kept[after - 1]] * radii[kept[after - 1], None]
    chord = directions[kept[after]] * radii[kept[after], None] - start
    ray = directions[gaps]
    across = cross_z(ray, chord)
    with np.errstate(divide="ignore", invalid="ignore"):
        distance, along = cross_z(start, chord) / across, cross_z(start, ray) / across
    on_chord = np.isfinite(distance) & (distance > 0) & (along >= 0) & (along <= 1)
    radii[gaps] = np.where(on_chord, distance, radii[gaps])
    return radii


def cross_z(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """(…) the z component of a × b for (…, 2) vectors."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
