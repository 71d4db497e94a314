"""Seg2Reg losses: the compact target distribution, the cross-entropy, and the objective's minimum."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from seg2reg.data.painted import PaintedRooms
from seg2reg.model import losses, render
from seg2reg.model.network import DensityNetConfig, build_network
from seg2reg.model.training.data import LayoutTrainingSet, collate, prepare_targets
from seg2reg.service.core.geometry import layout_maps

pytestmark = [pytest.mark.torch, pytest.mark.usefixtures("one_torch_thread")]


def test_compact_weights_by_hand() -> None:
    t = torch.tensor([1.0, 2.0, 3.0, 4.0], dtype=torch.float64)
    depth = torch.tensor([2.25, 1.0, 4.5, 0.5, math.inf, 4.0], dtype=torch.float64)
    target = losses.compact_weights(t, depth)
    assert target.lower.tolist() == [1, 0, 4, 0, 4, 4]
    np.testing.assert_allclose(target.lower_weight.numpy(), [0.75, 1.0, 1.0, 1.0, 1.0, 1.0])
    dense = target.dense(4)
    np.testing.assert_allclose(dense[0].numpy(), [0.0, 0.75, 0.25, 0.0, 0.0])
    np.testing.assert_allclose(dense[2].numpy(), [0.0, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(dense.sum(-1).numpy(), 1.0)


def test_compact_weights_render_the_target_depth() -> None:
    t = render.uniform_sample_distances(64, 8.0)
    depth = torch.linspace(0.125, 7.99, 50, dtype=torch.float64)
    dense = losses.compact_weights(t, depth).dense(64)
    rendered = dense[:, :-1] @ t + dense[:, -1] * t[-1]
    np.testing.assert_allclose(rendered.numpy(), depth.numpy(), atol=1e-12)


def _rays(tau: torch.Tensor) -> render.RenderedRays:
    return render.RenderedRays(render.uniform_sample_distances(tau.shape[-1], 4.0), tau)


def test_cross_entropy_equals_the_dense_formula() -> None:
    tau = torch.rand(5, 16, dtype=torch.float64, generator=torch.Generator().manual_seed(0)) * 0.5
    rays = _rays(tau)
    target = losses.compact_weights(rays.distances, torch.tensor([0.1, 1.3, 2.0, 3.99, 9.0], dtype=torch.float64))
    probabilities = torch.cat([rays.weights, rays.remainder[:, None]], dim=-1)
    expected = -(target.dense(16) * torch.log(probabilities)).sum(-1)
    np.testing.assert_allclose(losses.ray_cross_entropy(rays, target).numpy(), expected.numpy(), rtol=1e-12)


def _exact_optical_depth(target: losses.CompactWeights, n_samples: int) -> torch.Tensor:
    """τ with T_k α_k = w*_k exactly: empty before bin k, α_k = w_k, opaque after."""
    index = torch.arange(n_samples)
    lower = target.lower[..., None]
    tau = torch.where(
        index < lower, torch.full((), 1e-30, dtype=torch.float64), torch.full((), 60.0, dtype=torch.float64)
    )
    at_lower = -torch.log1p(-target.lower_weight.clamp_max(1 - 1e-15))[..., None].expand_as(tau)
    return torch.where(index == lower, at_lower, tau)


def test_exact_density_is_the_minimum_of_the_cross_entropy() -> None:
    rays_t = render.uniform_sample_distances(32, 4.0)
    target = losses.compact_weights(rays_t, torch.tensor([0.53, 1.01, 2.3, 3.7], dtype=torch.float64))
    exact = _exact_optical_depth(target, 32)
    w = target.lower_weight
    entropy = -(w * torch.log(w) + torch.where(w < 1, (1 - w) * torch.log(1 - w), torch.zeros_like(w)))
    at_exact = losses.ray_cross_entropy(_rays(exact), target)
    np.testing.assert_allclose(at_exact.numpy(), entropy.numpy(), atol=1e-9)
    generator = torch.Generator().manual_seed(1)
    for _ in range(5):
        perturbed = exact * torch.exp(0.3 * torch.randn(exact.shape, generator=generator, dtype=torch.float64))
        assert torch.all(losses.ray_cross_entropy(_rays(perturbed), target) > at_exact)


def _oracle_logits(samples, scale: float = 1.0) -> torch.Tensor:
    return torch.stack(
        [
            torch.tensor(layout_maps.density_logits_from_layout(s.floor_polygon * scale, s.layout_height, 64, 128))
            for s in samples
        ]
    ).double()


def _batch(n_cameras: int = 6) -> tuple:
    dataset = LayoutTrainingSet(PaintedRooms(2, seed=3, height=64), 64, n_cameras, 128, seed=0)
    batch = collate([dataset[0], dataset[1]])
    fields = {f: getattr(batch.targets, f) for f in losses.LayoutTargets.__dataclass_fields__}
    targets = losses.LayoutTargets(**{f: None if v is None else v.double() for f, v in fields.items()})
    return batch, targets


def test_the_true_room_scores_lower_than_wrong_rooms() -> None:
    """The ±12 oracle map of the true layout beats the oracle maps of rooms 20 % too small or large.

    (The hard oracle is not the minimum itself: the exact density of a column puts α = w*_k on
    one pixel, see ``test_primary_loss_is_the_target_entropy_at_the_exact_column_density``.)
    """
    batch, targets = _batch()
    settings = losses.RenderingSettings(n_samples=512, far=16.0)
    truth = losses.seg2reg_losses(_oracle_logits(batch.samples), targets, settings=settings)
    for scale in (0.8, 1.2):
        worse = losses.seg2reg_losses(_oracle_logits(batch.samples, scale), targets, settings=settings)
        for term in ("primary", "secondary", "segmentation", "total"):
            assert float(getattr(worse, term)) > float(getattr(truth, term)) + 0.3, (scale, term)


def test_primary_loss_is_the_target_entropy_at_the_exact_column_density() -> None:
    batch, targets = _batch()
    height = 64
    floor_t = render.primary_sample_distances(height, render.FLOOR_Z)
    ceiling_t = render.primary_sample_distances(height, render.CEILING_Z)
    floor_target = losses.compact_weights(floor_t, targets.floor_depth)
    ceiling_target = losses.compact_weights(ceiling_t, targets.ceiling_depth)
    softplus_inverse = lambda tau: tau + torch.log(-torch.expm1(-tau))  # noqa: E731
    floor_rows = softplus_inverse(_exact_optical_depth(floor_target, height // 2)).transpose(-1, -2)
    ceiling_rows = softplus_inverse(_exact_optical_depth(ceiling_target, height // 2)).transpose(-1, -2)
    logits = torch.cat([ceiling_rows, floor_rows.flip(-2)], dim=-2)  # (B, H, W): rows 0…H/2−1, then H/2…H−1

    def entropy(target: losses.CompactWeights) -> torch.Tensor:
        w = target.lower_weight.clamp(1e-300, 1.0)
        return -(w * torch.log(w) + (1 - w) * torch.log((1 - w).clamp_min(1e-300))).mean()

    expected = 0.5 * (entropy(floor_target) + entropy(ceiling_target))
    assert float(losses.primary_loss(logits, targets)) == pytest.approx(float(expected), abs=1e-6)
    noisy = logits + 0.5 * torch.randn(logits.shape, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    for perturbed in (noisy, logits.roll(1, dims=-2), logits.roll(-1, dims=-2), 0.5 * logits):
        assert float(losses.primary_loss(perturbed, targets)) > float(expected) + 1e-3


@pytest.mark.parametrize("groups", [1, 3, 8])
def test_grouped_secondary_rendering_gives_the_full_loss(groups: int) -> None:
    batch, targets = _batch()
    logits = _oracle_logits(batch.samples) * 0.3
    settings = losses.RenderingSettings(n_samples=256, far=16.0, ray_groups=groups)
    rays = render.render_rays(
        logits, targets.camera_origins, render.ray_directions(128, dtype=torch.float64), 256, 16.0
    )
    full = losses.ray_cross_entropy(rays, losses.compact_weights(rays.distances, targets.secondary_depth)).mean()
    assert float(losses.secondary_loss(logits, targets, settings)) == pytest.approx(float(full), rel=1e-12)
    far_targets = dataclasses.replace(targets, secondary_depth=targets.secondary_depth * 20.0)  # all in the extra bin
    full_far = losses.ray_cross_entropy(rays, losses.compact_weights(rays.distances, far_targets.secondary_depth))
    assert float(losses.secondary_loss(logits, far_targets, settings)) == pytest.approx(
        float(full_far.mean()), rel=1e-12
    )


def test_ceiling_targets_recover_the_layout_height_by_eq7() -> None:
    sample = PaintedRooms(1, seed=4, height=64)[0]
    targets = prepare_targets(sample, 2, 16, np.random.default_rng(0))
    height = render.layout_height_from_depths(torch.tensor(targets.floor_depth), torch.tensor(targets.ceiling_depth))
    assert float(height) == pytest.approx(sample.layout_height, rel=1e-12)


def test_gradients_are_finite_for_every_parameter() -> None:
    torch.manual_seed(0)
    network = build_network(DensityNetConfig(backbone="resnet18", head_dim=16, input_height=64, input_width=128))
    batch, _ = _batch(n_cameras=4)
    total = losses.seg2reg_losses(
        network(network.normalize(batch.images)), batch.targets, settings=losses.RenderingSettings(n_samples=256)
    ).total
    total.backward()
    for name, parameter in network.named_parameters():
        assert parameter.grad is not None, name
        assert torch.isfinite(parameter.grad).all(), name
    assert any(float(p.grad.abs().sum()) > 0 for p in network.head.parameters())


def test_zero_weight_terms_are_skipped() -> None:
    batch, targets = _batch(n_cameras=0)
    result = losses.seg2reg_losses(_oracle_logits(batch.samples), targets, losses.LossWeights(primary=0.0))
    assert float(result.primary) == 0.0 and float(result.secondary) == 0.0
    assert float(result.total) == pytest.approx(float(result.segmentation))
