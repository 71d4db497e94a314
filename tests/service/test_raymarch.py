"""Ray marching against hand computation and known geometry (paper §3.1, eq. 2–5, 7)."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.errors import InvalidDensityError, InvalidParameterError
from seg2reg.service.core.geometry import equirect, layout_maps, marching, raymarch
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection

BOX = np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 2.5], [-2.0, 2.5]])


def _direct_depth(rho_delta: np.ndarray, t: np.ndarray) -> float:
    """Σ T_k α_k t_k + T_{K+1} t_K written out sample by sample (the paper's form)."""
    transmittance, depth = 1.0, 0.0
    for tau, t_k in zip(rho_delta, t):
        alpha = 1.0 - np.exp(-tau)
        depth += transmittance * alpha * t_k
        transmittance *= 1.0 - alpha
    return depth + transmittance * t[-1]


def _sphere_angles(origin: np.ndarray, direction: np.ndarray, t: np.ndarray, plane_z: float) -> np.ndarray:
    """Angles between consecutive 3D sample points (from t = 0) by atan2(|a×b|, a·b)."""
    ts = np.concatenate([[0.0], t])
    points = np.column_stack([origin + ts[:, None] * direction, np.full(len(ts), plane_z)])
    a, b = points[:-1], points[1:]
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def test_softplus_matches_definition_and_keeps_dtype() -> None:
    x = np.array([-30.0, -2.0, 0.0, 1.5, 30.0, 800.0])
    np.testing.assert_allclose(raymarch.softplus(x)[:-1], np.log1p(np.exp(x[:-1])), rtol=1e-12)
    assert raymarch.softplus(x)[-1] == 800.0
    assert raymarch.softplus(x.astype(np.float32)).dtype == np.float32
    assert float(raymarch.softplus(0.0)) == pytest.approx(np.log(2.0))


def test_ray_directions_are_image_columns() -> None:
    n = 8
    expected_u = (np.arange(n) + 0.5) / n * 2 * np.pi - np.pi
    np.testing.assert_allclose(raymarch.ray_directions(n), np.column_stack([np.sin(expected_u), np.cos(expected_u)]))


def test_primary_sample_distances_floor_and_ceiling_by_hand() -> None:
    height = 8  # row i has v = ((i + 0.5)/8 − 0.5)·π; floor rows 7..4, ceiling rows 0..3
    floor_v = (np.array([7, 6, 5, 4]) + 0.5) / 8 * np.pi - np.pi / 2
    np.testing.assert_allclose(raymarch.primary_sample_distances(height, 1.6), 1.6 * np.tan(np.pi / 2 - floor_v))
    ceiling_v = np.pi / 2 - (np.arange(4) + 0.5) / 8 * np.pi  # |v| of rows 0..3
    np.testing.assert_allclose(raymarch.primary_sample_distances(height, -1.0), 1.0 / np.tan(ceiling_v))


def test_uniform_sample_distances() -> None:
    np.testing.assert_allclose(raymarch.uniform_sample_distances(4, 16.0), [4.0, 8.0, 12.0, 16.0])


@pytest.mark.parametrize("logit", [-4.0, 0.0, 0.7])
def test_constant_logit_primary_depth_matches_closed_form(logit: float) -> None:
    height = 32
    logits = np.full((height, 2 * height), logit)
    t = raymarch.primary_sample_distances(height, 1.6)
    rho = np.log1p(np.exp(logit))
    transmittance = np.exp(-rho * np.arange(len(t)))  # T_k = e^{−(k−1)ρ}, Δ = 1 pixel
    closed_form = np.sum(transmittance * (1 - np.exp(-rho)) * t) + np.exp(-rho * len(t)) * t[-1]
    np.testing.assert_allclose(raymarch.render_floor_primary(logits), closed_form, rtol=1e-12)
    assert closed_form == pytest.approx(_direct_depth(np.full(len(t), rho), t), rel=1e-12)


def test_single_opaque_sample_gives_that_distance() -> None:
    height, k = 64, 9
    logits = np.full((height, 2 * height), -60.0)
    logits[height - 1 - k] = 60.0  # floor sample k (0-based, nearest first)
    logits[k] = 60.0  # ceiling sample k
    np.testing.assert_allclose(raymarch.render_floor_primary(logits), raymarch.primary_sample_distances(height, 1.6)[k])
    np.testing.assert_allclose(
        raymarch.render_ceiling_primary(logits), raymarch.primary_sample_distances(height, -1.0)[k]
    )


def test_transparent_map_puts_remainder_at_last_sample() -> None:
    height = 32
    logits = np.full((height, 2 * height), -80.0)
    depth, residual = raymarch.render_primary(logits, 1.6)
    np.testing.assert_allclose(depth, raymarch.primary_sample_distances(height, 1.6)[-1])
    np.testing.assert_allclose(residual, 1.0)
    rays = raymarch.render_rays(logits, [[0.3, -0.2]], raymarch.ray_directions(5), n_samples=40, far=6.0)
    np.testing.assert_allclose(rays, 6.0)


def test_the_depth_given_a_wall_leaves_out_the_weight_past_the_horizon_row() -> None:
    """A column whose wall stops 98 % of the ray renders 0.98 t_k + 0.02 t_K (t_K: 260 units at the
    horizon row); given a wall its depth is t_k. A transparent column met no wall."""
    height, k = 64, 9
    logits = np.full((height, 2 * height), -60.0)
    logits[height - 1 - k, :3] = np.log(0.98 / 0.02)  # floor sample k: α = 0.98
    logits[height - 1 - k, 3:] = 60.0
    logits[height // 2 :, 5] = -60.0  # column 5: nothing on the floor
    t = raymarch.primary_sample_distances(height, 1.6)
    rendered, residual = raymarch.render_primary(logits, 1.6)
    np.testing.assert_allclose(rendered[:3], 0.98 * t[k] + 0.02 * t[-1])
    np.testing.assert_allclose(residual[:3], 0.02)
    depth, open_column = raymarch.primary_wall_depths(logits, 1.6)
    np.testing.assert_allclose(np.delete(depth, 5), t[k], rtol=1e-12)
    assert depth.dtype == np.float64 and depth[5] == pytest.approx(t[-1])
    assert np.flatnonzero(open_column).tolist() == [5]


def test_render_rays_constant_logit_matches_explicit_sphere_geometry() -> None:
    height, logit, n_samples, far = 64, -3.0, 48, 5.0
    logits = np.full((height, 2 * height), logit)
    origin, direction = np.array([0.7, -0.4]), np.array([0.6, 0.8])
    t = raymarch.uniform_sample_distances(n_samples, far)
    rho_delta = np.log1p(np.exp(logit)) * _sphere_angles(origin, direction, t, 1.6) * height / np.pi
    depth = raymarch.render_rays(logits, [origin], [direction], n_samples, far, stop_transmittance=0.0)
    assert depth[0, 0] == pytest.approx(_direct_depth(rho_delta, t), rel=1e-10)


def test_ceiling_plane_rays_read_the_upper_half() -> None:
    height = 32
    logits = np.full((height, 2 * height), -60.0)
    logits[: height // 2] = 60.0  # opaque ceiling, transparent floor
    t_first = 8.0 / 64
    ceiling = raymarch.render_rays(logits, [[0.0, 0.0]], raymarch.ray_directions(4), 64, 8.0, plane_z=-1.0)
    floor = raymarch.render_rays(logits, [[0.0, 0.0]], raymarch.ray_directions(4), 64, 8.0, plane_z=1.6)
    np.testing.assert_allclose(ceiling, t_first)
    np.testing.assert_allclose(floor, 8.0)


def test_bilinear_lookup_is_exact_on_a_linear_map() -> None:
    height, width = 16, 32
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    logits = 0.3 * rows + 0.05 * cols
    lookup = marching.PlaneLookup(logits, 1.6)
    v = np.array([0.2, 0.7, 1.1])  # floor rows strictly inside the lower half
    u = np.array([-2.0, 0.1, 2.5])  # columns away from the wrap seam
    expected = 0.3 * equirect.v_to_row(v, height) + 0.05 * equirect.u_to_col(u, width)
    np.testing.assert_allclose(lookup(u, v), expected, rtol=1e-12)
    np.testing.assert_allclose(lookup(u.astype(np.float32), v.astype(np.float32)), expected, rtol=1e-5)


def test_primary_depths_follow_the_walls_of_a_box() -> None:
    height = 256
    logits = layout_maps.density_logits_from_layout(BOX, 2.8, height, 2 * height)
    truth = layout_maps.column_wall_distances(BOX, 2 * height)
    depth = raymarch.render_floor_primary(logits)
    assert np.median(np.abs(depth - truth) / truth) < 0.02
    assert np.max(np.abs(depth - truth) / truth) < 0.06


def test_secondary_rays_follow_the_walls_and_dtypes_agree() -> None:
    height = 256
    logits = layout_maps.density_logits_from_layout(BOX, 2.8, height, 2 * height)
    origins = np.array([[0.0, 0.0], [1.5, 1.0], [-1.0, -0.8]])
    directions = raymarch.ray_directions(64)
    depth32 = raymarch.render_rays(logits, origins, directions)
    depth64 = raymarch.render_rays(logits.astype(np.float64), origins, directions)
    assert depth32.dtype == np.float32 and depth64.dtype == np.float64
    np.testing.assert_allclose(depth32, depth64, atol=2e-3)
    for origin, depth in zip(origins, depth64):
        truth, _ = ray_polygon_intersection(directions, BOX, origin)
        assert np.median(np.abs(depth - truth)) < 0.03
        assert np.max(np.abs(depth - truth)) < 0.15


def test_early_termination_changes_depth_by_less_than_eps_far() -> None:
    height = 128
    logits = layout_maps.density_logits_from_layout(BOX, 2.8, height, 2 * height).astype(np.float64)
    logits = np.clip(logits, -3.0, 3.0)  # a soft map, so rays fade out slowly
    origins, directions = np.array([[0.4, 0.3]]), raymarch.ray_directions(32)
    exact = raymarch.render_rays(logits, origins, directions, stop_transmittance=0.0)
    early = raymarch.render_rays(logits, origins, directions, stop_transmittance=1e-3, chunk_samples=16)
    assert np.max(np.abs(exact - early)) <= 1e-3 * 16.0
    assert not np.array_equal(exact, early)


def test_the_extrapolated_tail_of_a_stopped_ray_is_close_to_the_full_march() -> None:
    # Behind the walls of this soft map the density stays level: stopping at ε = 10⁻² and
    # extrapolating the rest at the last sample's density leaves 2.5·10⁻⁵ of the ε·far = 0.16
    # bound; leaving the rest uncounted left 6.4·10⁻⁴.
    height = 128
    logits = layout_maps.density_logits_from_layout(BOX, 2.8, height, 2 * height).astype(np.float64)
    logits = np.clip(logits, -3.0, 3.0)
    origins, directions = np.array([[0.4, 0.3]]), raymarch.ray_directions(32)
    exact = raymarch.render_rays(logits, origins, directions, stop_transmittance=0.0)
    early = raymarch.render_rays(logits, origins, directions, stop_transmittance=1e-2, chunk_samples=16)
    assert np.max(np.abs(exact - early)) < 1e-4


def test_a_ray_spent_in_a_fog_gets_the_extrapolated_tail_in_the_coarse_pass() -> None:
    # Logit −2.5 everywhere: no coarse interval gains 0.02 of optical depth, so the rays are spent
    # in the coarse pass itself; its tail leaves 1.6·10⁻³ of the full march, 8·10⁻³ uncounted.
    logits = np.full((256, 512), -2.5)
    origins, directions = np.array([[0.3, -0.2]]), raymarch.ray_directions(16)
    exact = raymarch.render_rays(logits, origins, directions, 4096, 4.0, stop_transmittance=0.0)
    early = raymarch.render_rays(logits, origins, directions, 4096, 4.0, stop_transmittance=1e-2, coarse=4)
    assert np.max(np.abs(exact - early)) < 3e-3


def test_rays_stopped_past_a_thin_ring_stay_between_zero_and_far() -> None:
    # A ring of logit 2, 0.4 wide: a ray spends its transmittance in it and is stopped in the empty
    # floor beyond, where float32 running sums can make the last sample's optical depth a hair
    # below 0; that once gave the geometric tail a negative denominator and depths of −19,000.
    height = 128
    radius = np.abs(equirect.v_to_plane_distance(equirect.row_to_v(np.arange(height), height), 1.6))
    ring = (np.arange(height) >= height // 2) & (radius > 2.0) & (radius < 2.4)
    logits = np.repeat(np.where(ring, 2.0, -20.0)[:, None], 2 * height, axis=1).astype(np.float32)
    origins = np.random.default_rng(0).uniform(-0.8, 0.8, (32, 2))
    directions = raymarch.ray_directions(64)
    depth = raymarch.render_rays(logits, origins, directions, 512, 16.0, stop_transmittance=1e-2, coarse=4)
    assert np.isfinite(depth).all() and depth.min() >= 0.0 and depth.max() <= 16.0


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_coarse_march_of_a_thin_uniform_density_matches_the_sphere_geometry(dtype: type) -> None:
    """A faint fog never rises: the coarse pass alone integrates it (trapezoid over 4 samples)."""
    height, logit, n_samples, far = 64, -4.0, 256, 5.0
    origin, direction = np.array([0.7, -0.4]), np.array([0.6, 0.8])
    t = raymarch.uniform_sample_distances(n_samples, far)
    rho_delta = np.log1p(np.exp(logit)) * _sphere_angles(origin, direction, t, 1.6) * height / np.pi
    assert rho_delta.max() * 4 < marching.RISE_OPTICAL_DEPTH  # no coarse interval rises
    logits = np.full((height, 2 * height), logit, dtype=dtype)
    coarse = raymarch.render_rays(logits, [origin], [direction], n_samples, far, stop_transmittance=0.0, coarse=4)
    assert coarse[0, 0] == pytest.approx(_direct_depth(rho_delta, t), rel=1e-4)


def test_coarse_march_finds_the_walls_of_a_box_as_the_fine_march_does() -> None:
    """Every ray of a convex room ends on its wall: coarse and fine depths agree to a fraction of
    a sample step, with ~1/3 of the fine march's samples."""
    height, n_samples, far = 256, 512, 16.0
    logits = layout_maps.density_logits_from_layout(BOX, 2.8, height, 2 * height)
    origins = np.array([[0.0, 0.0], [1.5, 1.0], [-1.0, -0.8], [2.5, 2.0]])
    directions = raymarch.ray_directions(256)
    fine = raymarch.render_rays(logits, origins, directions, n_samples, far)
    coarse = raymarch.render_rays(logits, origins, directions, n_samples, far, coarse=4)
    error_in_steps = np.abs(coarse - fine) / (far / n_samples)
    assert np.percentile(error_in_steps, 99) < 0.05
    assert error_in_steps.max() < 0.5


def test_coarse_march_starts_one_interval_early_where_a_sample_falls_in_a_dip() -> None:
    """A wall whose first dense sample is followed by transparent ones (a dip of the map at its
    edge) stops the ray at that first sample, though the coarse sample after it sees nothing and
    the coarse pass sees the rise one interval later."""
    height, n_samples, far = 512, 64, 8.0
    t = raymarch.uniform_sample_distances(n_samples, far)
    rows = equirect.v_to_row(np.arctan2(1.6, t), height)  # fractional floor rows, farther = higher up
    first, dip, coarse_in_dip, wall = 21, 22, 23, 24  # 0-based; coarse samples are 3, 7, …, 23, 27
    assert np.ceil(rows[dip]) < np.floor(rows[first]) and np.floor(rows[coarse_in_dip]) > np.ceil(rows[wall])
    logits = np.full((height, 2 * height), -60.0)
    logits[int(np.floor(rows[first])) : int(np.ceil(rows[first])) + 1] = 60.0
    logits[height // 2 : int(np.ceil(rows[wall])) + 1] = 60.0
    origin, direction = np.array([0.0, 0.0]), np.array([0.0, 1.0])
    fine = raymarch.render_rays(logits, [origin], [direction], n_samples, far)
    coarse = raymarch.render_rays(logits, [origin], [direction], n_samples, far, coarse=4)
    assert fine[0, 0] == pytest.approx(t[first], abs=1e-9)
    assert coarse[0, 0] == pytest.approx(fine[0, 0], abs=1e-9)


def test_height_formula_recovers_a_known_ceiling() -> None:
    layout_height = 2.9  # the true ceiling is z = 1.6 − 2.9 = −1.3
    floor = np.array([1.0, 2.5, 3.2, 1.7])
    ceiling_on_minus_one = floor / (layout_height - 1.6)  # the same walls seen on z = −1
    assert raymarch.layout_height_from_depths(floor, ceiling_on_minus_one) == pytest.approx(layout_height)


def test_median_scale_ignores_the_rays_where_furniture_hides_the_floor_line() -> None:
    layout_height = 2.9  # ceiling 1.3 above the camera
    walls = np.array([1.0, 2.5, 3.2, 1.7, 2.0, 2.2, 1.4, 3.0])
    ceiling_on_minus_one = walls / 1.3
    floor = walls.copy()
    floor[[1, 4, 6]] *= 0.5  # three of eight rays stop at furniture halfway to the wall
    # Sorted ratios: three 0.65, five 1.3 — the median is exactly 1.3.
    scale = raymarch.median_ceiling_scale(floor, ceiling_on_minus_one)
    assert scale == pytest.approx(1.3, rel=1e-12)
    assert raymarch.height_from_ceiling_scale(scale) == pytest.approx(layout_height, rel=1e-12)
    # Eq. 7's least squares, by hand: 1.6 + Σ p c / Σ c² is pulled down by the short rays.
    least_squares = 1.6 + float(
        np.dot(floor, ceiling_on_minus_one) / np.dot(ceiling_on_minus_one, ceiling_on_minus_one)
    )
    assert raymarch.layout_height_from_depths(floor, ceiling_on_minus_one) == pytest.approx(least_squares, rel=1e-12)
    assert least_squares < layout_height - 0.15


def test_height_from_rendered_box() -> None:
    height = 256
    logits = layout_maps.density_logits_from_layout(BOX, 2.8, height, 2 * height)
    floor, ceiling = raymarch.render_floor_primary(logits), raymarch.render_ceiling_primary(logits)
    h = raymarch.layout_height_from_depths(floor, ceiling)
    assert h == pytest.approx(2.8, rel=0.01)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_samples": 0},
        {"far": 0.0},
        {"plane_z": 0.0},
        {"stop_transmittance": -1.0},
        {"chunk_samples": 0},
        {"coarse": 0},
    ],
)
def test_render_rays_rejects_bad_arguments(kwargs: dict) -> None:
    with pytest.raises(InvalidParameterError):
        raymarch.render_rays(np.zeros((16, 32)), [[0.0, 0.0]], [[1.0, 0.0]], **kwargs)


def test_render_rays_rejects_a_non_map() -> None:
    with pytest.raises(InvalidDensityError):
        raymarch.render_rays(np.zeros(32), [[0.0, 0.0]], [[1.0, 0.0]])
