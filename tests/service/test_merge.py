"""MST + tree-diameter merge, union merge, and secondary camera sampling."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from scipy.sparse import coo_matrix
from scipy.spatial.distance import pdist, squareform

from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.geometry.merge import (
    deduplicate_on_grid,
    euclidean_mst,
    merge_mst,
    merge_union,
    simple_polygon,
    tree_diameter_path,
)
from seg2reg.service.core.geometry.polygon import points_in_polygon, signed_area
from seg2reg.service.core.geometry.secondary import sample_secondary_cameras
from seg2reg.service.core.metrics import iou_2d

L_ROOM = np.array([[0, 0], [4, 0], [4, 1], [1, 1], [1, 3], [0, 3]], dtype=float)


def _perimeter_samples(polygon: np.ndarray, spacing: float) -> np.ndarray:
    edges = []
    for start, end in zip(polygon, np.roll(polygon, -1, axis=0)):
        n = int(np.ceil(np.linalg.norm(end - start) / spacing))
        edges.append(start + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (end - start))
    return np.concatenate(edges)


def test_deduplicate_replaces_each_cell_by_its_mean() -> None:
    points = np.array([[0.01, 0.01], [0.03, 0.05], [0.51, 0.02], [0.52, 0.02]])
    merged = deduplicate_on_grid(points, cell=0.1)
    np.testing.assert_allclose(merged, [[0.02, 0.03], [0.515, 0.02]])


def _dense_mst_length(points: np.ndarray) -> float:
    """The EMST's length by Prim's algorithm on the complete graph (the paper's dense distance matrix)."""
    distances = squareform(pdist(points))
    in_tree, nearest, total = np.zeros(len(points), bool), distances[0].copy(), 0.0
    in_tree[0] = True
    for _ in range(len(points) - 1):
        candidate = int(np.argmin(np.where(in_tree, np.inf, nearest)))
        total += nearest[candidate]
        in_tree[candidate] = True
        nearest = np.minimum(nearest, distances[candidate])
    return total


@pytest.mark.parametrize("seed", range(4))
def test_euclidean_mst_is_the_minimum_spanning_tree_of_all_pairs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    walls = _perimeter_samples(L_ROOM, 0.05) + rng.normal(0.0, 0.01, (len(_perimeter_samples(L_ROOM, 0.05)), 2))
    for points in (rng.uniform(-5.0, 5.0, (300, 2)), walls):
        tree = euclidean_mst(points)
        assert tree.nnz == len(points) - 1
        assert tree.sum() == pytest.approx(_dense_mst_length(points), rel=1e-12)


def test_euclidean_mst_spans_points_that_coincide_in_float32() -> None:
    # 1 + 1e-9 and 1 are one float32 value: the float32 triangulation misses a point, Qhull's does not.
    points = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 1.0], [1.0 + 1e-9, 1.0], [1.0, -1.5]])
    tree = euclidean_mst(points)
    assert tree.nnz == len(points) - 1
    assert tree.sum() == pytest.approx(_dense_mst_length(points), rel=1e-12)


def test_tree_diameter_skips_a_spur() -> None:
    # path 0-1-2-3-4 (unit edges) with a spur 2-5 of length 1.5: diameter is 0…4 (length 4)
    rows, cols = [0, 1, 2, 3, 2], [1, 2, 3, 4, 5]
    tree = coo_matrix(([1.0, 1.0, 1.0, 1.0, 1.5], (rows, cols)), shape=(6, 6)).tocsr()
    path = tree_diameter_path(tree).tolist()
    assert path in ([0, 1, 2, 3, 4], [4, 3, 2, 1, 0])


def test_mst_recovers_a_shuffled_noisy_room_outline() -> None:
    rng = np.random.default_rng(3)
    samples = _perimeter_samples(L_ROOM, 0.02)
    samples = rng.permutation(np.concatenate([samples, samples + rng.normal(0.0, 0.003, samples.shape)]))
    merged = merge_mst(samples, dedup_grid=0.005)
    assert shapely.Polygon(merged).is_valid and signed_area(merged) > 0
    assert iou_2d(merged, L_ROOM) > 0.99


def test_mst_rejects_collinear_or_too_few_vertices() -> None:
    with pytest.raises(NoValidLayoutError):
        merge_mst(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]))
    with pytest.raises(NoValidLayoutError):
        merge_mst(np.array([[0.0, 0.0], [0.001, 0.0]]))


def test_simple_polygon_repairs_a_bow_tie_deterministically() -> None:
    bow_tie = np.array([[0.0, 0.0], [2.0, 1.0], [2.0, 0.0], [0.0, 1.2]])
    repaired = simple_polygon(bow_tie)
    assert shapely.Polygon(repaired).is_valid and signed_area(repaired) > 0
    # the edges cross at (12/11, 6/11); the larger lobe is the left triangle, area ½·1.2·12/11
    assert signed_area(repaired) == pytest.approx(0.5 * 1.2 * 12 / 11)
    assert np.all(repaired[:, 0] <= 12 / 11 + 1e-9)
    np.testing.assert_array_equal(repaired, simple_polygon(bow_tie))


def test_simple_polygon_keeps_a_simple_ring_and_orients_it() -> None:
    clockwise = L_ROOM[::-1]
    result = simple_polygon(clockwise)
    assert signed_area(result) == pytest.approx(abs(signed_area(L_ROOM)))
    assert {tuple(p) for p in result} == {tuple(p) for p in L_ROOM}


def test_union_of_two_overlapping_rectangles() -> None:
    a = np.array([[0, 0], [4, 0], [4, 1], [0, 1]], dtype=float)
    b = np.array([[0, 0], [1, 0], [1, 3], [0, 3]], dtype=float)
    merged = merge_union([a, b])
    assert signed_area(merged) == pytest.approx(6.0)
    assert iou_2d(merged, L_ROOM) == pytest.approx(1.0)


def test_secondary_cameras_are_reproducible_and_inside() -> None:
    first = sample_secondary_cameras(L_ROOM - [0.5, 0.5], 40, np.random.default_rng(7))
    again = sample_secondary_cameras(L_ROOM - [0.5, 0.5], 40, np.random.default_rng(7))
    other = sample_secondary_cameras(L_ROOM - [0.5, 0.5], 40, np.random.default_rng(8))
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert first.shape == (40, 2)
    assert points_in_polygon(first, (L_ROOM - [0.5, 0.5]) * 0.9).all()


def test_secondary_cameras_are_uniform_over_the_area() -> None:
    square = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    cameras = sample_secondary_cameras(square, 4000, np.random.default_rng(0), shrink=1.0)
    assert np.mean(cameras[:, 0] < 0) == pytest.approx(0.5, abs=0.03)
    assert np.mean(np.hypot(*cameras.T) < 0.5) == pytest.approx(np.pi * 0.25 / 4, abs=0.03)


# A 4 × 4 room around the camera with a 0.6-wide, 3-long lobe through a "doorway" on its right.
LEAKY_ROOM = np.array([[-2, -2], [2, -2], [2, -0.3], [5, -0.3], [5, 0.3], [2, 0.3], [2, 2], [-2, 2]], dtype=float)


def test_secondary_cameras_stay_out_of_a_narrow_lobe() -> None:
    rng = np.random.default_rng(3)
    in_lobe = lambda cameras: np.mean(cameras[:, 0] > 2.0)  # noqa: E731
    kept = sample_secondary_cameras(LEAKY_ROOM, 2000, rng, shrink=1.0, lobe_radius=0.0)
    # The lobe is 1.8 of the 17.8 area units: about 10 % of uniform cameras land in it.
    assert in_lobe(kept) == pytest.approx(1.8 / 17.8, abs=0.02)
    opened = sample_secondary_cameras(LEAKY_ROOM, 2000, rng, shrink=1.0, lobe_radius=0.5)
    # Points near the doorway are ≥ 0.5 from every wall up to x = 2 − √(0.5² − 0.3²) = 1.6, so the
    # opening reaches at most 0.1 past the doorway plane (x = 2): nothing deeper in the lobe.
    assert in_lobe(opened) < 0.01 and opened[:, 0].max() <= 2.1 + 1e-9
    # Away from the lobe the opening keeps the square (its corners rounded by the radius only).
    assert np.mean(opened[:, 0] < 0) == pytest.approx(0.5, abs=0.03)


def test_secondary_cameras_stay_on_the_camera_side_of_a_narrow_neck() -> None:
    # The 4 × 4 room, a 0.6-wide neck 1 long, then a 3 × 3 floor of the next room seen through it.
    beyond = np.array(
        [
            [-2, -2],
            [2, -2],
            [2, -0.3],
            [3, -0.3],
            [3, -1.5],
            [6, -1.5],
            [6, 1.5],
            [3, 1.5],
            [3, 0.3],
            [2, 0.3],
            [2, 2],
            [-2, 2],
        ],
        dtype=float,
    )
    kept = sample_secondary_cameras(beyond, 1000, np.random.default_rng(1), shrink=1.0, lobe_radius=0.0)
    assert np.mean(kept[:, 0] > 3) > 0.25  # 9 of the 25.6 area units
    opened = sample_secondary_cameras(beyond, 1000, np.random.default_rng(1), shrink=1.0, lobe_radius=0.5)
    # The opening's exact reach into the neck is x = 2.1 (a disc of 0.5 through the neck's corners
    # (2, ±0.3) has its centre at x = 1.6); it is rasterised on cells of 0.5 / 16, whose diagonal
    # bounds the error.
    assert opened[:, 0].max() <= 2.1 + np.sqrt(2) * 0.5 / 16


def test_secondary_cameras_fill_a_corridor_narrower_than_the_lobes() -> None:
    corridor = np.array([[-3, -0.4], [3, -0.4], [3, 0.4], [-3, 0.4]], dtype=float)
    cameras = sample_secondary_cameras(corridor, 200, np.random.default_rng(0), shrink=1.0, lobe_radius=0.5)
    assert cameras.shape == (200, 2) and np.abs(cameras[:, 1]).max() < 0.4
    assert cameras[:, 0].min() < -2.5 and cameras[:, 0].max() > 2.5


def test_secondary_cameras_edge_cases() -> None:
    assert sample_secondary_cameras(L_ROOM, 0, np.random.default_rng(0)).shape == (0, 2)
    with pytest.raises(NoValidLayoutError):
        sample_secondary_cameras(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 4, np.random.default_rng(0))
