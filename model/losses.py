"""The Seg2Reg training objective (paper §3.1 "Training objective", supplementary E).

    L = w1 · L_pri + w2 · L_2nd + w3 · L_seg        (defaults 1.0 / 0.1 / 1.0)

L_pri and L_2nd are cross-entropies between a compact ground-truth weight distribution w*
and the rendered weights (T_k α_k for k ≤ K, T_{K+1} for the extra bin) of every primary and
secondary ray; L_seg is the binary cross-entropy of the density logits against the exterior
mask. Ground-truth depths, cameras and masks come from the data pipeline (``LayoutTargets``);
this module only renders and compares.

Ground-truth depths of the primary rays
    A floor column's target is the horizontal distance r* to the first wall it sees. The
    ceiling is rendered on the temporary plane z = −1, while the true ceiling is the plane
    z_c = 1.6 − h (h the layout height; the camera is h − 1.6 below it). The column's ray
    that meets the true ceiling at distance r* meets the plane z = −1 at distance
    r* · |−1| / (h − 1.6), which is the ceiling target. Eq. 7 then recovers h exactly:
    1.6 + (h − 1.6) = h.

Mean reductions
    L_pri is the mean cross-entropy over all primary rays (floor and ceiling columns of every
    image, so the two halves weigh equally), L_2nd the mean over all secondary rays, L_seg the
    mean over all pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Optional

import torch

from seg2reg.model import render
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL, PAPER_SECONDARY_SAMPLES
from seg2reg.service.core.options import DEFAULT_N_SECONDARY


@dataclass(frozen=True)
class CompactWeights:
    """The compact ground-truth weight distribution w* of a batch of rays (supp. eq. 15).

    w* has at most two non-zero bins, ``lower`` and ``lower + 1`` (0-based; bin K is the
    extra bin T_{K+1}), holding ``lower_weight`` and 1 − ``lower_weight``.

    Attributes:
        lower: (...) int64 in [0, K].
        lower_weight: (...) in [0, 1]; exactly 1 when ``lower`` is K (extra bin).
    """

    lower: torch.Tensor
    lower_weight: torch.Tensor

    def dense(self, n_samples: int) -> torch.Tensor:
        """(..., K+1) the full distribution: K sample bins then the extra bin."""
        out = torch.zeros(*self.lower.shape, n_samples + 2, dtype=self.lower_weight.dtype, device=self.lower.device)
        out.scatter_(-1, self.lower[..., None], self.lower_weight[..., None])
        out.scatter_add_(-1, self.lower[..., None] + 1, 1.0 - self.lower_weight[..., None])
        return out[..., : n_samples + 1]


def compact_weights(distances: torch.Tensor, depth: torch.Tensor) -> CompactWeights:
    """w* for ground-truth depths d* on rays sampled at t_1 < … < t_K.

    For t_k ≤ d* < t_{k+1}: w_k = (t_{k+1} − d*)/(t_{k+1} − t_k), w_{k+1} = 1 − w_k.
    For d* ≥ t_K (also d* = inf, a ray that never meets the layout): all weight on the extra
    bin K+1 — at d* = t_K exactly both choices render t_K. For d* < t_1, which no weight
    distribution can render (rendered depths lie in [t_1, t_K]), all weight goes to t_1, the
    nearest renderable depth.

    Args:
        distances: (K,) increasing sample distances.
        depth: (...) ground-truth depths, same units.

    Returns:
        ``CompactWeights`` shaped like ``depth``, so Σ w*_k t_k = clamp(d*, t_1, ·) below t_K.
    """
    n = distances.shape[0]
    depth = depth.to(distances.dtype)
    if torch.isnan(depth).any():
        raise InvalidParameterError("ground-truth depths contain NaN")
    lower = torch.searchsorted(distances, depth.contiguous(), right=True) - 1  # last k with t_k ≤ d*
    inside = (lower >= 0) & (lower < n - 1)
    k = lower.clamp(0, n - 2)
    t_low, t_high = distances[k], distances[k + 1]
    weight = torch.where(inside, (t_high - depth) / (t_high - t_low), torch.ones_like(depth))
    lower = torch.where(lower >= n - 1, torch.full_like(lower, n), lower.clamp_min(0))
    return CompactWeights(lower, weight)


def ray_cross_entropy(rays: render.RenderedRays, target: CompactWeights) -> torch.Tensor:
    """Per-ray −Σ w*_k log(T_k α_k) − w*_{K+1} log T_{K+1}.

    Only the two bins of w* are evaluated, in log space (log T_k = −Σ_{j<k} τ_j,
    log α_k = log(1 − e^{−τ_k})), so no weight is ever exponentiated and then logged.

    Returns:
        (...) cross-entropy per ray, shaped like ``target.lower``.
    """
    tau = rays.optical_depth
    n = tau.shape[-1]
    cumulative = torch.cumsum(tau, dim=-1)
    lower = target.lower[..., None]
    bins = torch.cat([lower, (lower + 1).clamp_max(n)], dim=-1)  # (..., 2), in [0, K]
    preceding = torch.gather(cumulative, -1, (bins - 1).clamp_min(0)) * (bins > 0)
    tiny = torch.finfo(tau.dtype).tiny
    tau_at = torch.gather(tau, -1, bins.clamp_max(n - 1)).clamp_min(tiny)
    log_alpha = torch.where(bins < n, torch.log(-torch.expm1(-tau_at)), torch.zeros_like(tau_at))
    log_weight = log_alpha - preceding
    target_weights = torch.stack([target.lower_weight, 1.0 - target.lower_weight], dim=-1).to(tau.dtype)
    return -(target_weights * log_weight).sum(dim=-1)


@dataclass(frozen=True)
class LossWeights:
    """The weights of the loss terms, the ``loss`` section of a training config; each decoder
    (``model.decoder``) reads its own.

    Attributes:
        primary, secondary, segmentation: Seg2Reg's w1, w2, w3 (supplementary E).
        boundary: HorizonNet's L1 of the boundary latitudes (``model.decoders.horizonnet``).
        corner: HorizonNet's BCE of the corner map.
        layout_depth: LED²-Net's L1 of the rendered layout depth (``model.decoders.led2``).
    """

    primary: float = 1.0
    secondary: float = 0.1
    segmentation: float = 1.0
    boundary: float = 1.0
    corner: float = 1.0
    layout_depth: float = 1.0


@dataclass(frozen=True)
class RenderingSettings:
    """How the secondary rays of L_2nd are drawn and sampled (supplementary E); the ``rendering``
    section of a training config. The defaults are the paper's, named once in the runtime
    (``seg2reg.service.core.options``, ``FAR_CANONICAL``).

    Attributes:
        n_secondary: cameras sampled inside the ground-truth floor polygon per image.
        secondary_rays: rays per secondary camera; None: the image width W (a W-gon, eq. 6).
        n_samples: K samples per secondary ray.
        far: t_K, canonical units (the camera is 1.6 above the floor).
        ray_groups: rays of an image are rendered in this many groups of similar length
            (a speed setting only; the loss does not depend on it).
    """

    n_secondary: int = DEFAULT_N_SECONDARY
    secondary_rays: Optional[int] = None
    n_samples: int = PAPER_SECONDARY_SAMPLES
    far: float = FAR_CANONICAL
    ray_groups: int = 8


@dataclass(frozen=True)
class LayoutTargets:
    """Ground truth of a batch, prepared by the data pipeline (``seg2reg.model.training.data``).

    Attributes:
        exterior_mask: (B, H, W) float 1 outside / 0 inside (``layout_maps.exterior_mask``).
        floor_depth: (B, W) floor distance of the first wall per column, canonical units.
        ceiling_depth: (B, W) the same on the temporary ceiling plane z = −1.
        camera_origins: (B, N, 2) secondary cameras inside the ground-truth floor polygon.
        secondary_depth: (B, N, M) distance from each camera to the polygon along
            ``render.ray_directions(M)`` (inf where a ray misses it).
        layout_height: (B,) floor-to-ceiling height, canonical units (the baselines' targets).
        corner_map: (B, W) HorizonNet's corner target (``geometry.boundary.corner_probability_map``),
            None unless the decoder needs it.
    """

    exterior_mask: torch.Tensor
    floor_depth: torch.Tensor
    ceiling_depth: torch.Tensor
    camera_origins: torch.Tensor
    secondary_depth: torch.Tensor
    layout_height: Optional[torch.Tensor] = None
    corner_map: Optional[torch.Tensor] = None

    def to(self, device: torch.device | str) -> "LayoutTargets":
        """The same targets on ``device``."""
        moved = {name: getattr(self, name) for name in self.__dataclass_fields__}
        return LayoutTargets(**{name: None if value is None else value.to(device) for name, value in moved.items()})


@dataclass(frozen=True)
class DecoderLosses:
    """What every decoder's loss returns: the weighted ``total``, then, as a subclass's fields,
    its terms (scalar tensors)."""

    total: torch.Tensor

    def as_floats(self) -> dict[str, float]:
        """Detached Python floats in field order, keyed ``loss`` (the total) and ``loss_<field>``
        (e.g. ``loss_primary``): the metric names of the training log."""
        return {
            "loss" if item.name == "total" else f"loss_{item.name}": float(getattr(self, item.name).detach())
            for item in fields(self)
        }


@dataclass(frozen=True)
class Seg2RegLosses(DecoderLosses):
    """The total loss and its three terms (scalar tensors; only ``total`` is weighted)."""

    primary: torch.Tensor
    secondary: torch.Tensor
    segmentation: torch.Tensor


def primary_loss(logits: torch.Tensor, targets: LayoutTargets) -> torch.Tensor:
    """L_pri: mean cross-entropy over the floor and ceiling columns. logits: (B, H, W)."""
    floor = render.render_floor_primary(logits)
    ceiling = render.render_ceiling_primary(logits)
    floor_ce = ray_cross_entropy(floor, compact_weights(floor.distances, targets.floor_depth))
    ceiling_ce = ray_cross_entropy(ceiling, compact_weights(ceiling.distances, targets.ceiling_depth))
    return 0.5 * (floor_ce.mean() + ceiling_ce.mean())


def secondary_loss(logits: torch.Tensor, targets: LayoutTargets, settings: RenderingSettings) -> torch.Tensor:
    """L_2nd: mean cross-entropy over every ray of every secondary camera. logits: (B, H, W).

    A ray whose target lies in bins k, k+1 needs only its first k+2 samples: samples are
    ordered nearest first, so later ones cannot change those weights (a ray with the target
    in the extra bin needs all K). Each image's rays are sorted by that need and rendered in
    ``settings.ray_groups`` equal-count groups, each only as far as its longest member — the
    same loss as rendering every ray to t_K, at a fraction of the cost.
    """
    batch, n_cameras, n_rays = targets.secondary_depth.shape
    distances = render.uniform_sample_distances(
        settings.n_samples, settings.far, dtype=logits.dtype, device=logits.device
    )
    target = compact_weights(distances, targets.secondary_depth)
    needed = (target.lower + 2).clamp_max(settings.n_samples).reshape(batch, -1)
    lower, lower_weight = target.lower.reshape(batch, -1), target.lower_weight.reshape(batch, -1)
    directions = render.ray_directions(n_rays, dtype=logits.dtype, device=logits.device)
    total = logits.new_zeros(())
    for b in range(batch):
        order = torch.argsort(needed[b])
        for group in torch.chunk(order, min(settings.ray_groups, len(order))):
            length = int(needed[b, group].max())
            rays = render.render_ray_set(
                logits[b], targets.camera_origins[b, group // n_rays], directions[group % n_rays], distances[:length]
            )
            total = total + ray_cross_entropy(rays, CompactWeights(lower[b, group], lower_weight[b, group])).sum()
    return total / (batch * n_cameras * n_rays)


def segmentation_loss(logits: torch.Tensor, targets: LayoutTargets) -> torch.Tensor:
    """L_seg: binary cross-entropy of the logits against the exterior mask. logits: (B, H, W)."""
    return torch.nn.functional.binary_cross_entropy_with_logits(logits, targets.exterior_mask.to(logits.dtype))


def seg2reg_losses(
    logits: torch.Tensor,
    targets: LayoutTargets,
    weights: LossWeights = LossWeights(),
    settings: RenderingSettings = RenderingSettings(),
) -> Seg2RegLosses:
    """The total objective for a batch.

    Args:
        logits: (B, 1, H, W) or (B, H, W) density logits.
        targets: ground truth of the same batch.

    Returns:
        ``Seg2RegLosses``; a term whose weight is 0 (or L_2nd without cameras) is skipped and reported as 0.
    """
    if logits.ndim == 4:
        if logits.shape[1] != 1:
            raise InvalidParameterError(f"logits must have one channel, got {tuple(logits.shape)}")
        logits = logits[:, 0]
    zero = logits.new_zeros(())
    primary = primary_loss(logits, targets) if weights.primary else zero
    has_cameras = targets.camera_origins.shape[1] > 0
    secondary = secondary_loss(logits, targets, settings) if weights.secondary and has_cameras else zero
    segmentation = segmentation_loss(logits, targets) if weights.segmentation else zero
    total = weights.primary * primary + weights.secondary * secondary + weights.segmentation * segmentation
    return Seg2RegLosses(total, primary, secondary, segmentation)
