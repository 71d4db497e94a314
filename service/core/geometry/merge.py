"""Merging the primary and secondary layout polygons (paper supplementary E).

``merge_mst`` — the paper's noise-robust merge: connect every rendered vertex by the
Euclidean minimum spanning tree and take the tree's diameter path (the longest path, found
by two shortest-path searches) as the polygon. Instead of the paper's dense distance matrix
(O(n²)), the MST is built on the Delaunay triangulation, which contains the exact Euclidean
MST (O(n log n)). Vertices are first merged on a fine grid (each occupied cell becomes the
mean of its vertices), which removes duplicates and thins oversampled walls; the cell grows
where more than ``MAX_MERGE_VERTICES`` would remain, which bounds the merge's cost.

``merge_union`` — the simple alternative: the union of the polygons' areas.

Both return a simple, counter-clockwise polygon. The diameter path can cross itself where
the tree folds back on itself; such a path is repaired deterministically with
``shapely.make_valid`` and the largest resulting polygon is kept (its outer ring).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra, minimum_spanning_tree
from scipy.spatial import Delaunay, QhullError

from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.geometry.polygon import orient_counterclockwise

DEFAULT_DEDUP_GRID = 2e-2
"""Cell size of the vertex grid merge (canonical units: 2 cm for a 1.6 m camera height)."""

MAX_MERGE_VERTICES = 512
"""Cap on the vertices the Delaunay triangulation and MST see (their cost, about 3 µs per vertex,
is then bounded whatever the room): where the grid merge leaves more, it is redone on a cell
that grows in proportion (the vertices lie along walls, whose cell count goes as 1 / cell). At
512 instead of 1,024 the bench rooms' merge took 9.0 against 12.5 ms (median) and their IoU
moved by −0.0001 (``bench/bench_layout.py``, mean over 4 camera seeds of the median)."""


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


def euclidean_mst(points: NDArray[np.float64]) -> csr_matrix:
    """Euclidean MST of (n, 2) points as a sparse (n, n) matrix of edge lengths: the MST of the
    edges of their Delaunay triangulation, from OpenCV's ``Subdiv2D`` (1.5 against 2.4 ms for
    Qhull's on the bench rooms' ≤ 512 points, the same trees: ``docs/measured-facts.md``), else
    from Qhull where that does not connect every point (points that coincide in float32)."""
    sources, targets = _subdivision_edges(points)
    tree = _spanning_tree(points, sources, targets)
    if tree.nnz == len(points) - 1:
        return tree
    return _spanning_tree(points, *_qhull_edges(points))


def _subdivision_edges(points: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(E,), (E,) point indices of the Delaunay edges of ``cv2.Subdiv2D`` (float32 coordinates);
    the edges to its outer bounding vertices are left out."""
    single = np.ascontiguousarray(points, dtype=np.float32)
    low, high = single.min(axis=0) - 1.0, single.max(axis=0) + 1.0
    subdivision = cv2.Subdiv2D((float(low[0]), float(low[1]), float(high[0] - low[0]), float(high[1] - low[1])))
    subdivision.insert(single)
    ends = np.ascontiguousarray(subdivision.getEdgeList(), dtype=np.float32).view(np.int64).reshape(-1, 2)
    keys = single.view(np.int64).ravel()  # a point's two float32 coordinates as one integer
    order = np.argsort(keys)
    index = order[np.minimum(np.searchsorted(keys, ends, sorter=order), len(keys) - 1)]
    known = np.all(keys[index] == ends, axis=1)
    return index[known, 0], index[known, 1]


def _qhull_edges(points: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """(E,), (E,) point indices of the edges of Qhull's Delaunay triangulation."""
    try:
        triangulation = Delaunay(points)
    except QhullError as error:
        raise NoValidLayoutError("the rendered layout vertices are degenerate (collinear)") from error
    indptr, neighbours = triangulation.vertex_neighbor_vertices
    sources = np.repeat(np.arange(len(points)), np.diff(indptr))
    upper = sources < neighbours
    return sources[upper], neighbours[upper]


def _spanning_tree(points: NDArray[np.float64], sources: NDArray[np.intp], targets: NDArray[np.intp]) -> csr_matrix:
    """Minimum spanning forest of the graph of the given edges, weighted by their lengths."""
    lengths = np.hypot(*(points[sources] - points[targets]).T)
    graph = coo_matrix((lengths, (sources, targets)), shape=(len(points), len(points))).tocsr()
    return minimum_spanning_tree(graph)


def tree_diameter_path(tree: csr_matrix) -> NDArray[np.int64]:
    """Vertex indices of the longest path of a weighted tree (two shortest-path searches).

    Args:
        tree: (n, n) sparse matrix of edge lengths of a spanning tree (either triangle).

    Returns:
        (L,) vertex indices from one end of the diameter to the other.
    """
    from_first = dijkstra(tree, directed=False, indices=0)
    end_a = int(np.argmax(np.where(np.isfinite(from_first), from_first, -1.0)))
    from_a, predecessors = dijkstra(tree, directed=False, indices=end_a, return_predecessors=True)
    end_b = int(np.argmax(np.where(np.isfinite(from_a), from_a, -1.0)))
    path = [end_b]
    while path[-1] != end_a:
        path.append(int(predecessors[path[-1]]))
    return np.asarray(path, dtype=np.int64)


def simple_polygon(ring: ArrayLike) -> NDArray[np.float64]:
    """The (K, 2) ring itself if it is a simple polygon, else its deterministic repair.

    Repair: ``shapely.make_valid`` splits a self-crossing ring into valid pieces; the
    largest polygon's exterior is kept. Always returned counter-clockwise, without the
    closing vertex.

    Raises:
        NoValidLayoutError: nothing with positive area remains.
    """
    ring = np.asarray(ring, dtype=np.float64)
    polygon = shapely.Polygon(ring) if len(ring) >= 3 else shapely.Polygon()
    if not polygon.is_valid:
        polygon = _largest_polygon(shapely.make_valid(polygon))
    if polygon.is_empty or polygon.area <= 0.0:
        raise NoValidLayoutError("the merged layout polygon has no area")
    return orient_counterclockwise(np.asarray(polygon.exterior.coords)[:-1])


def _largest_polygon(geometry: shapely.Geometry) -> shapely.Polygon:
    """The polygon of largest area among a geometry's parts (empty polygon if none).

    Two ``get_parts`` passes flatten a GeometryCollection of (Multi)Polygons and lines.
    """
    parts = [g for g in shapely.get_parts(shapely.get_parts(geometry)) if isinstance(g, shapely.Polygon)]
    return max(parts, key=lambda p: p.area) if parts else shapely.Polygon()


def merge_mst(vertices: ArrayLike, dedup_grid: float = DEFAULT_DEDUP_GRID) -> NDArray[np.float64]:
    """Merge rendered layout vertices by MST + tree diameter (supplementary E).

    Args:
        vertices: (P, 2) all rendered vertices (primary and secondary), any order.
        dedup_grid: cell size > 0 of the grid merge done first; larger where more than
            ``MAX_MERGE_VERTICES`` cells would remain.

    Returns:
        (K, 2) float64 simple counter-clockwise polygon, units of the input.

    Raises:
        NoValidLayoutError: fewer than 3 distinct vertices, or they are collinear.
    """
    points = deduplicate_on_grid(vertices, dedup_grid)
    if len(points) > MAX_MERGE_VERTICES:  # points on walls thin as 1 / cell: about the cap remain
        points = deduplicate_on_grid(vertices, dedup_grid * len(points) / MAX_MERGE_VERTICES)
    if len(points) < 3:
        raise NoValidLayoutError("fewer than 3 distinct layout vertices were rendered")
    path = tree_diameter_path(euclidean_mst(points))
    return simple_polygon(points[path])


def simplify_polygon(polygon: ArrayLike, tolerance: float) -> NDArray[np.float64]:
    """Douglas–Peucker simplification that keeps the polygon simple (``shapely.simplify``).

    Args:
        polygon: (K, 2) simple polygon.
        tolerance: largest allowed deviation, units of the polygon; ≤ 0 returns it unchanged.

    Returns:
        (K', 2) float64 simple counter-clockwise polygon, K' ≤ K.
    """
    if tolerance <= 0:
        return orient_counterclockwise(polygon)
    shape = shapely.simplify(shapely.Polygon(np.asarray(polygon, dtype=np.float64)), tolerance, preserve_topology=True)
    return simple_polygon(np.asarray(shape.exterior.coords)[:-1])


def merge_union(polygons: Sequence[ArrayLike]) -> NDArray[np.float64]:
    """Merge layout polygons by the union of their areas (outer ring of the largest part).

    Args:
        polygons: sequence of (K_i, 2) polygons (each simple, e.g. star-shaped renders).

    Returns:
        (K, 2) float64 simple counter-clockwise polygon.

    Raises:
        NoValidLayoutError: the union has no area.
    """
    shapes = [shapely.make_valid(shapely.Polygon(np.asarray(p, dtype=np.float64))) for p in polygons]
    union = _largest_polygon(shapely.union_all(shapes))
    if union.is_empty:
        raise NoValidLayoutError("the union of the layout polygons has no area")
    return simple_polygon(np.asarray(union.exterior.coords)[:-1])
