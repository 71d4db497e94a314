"""LayoutWarp against independent renderings of the transformed layout."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.data.augment import transforms as T
from seg2reg.data.augment.layoutwarp import backward_maps, edge_backward_matrices, layout_warp, warp_sample
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidImageError, InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import surface_labels

H, W = 128, 256


def _transforms(vertex_count: int, rng: np.random.Generator) -> dict[str, T.LayoutTransform]:
    return {
        "rotation": T.rotation(0.9),
        "flip": T.flip(),
        "pano_stretch": T.pano_stretch(1.4, 0.75),
        "camera_height_up": T.camera_height_adjustment(0.85),
        "camera_height_down": T.camera_height_adjustment(1.2),
        "perturbation": T.vertex_perturbation(rng.uniform(0.93, 1.07, vertex_count)),
        "everything": T.compose(
            T.vertex_perturbation(rng.uniform(0.95, 1.05, vertex_count)),
            T.pano_stretch(0.8, 1.25),
            T.camera_height_adjustment(1.1),
            T.flip(),
            T.rotation(-2.3),
        ),
    }


def _agreement_off_boundaries(labels: np.ndarray, expected: np.ndarray) -> float:
    """Fraction of equal pixels among those whose 3×3 neighbourhood in ``expected`` is uniform."""
    padded = np.pad(expected, ((1, 1), (0, 0)), mode="edge")
    uniform = np.ones(expected.shape, dtype=bool)
    for di in (0, 1, 2):
        for dj in (-1, 0, 1):
            uniform &= np.roll(padded[di : di + H], dj, axis=1) == expected
    assert uniform.mean() > 0.9  # the band is thin: the comparison covers most of the image
    return float((labels[uniform] == expected[uniform]).mean())


def test_warped_labels_match_rendering_of_transformed_room(rooms):
    rng = np.random.default_rng(7)
    for room_name, (polygon, layout_height) in rooms.items():
        labels = surface_labels(polygon, layout_height, H, W)
        for name, transform in _transforms(len(polygon), rng).items():
            warped = layout_warp(labels, polygon, layout_height, transform, interpolation="nearest")
            expected = surface_labels(warped.floor_polygon, warped.layout_height, H, W)
            agreement = _agreement_off_boundaries(warped.image, expected)
            assert agreement >= 0.99, f"{room_name} / {name}: {agreement:.4f}"


def test_warped_layout_is_the_transformed_layout(rooms):
    polygon, layout_height = rooms["l_shape"]
    transform = T.compose(T.flip(), T.camera_height_adjustment(1.25))
    warped = layout_warp(surface_labels(polygon, layout_height, H, W), polygon, layout_height, transform)
    # flip then ×1.25, written out by hand and reordered counter-clockwise (the flip mirrors)
    expected = (polygon * [-1.25, 1.25])[::-1]
    np.testing.assert_array_equal(warped.floor_polygon, transform.transform_polygon(polygon))
    np.testing.assert_allclose(warped.floor_polygon, expected, atol=1e-12)
    assert warped.layout_height == pytest.approx(layout_height * 1.25)


def test_whole_column_rotation_is_an_exact_circular_shift(rooms):
    image = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    polygon, layout_height = rooms["bay_window"]
    for shift in (1, 37, W // 2, W - 5):
        warped = layout_warp(image, polygon, layout_height, T.rotation(shift * 2.0 * np.pi / W))
        np.testing.assert_array_equal(warped.image, np.roll(image, -shift, axis=1))


def test_flip_mirrors_columns_and_twice_is_identity(rooms):
    image = np.random.default_rng(1).integers(0, 256, (H, W, 3), dtype=np.uint8)
    polygon, layout_height = rooms["random_star_0"]
    once = layout_warp(image, polygon, layout_height, T.flip())
    np.testing.assert_array_equal(once.image, image[:, ::-1])
    twice = layout_warp(once.image, once.floor_polygon, once.layout_height, T.flip())
    np.testing.assert_array_equal(twice.image, image)
    np.testing.assert_array_equal(twice.floor_polygon, polygon)
    np.testing.assert_array_equal(T.compose(T.flip(), T.flip()).transform_polygon(polygon), polygon)


def test_corners_map_to_their_source_corners(rooms):
    """Each visible floor and ceiling corner of T(R) must sample the image where R's corner is."""
    polygon, layout_height = rooms["random_star_1"]
    scales = np.linspace(0.9, 1.1, len(polygon))
    transform = T.compose(T.vertex_perturbation(scales), T.pano_stretch(1.2, 0.9), T.camera_height_adjustment(1.15))
    height, width = 256, 512
    map_x, map_y = backward_maps(polygon, layout_height, transform, height, width)
    target, target_height = transform.transform_vertices(polygon), transform.transform_height(layout_height)
    for plane_target, plane_source in ((1.6, 1.6), (1.6 - target_height, 1.6 - layout_height)):
        u_t, v_t = equirect.plane_xy_to_uv(target, plane_target)
        u_s, v_s = equirect.plane_xy_to_uv(polygon, plane_source)
        rows = np.rint(equirect.v_to_row(v_t, height)).astype(int)
        cols = np.rint(equirect.u_to_col(u_t, width)).astype(int) % width
        source_cols = equirect.u_to_col(u_s, width)
        col_error = (map_x[rows, cols] - source_cols + width / 2) % width - width / 2
        np.testing.assert_array_less(np.abs(col_error), 1.5)
        np.testing.assert_array_less(np.abs(map_y[rows, cols] - equirect.v_to_row(v_s, height)), 1.5)


def test_edge_matrices_solve_the_papers_linear_system():
    rng = np.random.default_rng(3)
    source = rng.normal(size=(6, 2)) * 3
    target = rng.normal(size=(6, 2)) * 3
    matrices = edge_backward_matrices(source, target)
    for k in range(6):
        (xt0, yt0), (xt1, yt1) = target[k], target[(k + 1) % 6]
        system = np.array([[xt0, yt0, 0, 0], [0, 0, xt0, yt0], [xt1, yt1, 0, 0], [0, 0, xt1, yt1]])
        rhs = np.concatenate([source[k], source[(k + 1) % 6]])
        np.testing.assert_allclose(matrices[k].ravel(), np.linalg.solve(system, rhs), rtol=1e-9, atol=1e-9)


def test_degenerate_edges_get_finite_transforms_and_warp_correctly():
    # a repeated vertex (zero-length edge) and an edge (3, 3) → (1, 1) that points at the camera
    polygon = np.array([[-2.0, -2.0], [3.0, -2.0], [3.0, -2.0], [3.0, 3.0], [1.0, 1.0], [-2.0, 1.0]])
    matrices = edge_backward_matrices(polygon, polygon * 1.1)
    assert np.all(np.isfinite(matrices))
    np.testing.assert_allclose(matrices[[1, 3]], np.broadcast_to(np.eye(2) / 1.1, (2, 2, 2)), atol=1e-12)
    labels = surface_labels(polygon, 3.0, H, W)
    warped = layout_warp(labels, polygon, 3.0, T.vertex_perturbation([1.0, 1.05, 1.05, 0.95, 1.0, 1.0]), "nearest")
    expected = surface_labels(warped.floor_polygon, warped.layout_height, H, W)
    assert _agreement_off_boundaries(warped.image, expected) >= 0.99


def test_odd_height_images_warp_their_horizon_row(rooms):
    polygon, layout_height = rooms["cuboid"]
    height, width = 63, 126  # row 31 lies exactly on the horizon (v = 0, a wall pixel)
    labels = surface_labels(polygon, layout_height, height, width)
    for transform in (T.pano_stretch(1.3, 0.8), T.camera_height_adjustment(1.2)):
        map_x, map_y = backward_maps(polygon, layout_height, transform, height, width)
        assert np.all(np.isfinite(map_x)) and np.all(np.isfinite(map_y))
        warped = layout_warp(labels, polygon, layout_height, transform, "nearest")
        expected = surface_labels(warped.floor_polygon, warped.layout_height, height, width)
        assert (warped.image == expected).mean() >= 0.98
    stretched_rows = backward_maps(polygon, layout_height, T.pano_stretch(1.3, 0.8), height, width)[1]
    np.testing.assert_allclose(stretched_rows[31], 31.0, atol=1e-4)  # without a height change the horizon stays


def test_warp_sample_keeps_metric_height_and_transforms_visible_polygon(rooms):
    polygon, layout_height = rooms["cuboid"]
    sample = LayoutSample(
        image=np.zeros((H, W, 3), np.uint8),
        floor_polygon=polygon,
        layout_height=layout_height,
        camera_height_m=1.5,
        visible_polygon=polygon * 0.5,
        name="room",
    )
    adjusted = warp_sample(sample, T.compose(T.flip(), T.camera_height_adjustment(1.2)))
    assert adjusted.camera_height_m == pytest.approx(1.25)
    assert adjusted.layout_height * adjusted.camera_height_m == pytest.approx(layout_height * 1.5)
    np.testing.assert_allclose(adjusted.visible_polygon, (polygon * [-0.6, 0.6])[::-1])
    assert adjusted.name == "room"
    perturbed = warp_sample(sample, T.vertex_perturbation([1.0, 1.1, 0.9, 1.0]))
    assert perturbed.visible_polygon is None and perturbed.camera_height_m == 1.5


def test_invalid_inputs_raise_typed_errors(rooms):
    polygon, layout_height = rooms["cuboid"]
    image = np.zeros((H, W, 3), np.uint8)
    with pytest.raises(InvalidImageError):
        layout_warp(np.zeros((H, H, 3), np.uint8), polygon, layout_height, T.identity())
    with pytest.raises(InvalidImageError):
        layout_warp(image.astype(np.float32), polygon, layout_height, T.identity())
    with pytest.raises(InvalidParameterError, match="camera"):  # the camera ends up outside
        layout_warp(image, polygon + [2.5, 0.0], layout_height, T.identity())
    with pytest.raises(InvalidParameterError, match="height"):  # the ceiling drops below the camera
        layout_warp(image, polygon, layout_height, T.camera_height_adjustment(0.5))
    arm_end = rooms["l_shape"][0] - [4.0, 0.0]  # camera at the end of the L's long arm
    with pytest.raises(InvalidParameterError, match="self-intersect"):  # the inner corner pushed through a wall
        layout_warp(image, arm_end, layout_height, T.vertex_perturbation([1.0, 1.0, 1.0, 3.0, 1.0, 1.0]))
    with pytest.raises(InvalidParameterError, match="vertex scales"):
        layout_warp(image, polygon, layout_height, T.vertex_perturbation([1.0, 1.0]))
    with pytest.raises(InvalidParameterError, match="interpolation"):
        layout_warp(image, polygon, layout_height, T.identity(), interpolation="cubic")
