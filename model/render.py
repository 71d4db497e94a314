"""Differentiable "flattened" volume rendering in torch (paper §3.1, eq. 2–3 and 7).

These are the batched, autograd-friendly twins of the NumPy engine
``seg2reg.service.core.geometry.raymarch``: same names, same math, same conventions
(``seg2reg.service.core.geometry.equirect``). Parity with the NumPy engine is tested in float64.

Every renderer returns ``RenderedRays``: the sample distances t_k and the per-sample optical
depth τ_k = softplus(logit_k) · Δ_k. From them, with S_k = Σ_{j≤k} τ_j,

    T_k α_k = exp(−S_{k−1}) · (1 − exp(−τ_k))        (the rendering weights)
    T_{K+1} = exp(−S_K)                               (the weight left past the last sample)
    depth   = Σ_k T_k α_k t_k + T_{K+1} · t_K

which is eq. 3 with the ray's leftover transmittance placed at the last sample. Keeping τ
(not the weights) lets the losses take log-weights without ever evaluating log(0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from seg2reg.service.core.errors import InvalidDensityError, InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL, PAPER_SECONDARY_SAMPLES

FLOOR_Z = equirect.CANONICAL_CAMERA_HEIGHT
CEILING_Z = equirect.TEMPORARY_CEILING_Z


@dataclass(frozen=True)
class RenderedRays:
    """The samples of a batch of rays.

    Attributes:
        distances: (K,) sample distances t_1 < … < t_K along every ray, canonical units.
        optical_depth: (..., K) τ_k = softplus(logit_k) · Δ_k ≥ 0 (Δ in pixel-height units).
    """

    distances: torch.Tensor
    optical_depth: torch.Tensor

    @property
    def log_transmittance(self) -> torch.Tensor:
        """(..., K+1) log T_k = −S_{k−1} for k = 1…K+1 (log T_1 = 0)."""
        cumulative = torch.cumsum(self.optical_depth, dim=-1)
        return torch.cat([torch.zeros_like(cumulative[..., :1]), -cumulative], dim=-1)

    @property
    def weights(self) -> torch.Tensor:
        """(..., K) T_k α_k, the probability that the ray stops at sample k."""
        return torch.exp(self.log_transmittance[..., :-1]) * -torch.expm1(-self.optical_depth)

    @property
    def remainder(self) -> torch.Tensor:
        """(...) T_{K+1}, the probability that the ray passes every sample."""
        return torch.exp(-self.optical_depth.sum(dim=-1))

    @property
    def log_weights(self) -> torch.Tensor:
        """(..., K+1) log T_k α_k for k ≤ K and log T_{K+1} last; finite for τ > 0."""
        tiny = torch.finfo(self.optical_depth.dtype).tiny
        log_alpha = torch.log(-torch.expm1(-self.optical_depth.clamp_min(tiny)))
        log_transmittance = self.log_transmittance
        return torch.cat([log_transmittance[..., :-1] + log_alpha, log_transmittance[..., -1:]], dim=-1)

    @property
    def depth(self) -> torch.Tensor:
        """(...) rendered depth Σ T_k α_k t_k + T_{K+1} t_K, canonical units."""
        return self.weights @ self.distances + self.remainder * self.distances[-1]


def softplus(x: torch.Tensor) -> torch.Tensor:
    """Softplus log(1 + eˣ) (eq. 1), torch's fused kernel.

    It returns x itself above x = 20, where it differs from the exact max(x, 0) + log1p(e^−|x|)
    of the NumPy engine by less than 3e-9; one fused pass is several times faster on CPU.
    """
    return torch.nn.functional.softplus(x)


def ray_directions(
    n_rays: int, *, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None
) -> torch.Tensor:
    """M unit floor-plan directions evenly around the circle, at the column azimuths of a width-M image.

    Returns:
        (M, 2) (sin u, cos u) with u = ((i + 0.5)/M − 0.5) · 2π.
    """
    if n_rays < 1:
        raise InvalidParameterError(f"n_rays must be ≥ 1, got {n_rays}")
    u = equirect.col_to_u(np.arange(n_rays), n_rays)
    return torch.as_tensor(equirect.u_to_direction(u), dtype=dtype, device=device)


def primary_sample_distances(
    height: int, plane_z: float, *, dtype: torch.dtype = torch.float64, device: torch.device | str | None = None
) -> torch.Tensor:
    """Horizontal distances of a column's own pixels on the plane z = plane_z, nearest first.

    The floor (plane_z > 0) uses rows H−1…H/2, a ceiling plane (plane_z < 0) rows 0…H/2−1.

    Returns:
        (H/2,) t = |plane_z / tan v|, increasing.
    """
    rows = _primary_rows(height, plane_z)
    t = np.abs(equirect.v_to_plane_distance(equirect.row_to_v(rows, height), plane_z))
    return torch.as_tensor(t, dtype=dtype, device=device)


def render_primary(logits: torch.Tensor, plane_z: float) -> RenderedRays:
    """Render every column from the camera at the origin along its own pixels on the plane
    z = ``plane_z``: the floor half (plane_z > 0, eq. 5) or the ceiling half (plane_z < 0).

    Args:
        logits: (B, H, W) density logits, W = 2H, H even.
        plane_z: the plane's height, canonical units.

    Returns:
        ``RenderedRays`` with optical_depth (B, W, H/2); ``depth`` is (B, W).
    """
    _, height, _ = _check_logits(logits)
    rows = torch.as_tensor(_primary_rows(height, plane_z), device=logits.device)
    column_samples = logits.index_select(-2, rows).transpose(-1, -2)  # (B, W, H/2), Δ = 1
    t = primary_sample_distances(height, plane_z, dtype=logits.dtype, device=logits.device)
    return RenderedRays(t, softplus(column_samples))


def render_floor_primary(logits: torch.Tensor) -> RenderedRays:
    """``render_primary`` of the floor half, on the floor z = 1.6."""
    return render_primary(logits, FLOOR_Z)


def render_ceiling_primary(logits: torch.Tensor) -> RenderedRays:
    """``render_primary`` of the ceiling half, on the temporary plane z = −1."""
    return render_primary(logits, CEILING_Z)


def uniform_sample_distances(
    n_samples: int, far: float, *, dtype: torch.dtype = torch.float64, device: torch.device | str | None = None
) -> torch.Tensor:
    """(K,) t_k = far · k / K for k = 1…K."""
    if n_samples < 1 or not far > 0:
        raise InvalidParameterError(f"need n_samples ≥ 1 and far > 0, got {n_samples}, {far}")
    k = torch.arange(1, n_samples + 1, dtype=torch.float64, device=device)
    return (far * k / n_samples).to(dtype)


def render_rays(
    logits: torch.Tensor,
    origins: torch.Tensor,
    directions: torch.Tensor,
    n_samples: int = PAPER_SECONDARY_SAMPLES,
    far: float = FAR_CANONICAL,
    plane_z: float = FLOOR_Z,
) -> RenderedRays:
    """Render every direction from every camera of each image (``render_ray_set`` per image).

    Args:
        logits: (B, H, W) density logits, W = 2H.
        origins: (B, N, 2) camera floor-plan positions, canonical units.
        directions: (M, 2) floor-plan ray directions (unit length for t to be a distance).
        n_samples: K, samples per ray.
        far: t_K, canonical units.
        plane_z: the plane the map is projected on (floor 1.6, temporary ceiling −1).

    Returns:
        ``RenderedRays`` with optical_depth (B, N, M, K); ``depth`` is (B, N, M).
    """
    batch, _, _ = _check_logits(logits)
    if origins.ndim != 3 or origins.shape[0] != batch or origins.shape[2] != 2:
        raise InvalidParameterError(f"origins must be ({batch}, N, 2), got {tuple(origins.shape)}")
    if directions.ndim != 2 or directions.shape[1] != 2:
        raise InvalidParameterError(f"directions must be (M, 2), got {tuple(directions.shape)}")
    t = uniform_sample_distances(n_samples, far, dtype=logits.dtype, device=logits.device)
    n_cameras, n_rays = origins.shape[1], directions.shape[0]
    ray_origins = origins.to(logits)[:, :, None, :].expand(-1, -1, n_rays, -1).reshape(batch, -1, 2)
    ray_directions_ = directions.to(logits)[None].expand(n_cameras, -1, -1).reshape(-1, 2)
    tau = torch.stack(
        [render_ray_set(logits[b], ray_origins[b], ray_directions_, t, plane_z).optical_depth for b in range(batch)]
    )
    return RenderedRays(t, tau.reshape(batch, n_cameras, n_rays, n_samples))


def render_ray_set(
    logits: torch.Tensor,
    origins: torch.Tensor,
    directions: torch.Tensor,
    distances: torch.Tensor,
    plane_z: float = FLOOR_Z,
) -> RenderedRays:
    """Render R rays, each with its own origin and direction, through one image's density map.

    Sample k of a ray is the 3D point (o + t_k d, plane_z); its logit is the bilinear
    interpolation of the plane's half of the logit map at that point's equirectangular pixel
    (columns wrap, rows clamp to the half), softplus is applied after interpolation, and Δ_k
    is the angle (at the panorama's camera) between samples k−1 and k — sample 0 is the
    point below o itself — scaled by H/π so one pixel height has Δ = 1.

    Args:
        logits: (H, W) density logits of one image, W = 2H.
        origins: (R, 2) ray origins on the floor plan, canonical units.
        directions: (R, 2) ray directions (unit length for t to be a distance).
        distances: (K,) increasing sample distances t_k (e.g. a prefix of
            ``uniform_sample_distances``: samples are nearest first, so a prefix has the same
            weights as the full ray).
        plane_z: the plane the map is projected on.

    Returns:
        ``RenderedRays`` with optical_depth (R, K).
    """
    _check_logits(logits[None])
    height, width = logits.shape
    origins, directions, t = origins.to(logits), directions.to(logits), distances.to(logits)
    with torch.no_grad():
        points = origins[:, None, :] + t[:, None] * directions[:, None, :]  # (R, K, 2)
        rows, cols = _plane_points_to_pixels(points, plane_z, height, width)
        delta = _segment_angles(origins, directions, t, plane_z) * (height / math.pi)
    logit = _bilinear_circular(logits, rows, cols, plane_z)
    return RenderedRays(t, softplus(logit) * delta)


def layout_height_from_depths(
    floor_depths: torch.Tensor,
    ceiling_depths: torch.Tensor,
    floor_z: float = FLOOR_Z,
    ceiling_z: float = CEILING_Z,
) -> torch.Tensor:
    """Least-squares layout height (eq. 7) from primary floor and temporary-ceiling depths.

    Args:
        floor_depths: (..., W) floor depths per column.
        ceiling_depths: (..., W) depths on the plane z = ceiling_z per column.

    Returns:
        (...) h = floor_z − ceiling_z · Σ f·c / Σ c², canonical units.
    """
    if floor_depths.shape != ceiling_depths.shape:
        raise InvalidParameterError(
            f"floor and ceiling depths differ in shape: {tuple(floor_depths.shape)} vs {tuple(ceiling_depths.shape)}"
        )
    scale = (floor_depths * ceiling_depths).sum(dim=-1) / (ceiling_depths**2).sum(dim=-1)
    return floor_z - ceiling_z * scale


def boundary_latitudes(horizon_depth: torch.Tensor, layout_height: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Ceiling and floor boundary latitudes of columns; twin of ``geometry.boundary.boundary_latitudes``.

    Args:
        horizon_depth: (..., W) horizontal distance r to the wall per column, canonical units.
        layout_height: (...) floor-to-ceiling height h, canonical units.

    Returns:
        (ceiling_v, floor_v), each (..., W) radians: atan2(1.6 − h, r) and atan2(1.6, r).
    """
    floor_v = torch.atan2(torch.full_like(horizon_depth, FLOOR_Z), horizon_depth)
    ceiling_z = (FLOOR_Z - layout_height)[..., None].expand_as(horizon_depth)
    return torch.atan2(ceiling_z, horizon_depth), floor_v


def column_layout_depth(horizon_depth: torch.Tensor, layout_height: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """LED²-Net's layout depth along rays of elevations ``v`` in every column; twin of
    ``geometry.boundary.column_layout_depth``: min(r / cos v, 1.6 / sin v, (h − 1.6) / −sin v),
    the floor term where v > 0, the ceiling term where v < 0. Differentiable in r and h.

    Args:
        horizon_depth: (..., W) r > 0, canonical units.
        layout_height: (...) h > 1.6, canonical units.
        v: (R,) ray elevations, radians, none exactly 0.

    Returns:
        (..., R, W) distances from the camera, canonical units.
    """
    r = horizon_depth[..., None, :]
    above = (layout_height - FLOOR_Z)[..., None, None]
    sin_v, cos_v = torch.sin(v)[:, None], torch.cos(v)[:, None]
    inf = torch.full_like(sin_v, math.inf)
    floor = torch.where(sin_v > 0, FLOOR_Z / sin_v.abs().clamp_min(1e-12), inf)
    ceiling = torch.where(sin_v < 0, above / sin_v.abs().clamp_min(1e-12), inf)
    return torch.minimum(r / cos_v, torch.minimum(floor, ceiling))


def _check_logits(logits: torch.Tensor) -> tuple[int, int, int]:
    if logits.ndim != 3:
        raise InvalidDensityError(f"logits must be (B, H, W), got shape {tuple(logits.shape)}")
    batch, height, width = logits.shape
    if width != 2 * height or height % 2 or height < 4:
        raise InvalidDensityError(f"logits must be H×2H with H even and ≥ 4, got {height}×{width}")
    if not logits.is_floating_point():
        raise InvalidDensityError(f"logits must be floating point, got {logits.dtype}")
    return batch, height, width


def _primary_rows(height: int, plane_z: float) -> np.ndarray:
    if plane_z > 0:
        return np.arange(height - 1, height // 2 - 1, -1)
    if plane_z < 0:
        return np.arange(height // 2)
    raise InvalidParameterError("plane_z must be non-zero")


def _plane_points_to_pixels(
    points: torch.Tensor, plane_z: float, height: int, width: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Floor-plan points (..., 2) on plane z → fractional (row, col); torch twin of
    ``equirect.plane_xy_to_uv`` followed by ``v_to_row`` / ``u_to_col``."""
    x, y = points[..., 0], points[..., 1]
    u = torch.atan2(x, y)
    v = torch.atan2(torch.full_like(x, plane_z), torch.hypot(x, y))
    cols = (u / (2.0 * math.pi) + 0.5) * width - 0.5
    rows = (v / math.pi + 0.5) * height - 0.5
    return rows, cols


def _segment_angles(origins: torch.Tensor, directions: torch.Tensor, t: torch.Tensor, plane_z: float) -> torch.Tensor:
    """Angle at the camera between consecutive 3D samples (o + t_{k−1} d, z), (o + t_k d, z), t_0 = 0.

    All samples of a ray lie on one 3D line; with its foot of perpendicular from the camera at
    parameter t_f and perpendicular distance ρ, the angle to a sample is atan2((t − t_f)|d|, ρ)
    and the segment angles are differences of consecutive ones.

    Args:
        origins, directions: (R, 2).
        t: (K,).

    Returns:
        (R, K) radians.
    """
    speed_sq = (directions**2).sum(dim=-1)  # (R,)
    t_foot = -(origins * directions).sum(dim=-1) / speed_sq
    cross = origins[:, 0] * directions[:, 1] - origins[:, 1] * directions[:, 0]
    rho = torch.sqrt(cross**2 / speed_sq + plane_z**2)
    t_all = torch.cat([t.new_zeros(1), t])  # (K+1,)
    angle = torch.atan2((t_all - t_foot[:, None]) * torch.sqrt(speed_sq)[:, None], rho[:, None])
    return angle[:, 1:] - angle[:, :-1]


def _bilinear_circular(logits: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, plane_z: float) -> torch.Tensor:
    """Bilinear samples of the plane's half of (H, W) logits at fractional image (rows, cols) (R, K).

    Like the NumPy engine, only the plane's half of the map is read (floor: rows H/2…H−1,
    ceiling: rows 0…H/2−1); columns wrap and rows clamp to that half.
    """
    height, width = logits.shape
    half = height // 2
    plane = logits[half:] if plane_z > 0 else logits[:half]
    rows = rows - half if plane_z > 0 else rows
    padded = torch.cat([plane[:, -1:], plane, plane[:, :1]], dim=-1)[None, None]  # (1, 1, H/2, W+2)
    grid_x = (cols + 1.0) * (2.0 / (width + 1)) - 1.0
    grid_y = rows * (2.0 / (half - 1)) - 1.0
    grid = torch.stack([grid_x, grid_y], dim=-1)[None]  # (1, R, K, 2)
    sampled = torch.nn.functional.grid_sample(padded, grid, mode="bilinear", padding_mode="border", align_corners=True)
    return sampled[0, 0]
