"""The torch renderer: parity with the NumPy engine, known geometry, and gradients."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from seg2reg.model import render
from seg2reg.service.core.errors import InvalidDensityError, InvalidParameterError
from seg2reg.service.core.geometry import layout_maps, raymarch

pytestmark = pytest.mark.torch

ROOM = np.array([[-2.0, -3.0], [3.0, -3.0], [3.0, 2.5], [-2.0, 2.5]])


def _random_logits(batch: int, height: int, seed: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return torch.randn(batch, height, 2 * height, generator=generator, dtype=torch.float64) * 3.0 - 1.0


def test_sample_distances_and_directions_match_the_numpy_engine() -> None:
    for plane_z in (render.FLOOR_Z, render.CEILING_Z):
        np.testing.assert_array_equal(
            render.primary_sample_distances(16, plane_z).numpy(), raymarch.primary_sample_distances(16, plane_z)
        )
    np.testing.assert_array_equal(
        render.uniform_sample_distances(8, 4.0).numpy(), raymarch.uniform_sample_distances(8, 4.0)
    )
    np.testing.assert_array_equal(render.ray_directions(12, dtype=torch.float64).numpy(), raymarch.ray_directions(12))
    x = torch.linspace(-40.0, 40.0, 101, dtype=torch.float64)
    np.testing.assert_allclose(render.softplus(x).numpy(), raymarch.softplus(x.numpy()), rtol=0, atol=3e-9)


def test_primary_depths_match_the_numpy_engine_in_float64() -> None:
    logits = _random_logits(2, 32, seed=0)
    floor, ceiling = render.render_floor_primary(logits), render.render_ceiling_primary(logits)
    for b in range(2):
        np.testing.assert_allclose(
            floor.depth[b].numpy(), raymarch.render_floor_primary(logits[b].numpy()), atol=1e-5, rtol=0
        )
        np.testing.assert_allclose(
            ceiling.depth[b].numpy(), raymarch.render_ceiling_primary(logits[b].numpy()), atol=1e-5, rtol=0
        )
        expected_height = raymarch.layout_height_from_depths(
            raymarch.render_floor_primary(logits[b].numpy()), raymarch.render_ceiling_primary(logits[b].numpy())
        )
        height = render.layout_height_from_depths(floor.depth, ceiling.depth)[b]
        assert float(height) == pytest.approx(expected_height, abs=1e-5)


@pytest.mark.parametrize("plane_z", [render.FLOOR_Z, render.CEILING_Z])
def test_secondary_depths_match_the_numpy_engine_in_float64(plane_z: float) -> None:
    logits = _random_logits(2, 32, seed=1)
    origins = torch.tensor([[[0.0, 0.0], [0.7, -1.2]], [[-2.5, 0.3], [1.0, 1.0]]], dtype=torch.float64)
    directions = render.ray_directions(24, dtype=torch.float64)
    rays = render.render_rays(logits, origins, directions, n_samples=200, far=6.0, plane_z=plane_z)
    for b in range(2):
        expected = raymarch.render_rays(
            logits[b].numpy(), origins[b].numpy(), directions.numpy(), 200, 6.0, plane_z, stop_transmittance=0.0
        )
        np.testing.assert_allclose(rays.depth[b].numpy(), expected, atol=1e-5, rtol=0)


def test_oracle_map_renders_the_room() -> None:
    """The ±12 logit map of a known room renders its wall distances within the sampling step."""
    height, width = 128, 256
    logits = torch.tensor(layout_maps.density_logits_from_layout(ROOM, 2.8, height, width), dtype=torch.float64)[None]
    rays = render.render_rays(
        logits,
        torch.zeros(1, 1, 2, dtype=torch.float64),
        render.ray_directions(64, dtype=torch.float64),
        n_samples=1024,
        far=16.0,
    )
    expected = np.array([_box_exit_distance(d, (0.0, 0.0)) for d in raymarch.ray_directions(64)])
    # The wall is blurred over one pixel: one row of the 128-row map spans dr = (r² + z²)/z · π/H.
    one_pixel = (expected**2 + 1.6**2) / 1.6 * math.pi / height
    assert np.all(np.abs(rays.depth[0, 0].numpy() - expected) < one_pixel)
    floor = render.render_floor_primary(logits)
    ceiling = render.render_ceiling_primary(logits)
    assert float(render.layout_height_from_depths(floor.depth, ceiling.depth)[0]) == pytest.approx(2.8, abs=0.05)


def _box_exit_distance(direction: np.ndarray, origin: tuple[float, float]) -> float:
    """Distance from ``origin`` to the axis-aligned ``ROOM`` box along ``direction`` (slab method)."""
    low, high = ROOM.min(axis=0), ROOM.max(axis=0)
    with np.errstate(divide="ignore"):
        exits = np.where(direction > 0, (high - origin) / direction, (low - origin) / direction)
    return float(np.min(exits[np.isfinite(exits)]))


def test_weights_sum_to_one_and_render_the_depth() -> None:
    logits = _random_logits(1, 16, seed=2)
    rays = render.render_rays(
        logits,
        torch.tensor([[[0.3, 0.2]]], dtype=torch.float64),
        render.ray_directions(8, dtype=torch.float64),
        n_samples=64,
        far=5.0,
    )
    total = rays.weights.sum(-1) + rays.remainder
    np.testing.assert_allclose(total.numpy(), 1.0, atol=1e-12)
    expected_depth = (rays.weights * rays.distances).sum(-1) + rays.remainder * rays.distances[-1]
    np.testing.assert_allclose(rays.depth.numpy(), expected_depth.numpy(), atol=1e-12)
    np.testing.assert_allclose(rays.log_weights.exp()[..., :-1].numpy(), rays.weights.numpy(), atol=1e-12)


def test_uniform_pixel_density_gives_the_sigmoid_opacity() -> None:
    """A constant logit c gives every primary sample α = sigmoid(c) (paper: relation to segmentation)."""
    logits = torch.full((1, 8, 16), 0.4, dtype=torch.float64)
    rays = render.render_floor_primary(logits)
    alpha = 1.0 - torch.exp(-rays.optical_depth)
    np.testing.assert_allclose(alpha.numpy(), 1.0 / (1.0 + math.exp(-0.4)), atol=1e-12)


def test_segment_angles_sum_to_the_angle_of_the_last_sample() -> None:
    """Σ Δ_k over a ray from o equals the angle at the camera between (o, z) and (o + t_K d, z)."""
    logits = torch.zeros(1, 16, 32, dtype=torch.float64)
    origin, direction = np.array([0.4, -0.9]), raymarch.ray_directions(7)[3]
    rays = render.render_rays(logits, torch.tensor(origin)[None, None], torch.tensor(direction)[None], 50, 3.0)
    a, b = np.append(origin, 1.6), np.append(origin + 3.0 * direction, 1.6)
    angle = math.acos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))
    sigma = math.log(2.0)
    assert float(rays.optical_depth.sum()) == pytest.approx(sigma * angle * 16 / math.pi, rel=1e-10)


def test_ray_sets_and_prefixes_match_the_camera_grid() -> None:
    """``render_ray_set`` with per-ray origins/directions and a prefix of t equals ``render_rays``."""
    logits = _random_logits(1, 16, seed=3)
    origins = torch.tensor([[[0.1, 0.1], [-0.4, 0.6]]], dtype=torch.float64)
    directions = render.ray_directions(4, dtype=torch.float64)
    full = render.render_rays(logits, origins, directions, 40, 4.0)
    t = render.uniform_sample_distances(40, 4.0)[:10]
    pick = torch.tensor([5, 0, 3])  # ray index = camera · 4 + direction
    rays = render.render_ray_set(logits[0], origins[0][pick // 4], directions[pick % 4], t)
    assert rays.optical_depth.shape == (3, 10)
    expected = full.weights.reshape(8, 40)[pick, :10]
    np.testing.assert_allclose(rays.weights.numpy(), expected.numpy(), atol=1e-14)


def test_renderer_gradients_pass_gradcheck() -> None:
    logits = _random_logits(1, 8, seed=4).requires_grad_(True)
    origins = torch.tensor([[[0.2, -0.3]]], dtype=torch.float64)
    directions = render.ray_directions(3, dtype=torch.float64)

    def rendered(x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        secondary = render.render_rays(x, origins, directions, n_samples=12, far=3.0)
        return (
            render.render_floor_primary(x).depth,
            render.render_ceiling_primary(x).depth,
            secondary.depth,
            secondary.log_weights,
        )

    assert torch.autograd.gradcheck(rendered, (logits,), eps=1e-6, atol=1e-6)


def test_float32_matches_float64() -> None:
    logits = _random_logits(1, 32, seed=5)
    origins = torch.tensor([[[0.5, 0.5]]], dtype=torch.float64)
    directions = render.ray_directions(16, dtype=torch.float64)
    exact = render.render_rays(logits, origins, directions, 256, 8.0).depth
    fast = render.render_rays(logits.float(), origins.float(), directions.float(), 256, 8.0).depth
    np.testing.assert_allclose(fast.numpy(), exact.numpy(), atol=1e-3)


def test_bad_inputs_raise_typed_errors() -> None:
    with pytest.raises(InvalidDensityError):
        render.render_floor_primary(torch.zeros(1, 8, 15))
    with pytest.raises(InvalidDensityError):
        render.render_floor_primary(torch.zeros(8, 16))
    with pytest.raises(InvalidParameterError):
        render.render_rays(torch.zeros(1, 8, 16), torch.zeros(2, 1, 2), render.ray_directions(4))
    with pytest.raises(InvalidParameterError):
        render.uniform_sample_distances(0, 1.0)
