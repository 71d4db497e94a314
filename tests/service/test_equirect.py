"""Hand-computed checks of the paper's conventions (supplementary A)."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.layout_maps import (
    CEILING,
    FLOOR,
    WALL,
    boundary_rows,
    column_wall_distances,
    exterior_mask,
    surface_labels,
)
from seg2reg.service.core.geometry.polygon import (
    orient_counterclockwise,
    points_in_polygon,
    ray_polygon_intersection,
    signed_area,
    visibility_polygon,
)

H, W = 512, 1024


def _column_direction(j: float) -> np.ndarray:
    # The pixel-centre offset is undone so that column j looks exactly along the axis.
    return equirect.uv_to_xyz(equirect.col_to_u(j - 0.5, W), 0.0)


def test_centre_column_looks_along_plus_y() -> None:
    np.testing.assert_allclose(_column_direction(W / 2), [0.0, 1.0, 0.0], atol=1e-12)


def test_quarter_column_looks_along_minus_x() -> None:
    np.testing.assert_allclose(_column_direction(W / 4), [-1.0, 0.0, 0.0], atol=1e-12)


def test_three_quarter_column_looks_along_plus_x() -> None:
    np.testing.assert_allclose(_column_direction(3 * W / 4), [1.0, 0.0, 0.0], atol=1e-12)


def test_floor_point_at_45_degrees_is_camera_height_away() -> None:
    xy = equirect.uv_to_plane_xy(0.3, np.pi / 4, equirect.CANONICAL_CAMERA_HEIGHT)
    assert np.hypot(*xy) == pytest.approx(1.6)
    row = equirect.v_to_row(np.pi / 4, H)
    assert row == pytest.approx(0.75 * H - 0.5)


def test_v_is_positive_downward() -> None:
    assert equirect.row_to_v(H - 1, H) > 0 > equirect.row_to_v(0, H)
    assert equirect.uv_to_xyz(0.0, equirect.row_to_v(H - 1, H))[2] > 0


def test_mirrored_columns_look_at_the_opposite_azimuth() -> None:
    columns = np.arange(W)[None, :]
    mirrored = equirect.mirror_columns(columns)[0]
    # the pixel now at column j came from the column whose azimuth is −u(j).
    np.testing.assert_allclose(equirect.col_to_u(mirrored, W), -equirect.col_to_u(np.arange(W), W), atol=1e-12)


def test_half_turn_moves_each_column_by_pi() -> None:
    columns = np.arange(W)[None, :]
    turned = equirect.rotate_half_turn(columns)[0]
    # the pixel now at column j came from azimuth u(j) − π (mod 2π): column W/4 (u = −π/2) from 3W/4.
    assert turned[W // 4] == 3 * W // 4 and turned[0] == W // 2
    shift = np.mod(equirect.col_to_u(np.arange(W), W) - equirect.col_to_u(turned, W), 2 * np.pi)
    np.testing.assert_allclose(shift, np.pi, atol=1e-12)
    np.testing.assert_array_equal(
        equirect.rotate_half_turn(equirect.mirror_columns(columns)),
        equirect.mirror_columns(equirect.rotate_half_turn(columns)),
    )


def test_pixel_uv_xyz_round_trip() -> None:
    rng = np.random.default_rng(0)
    i, j = rng.uniform(0, H - 1, 100), rng.uniform(0, W - 1, 100)
    u, v = equirect.pixel_to_uv(i, j, H, W)
    u2, v2 = equirect.xyz_to_uv(equirect.uv_to_xyz(u, v, rng.uniform(0.5, 9, 100)))
    i2, j2 = equirect.uv_to_pixel(u2, v2, H, W)
    np.testing.assert_allclose(i2, i, atol=1e-9)
    np.testing.assert_allclose(j2, j, atol=1e-9)


def test_plane_xy_round_trip_on_ceiling() -> None:
    xy = np.array([[1.0, 2.0], [-3.0, 0.5]])
    u, v = equirect.plane_xy_to_uv(xy, equirect.TEMPORARY_CEILING_Z)
    assert np.all(v < 0)
    np.testing.assert_allclose(equirect.uv_to_plane_xy(u, v, equirect.TEMPORARY_CEILING_Z), xy, atol=1e-12)


def test_metres_scaling() -> None:
    assert equirect.canonical_to_metres(3.2, 0.8) == pytest.approx(1.6)
    assert equirect.metres_to_canonical(1.6, 0.8) == pytest.approx(3.2)


SQUARE = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])


def test_polygon_area_orientation_and_containment() -> None:
    assert signed_area(SQUARE) == pytest.approx(16.0)
    assert signed_area(SQUARE[::-1]) == pytest.approx(-16.0)
    np.testing.assert_array_equal(orient_counterclockwise(SQUARE[::-1]), SQUARE[::-1][::-1])
    inside = points_in_polygon(np.array([[0.0, 0.0], [1.9, -1.9], [2.1, 0.0], [0.0, -5.0]]), SQUARE)
    np.testing.assert_array_equal(inside, [True, True, False, False])


def test_ray_polygon_intersection_hits_nearest_wall() -> None:
    directions = np.array([[1.0, 0.0], [0.0, -1.0], [np.sqrt(0.5), np.sqrt(0.5)]])
    distance, edge = ray_polygon_intersection(directions, SQUARE)
    np.testing.assert_allclose(distance, [2.0, 2.0, 2.0 * np.sqrt(2.0)])
    assert edge[0] == 1 and edge[1] == 0
    far, none = ray_polygon_intersection(np.array([[1.0, 0.0]]), SQUARE, origin=(5.0, 0.0))
    assert np.isinf(far[0]) and none[0] == -1


def test_visibility_polygon_rays_follow_the_columns() -> None:
    # 4 columns: u = −3π/4, −π/4, π/4, 3π/4 look along (sin u, cos u), i.e. at the 4 corners.
    np.testing.assert_allclose(visibility_polygon(SQUARE, n_rays=4), [[-2, -2], [-2, 2], [2, 2], [2, -2]], atol=1e-12)
    # From (1, 0) the column u = π/2 (+x) meets the wall x = 2 one unit away.
    corridor = visibility_polygon(SQUARE, origin=(1.0, 0.0), n_rays=4096)
    assert corridor[:, 0].max() == pytest.approx(2.0) and corridor[:, 0].min() == pytest.approx(-2.0)
    with pytest.raises(ValueError, match="not inside"):
        visibility_polygon(SQUARE, origin=(5.0, 0.0))


def test_boundary_rows_and_labels_of_a_square_room() -> None:
    # Centre column looks along +y at the wall y = 2: floor at atan2(1.6, 2), ceiling at atan2(-1.2, 2).
    ceiling_rows, floor_rows = boundary_rows(SQUARE, 2.8, H, W)
    centre = W // 2
    r = column_wall_distances(SQUARE, W)[centre]
    assert r == pytest.approx(2.0 / np.cos(equirect.col_to_u(centre, W)))
    assert floor_rows[centre] == pytest.approx(equirect.v_to_row(np.arctan2(1.6, r), H))
    assert ceiling_rows[centre] == pytest.approx(equirect.v_to_row(np.arctan2(-1.2, r), H))
    labels = surface_labels(SQUARE, 2.8, H, W)
    assert labels[0, centre] == CEILING and labels[H // 2, centre] == WALL and labels[H - 1, centre] == FLOOR


def test_exterior_mask_matches_floor_projection() -> None:
    mask = exterior_mask(SQUARE, 2.8, H, W)
    # Nadir and zenith pixels project next to the camera: inside. The horizon rows project far away: outside.
    assert not mask[H - 1].any() and not mask[0].any()
    assert mask[H // 2].all() and mask[H // 2 - 1].all()
