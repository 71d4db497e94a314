"""Seg2Reg's "flattened" volume rendering on the floor plan (paper §3.1, eq. 2–5).

A density **logit** map (H, W), W = 2H, holds the floor plane in its lower half and the
ceiling plane in its upper half (conventions: ``equirect``). A ray from a floor-plan point
o along a unit direction d is sampled at distances t_1 < … < t_K. For each sample k::

    ρ_k = softplus(bilinear logit at the sample's image position)   (softplus AFTER interpolation)
    Δ_k = angle on the unit sphere between the 3D points of samples k−1 and k, × H/π
    α_k = 1 − exp(−ρ_k Δ_k),   T_k = Π_{j<k} (1 − α_j)

    depth = Σ_k T_k α_k t_k + T_{K+1} · t_K

The remainder T_{K+1} (the probability that the ray passes every sample) is put at the last,
farthest sample distance t_K, so a ray that meets no wall renders depth t_K. Summation by
parts turns this into the identical, cheaper form used here::

    depth = t_1 + Σ_{k=2}^{K} T_k (t_k − t_{k−1})

Scaling Δ by H/π makes one pixel of image height a segment of length 1, so the primary pass
(camera at the origin, samples = the rows of one image column) has Δ_k = 1 exactly and
α = sigmoid(logit) (paper, "relation to binary segmentation").

For a ray o + t·d on the plane z = c the sample points are 3D points (o + t·d, c) on a line
at distance q = √(c² + (o × d)²) from the camera, whose foot is at t = −o·d. The angle of a
sample seen from the camera, measured in the plane through the camera and that line, is
θ(t) = arctan((t + o·d) / q), so the spherical length of segment k is exactly
θ(t_k) − θ(t_{k−1}); the first segment starts at t_0 = 0, the point below (or above) o.

Bilinear interpolation (secondary rays) works in pixel coordinates of the plane's half of
the map: column ``u_to_col(u, W)``, row ``v_to_row(v, H)`` minus H/2 for the floor half.
Columns wrap circularly (column −0.5 lies halfway between columns W−1 and 0); rows clamp to
the half's first and last row.

Every function accepts float32 (the fast path: ``cv2.remap``, exact in OpenCV 5; OpenCV 4
quantises bilinear weights to 1/32 pixel) and float64 (an exact NumPy gather, for parity tests
against the torch twin ``seg2reg.model.render``); results keep the input's floating dtype.

Speed: secondary rays are marched in chunks of samples held as (samples, rays) arrays, and
rays whose transmittance has fallen below ε are dropped between chunks (``render_rays``).
Running sums use log₂-step vectorised passes rather than ``np.cumsum`` (slow along either
axis) or a BLAS product (which stalls when OpenBLAS threads compete for busy cores).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.errors import InvalidDensityError, InvalidParameterError
from seg2reg.service.geometry import equirect, vector_math

FloatArray = NDArray[np.floating]

FAR_CANONICAL = 16.0
"""Distance of the last sample of a secondary ray, canonical units (the paper's far; supplementary E)."""

DEFAULT_STOP_TRANSMITTANCE = 1e-4
"""Secondary rays are dropped once their transmittance falls below this (see ``render_rays``)."""

DEFAULT_CHUNK_SAMPLES = 32
"""Samples marched per step of ``render_rays``; rays are dropped between steps."""

_RAY_BLOCK = 8192
"""Rays marched together (keeps the per-chunk arrays cache-sized and OpenCV maps < 32767 wide)."""


def _float_array(x: ArrayLike) -> FloatArray:
    """``x`` as a float32 or float64 array (other inputs become float64)."""
    array = np.asarray(x)
    if array.dtype in (np.float32, np.float64):
        return array
    return array.astype(np.float64)


def softplus(x: ArrayLike) -> FloatArray:
    """Numerically stable softplus log(1 + eˣ) = max(x, 0) + log1p(exp(−|x|)); keeps float dtype."""
    x = _float_array(x)
    if x.dtype == np.float32:
        return vector_math.softplus_in_place(x.copy())
    return np.maximum(x, 0) + np.log1p(np.exp(-np.abs(x)))


def _softplus_in_place(x: FloatArray) -> FloatArray:
    """``softplus`` of an (n ≥ 1)-D float array, computed in its own memory (returned)."""
    if x.dtype == np.float32:
        return vector_math.softplus_in_place(x)
    return numpy_softplus_in_place(x)


def numpy_softplus_in_place(x: FloatArray) -> FloatArray:
    """``softplus`` in NumPy alone (the float64 path's), computed in ``x``'s memory (returned)."""
    tail = np.abs(x)
    np.negative(tail, out=tail)
    np.exp(tail, out=tail)
    np.log1p(tail, out=tail)
    np.maximum(x, 0, out=x)
    x += tail
    return x


def ray_directions(n_rays: int) -> NDArray[np.float64]:
    """Unit floor-plan directions of ``n_rays`` rays at the column azimuths of an n-wide image.

    Ray i has azimuth u_i = ((i + 0.5)/n − 0.5)·2π, so with n = W ray i is image column i.

    Returns:
        (n_rays, 2) float64 (sin u, cos u).
    """
    return equirect.u_to_direction(equirect.col_to_u(np.arange(n_rays), n_rays))


def primary_sample_distances(height: int, plane_z: float) -> NDArray[np.float64]:
    """Horizontal distances of one column's H/2 samples on the plane z = plane_z.

    Floor (plane_z > 0): rows H−1 down to H/2; ceiling (plane_z < 0): rows 0 up to H/2−1.
    Either way ordered nearest → farthest; t = |plane_z / tan v|.

    Returns:
        (H/2,) float64, canonical units, increasing.
    """
    half = height // 2
    rows = np.arange(height - 1, half - 1, -1) if plane_z > 0 else np.arange(half)
    return np.abs(equirect.v_to_plane_distance(equirect.row_to_v(rows, height), plane_z))


def uniform_sample_distances(n_samples: int, far: float) -> NDArray[np.float64]:
    """t_k = far·k/K for k = 1..K (secondary rays).

    Returns:
        (K,) float64.
    """
    return far * np.arange(1, n_samples + 1, dtype=np.float64) / n_samples


def _primary_half(logits: FloatArray, plane_z: float) -> FloatArray:
    """The (H/2, W) rows of the plane's half, nearest sample first."""
    half = logits.shape[0] // 2
    return logits[::-1][:half] if plane_z > 0 else logits[:half]


def render_primary(logits: ArrayLike, plane_z: float) -> tuple[FloatArray, FloatArray]:
    """Primary depths and the residual transmittance T_{K+1} of every column.

    Args:
        logits: (H, W) density logits.
        plane_z: > 0 renders the floor half, < 0 the ceiling half.

    Returns:
        depth (W,) canonical units and residual (W,) ∈ [0, 1] (≈ 1 where the ray meets no wall).
    """
    logits = _float_array(logits)
    optical = _prefix_sum_rows(softplus(_primary_half(logits, plane_z)))  # row k: Σ_{j≤k} ρ_j (Δ = 1)
    t = primary_sample_distances(logits.shape[0], plane_z).astype(logits.dtype)
    residual = np.exp(-optical[-1])
    transmittance = np.exp(-optical[:-1], out=optical[:-1])  # row k: T_{k+2}
    transmittance *= np.diff(t)[:, None]
    return t[0] + transmittance.sum(axis=0), residual


def render_floor_primary(logits: ArrayLike) -> FloatArray:
    """Primary floor depths: camera at (0, 0), one ray per column, samples = its floor rows.

    Args:
        logits: (H, W) density logits.

    Returns:
        (W,) horizontal distance to the wall per column, canonical units (floor z = 1.6).
    """
    return render_primary(logits, equirect.CANONICAL_CAMERA_HEIGHT)[0]


def render_ceiling_primary(logits: ArrayLike) -> FloatArray:
    """Primary ceiling depths on the temporary plane z = −1 (upper-half rows).

    Args:
        logits: (H, W) density logits.

    Returns:
        (W,) horizontal distances on z = −1, canonical units.
    """
    return render_primary(logits, equirect.TEMPORARY_CEILING_Z)[0]


def layout_height_from_depths(
    floor_depths: ArrayLike,
    ceiling_depths: ArrayLike,
    floor_z: float = equirect.CANONICAL_CAMERA_HEIGHT,
    ceiling_z: float = equirect.TEMPORARY_CEILING_Z,
) -> float:
    """Floor-to-ceiling height by the least-squares scale of paper eq. 7.

    h = z_floor − z_ceil · Σ‖p_i‖‖c_i‖ / Σ‖c_i‖², p floor and c ceiling depths (same rays).

    Returns:
        Layout height in the units of the depths (canonical).
    """
    p = np.asarray(floor_depths, dtype=np.float64)
    c = np.asarray(ceiling_depths, dtype=np.float64)
    return height_from_ceiling_scale(float(np.dot(p, c) / np.dot(c, c)), floor_z, ceiling_z)


def median_ceiling_scale(floor_depths: ArrayLike, ceiling_depths: ArrayLike) -> float:
    """The factor s = median_i p_i / c_i that maps the ceiling plan onto the floor plan.

    The ceiling boundary seen on the temporary plane z = −1 is the floor plan scaled by
    1/s, where s is the ceiling's distance above the camera. The median of the per-ray ratios
    ignores the rays where one boundary is hidden (furniture in front of the floor line, a
    door header under the ceiling line), which pull eq. 7's least-squares scale.

    Args:
        floor_depths: (W,) primary floor depths p, canonical units.
        ceiling_depths: (W,) primary ceiling depths c on z = −1 (> 0), same rays.

    Returns:
        s > 0, dimensionless (ceiling-plane units → floor-plan units).
    """
    p = np.asarray(floor_depths, dtype=np.float64)
    c = np.asarray(ceiling_depths, dtype=np.float64)
    return float(np.median(p / c))


def height_from_ceiling_scale(
    scale: float,
    floor_z: float = equirect.CANONICAL_CAMERA_HEIGHT,
    ceiling_z: float = equirect.TEMPORARY_CEILING_Z,
) -> float:
    """Floor-to-ceiling height h = z_floor − z_ceil · s of the ceiling-to-floor scale s."""
    return floor_z - ceiling_z * scale


class _PlaneLookup:
    """Bilinear lookup of one half of a logit map; columns wrap circularly, rows clamp."""

    def __init__(self, logits: FloatArray, plane_z: float) -> None:
        height, width = logits.shape
        half = height // 2
        rows = logits[half:] if plane_z > 0 else logits[:half]
        # One wrapped column on each side: padded column j + 1 is image column j.
        self.table = np.ascontiguousarray(np.concatenate([rows[:, -1:], rows, rows[:, :1]], axis=1))
        self.row_offset = half if plane_z > 0 else 0
        self.col_scale = width / (2.0 * np.pi)
        self.col_offset = width / 2.0 - 0.5 + 1.0
        self.row_scale = height / np.pi
        self.row_shift = height / 2.0 - 0.5 - self.row_offset

    def __call__(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Interpolated logits at azimuths u and elevations v (same shape, radians)."""
        return self.sample_in_place(np.array(u), np.array(v))

    def sample_in_place(self, u: FloatArray, v: FloatArray) -> FloatArray:
        """Like calling the lookup, but overwrites ``u`` and ``v`` with pixel coordinates."""
        cols, rows = u, v
        cols *= self.col_scale
        cols += self.col_offset
        rows *= self.row_scale
        rows += self.row_shift
        if self.table.dtype == np.float32:
            return cv2.remap(self.table, cols, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return self._exact(rows, cols)

    def _exact(self, rows: FloatArray, cols: FloatArray) -> FloatArray:
        """Bilinear gather in NumPy (float64); overwrites ``rows`` and ``cols``."""
        n_rows, n_cols = self.table.shape
        np.clip(rows, 0.0, n_rows - 1.0, out=rows)
        index = np.minimum(rows.astype(np.intp), n_rows - 2)
        col0 = np.minimum(cols.astype(np.intp), n_cols - 2)
        rows -= index  # fractional parts
        cols -= col0
        index *= n_cols
        index += col0
        flat = self.table.ravel()
        top, top_right = flat.take(index), flat.take(index + 1)
        bottom, bottom_right = flat.take(index + n_cols), flat.take(index + n_cols + 1)
        top_right -= top
        top_right *= cols
        top += top_right
        bottom_right -= bottom
        bottom_right *= cols
        bottom += bottom_right
        bottom -= top
        bottom *= rows
        top += bottom
        return top


def render_rays(
    logits: ArrayLike,
    origins: ArrayLike,
    directions: ArrayLike,
    n_samples: int = 1024,
    far: float = FAR_CANONICAL,
    plane_z: float = equirect.CANONICAL_CAMERA_HEIGHT,
    *,
    stop_transmittance: float = DEFAULT_STOP_TRANSMITTANCE,
    chunk_samples: int = DEFAULT_CHUNK_SAMPLES,
) -> FloatArray:
    """Depths of every direction from every origin on the plane z = plane_z (secondary cameras).

    Samples t_k = far·k/K (``uniform_sample_distances``), bilinear logits of the plane's half
    of the map, Δ from the exact segment angles (module docstring). Rays are marched in
    chunks of ``chunk_samples``; a ray whose transmittance has fallen below
    ``stop_transmittance`` is dropped and its remaining transmittance (< ε) is put at the
    sample after its last marched one, which changes its depth by less than ε·far;
    ``stop_transmittance=0`` marches every ray to the end (exact).

    Args:
        logits: (H, W) density logits (float32 fast path, float64 exact path).
        origins: (N, 2) camera positions on the plan, canonical units.
        directions: (M, 2) unit ray directions.
        n_samples: K samples per ray.
        far: distance of the last sample.
        plane_z: the plane (> 0 floor half of the map, < 0 ceiling half).

    Returns:
        (N, M) depths along each direction, canonical units, logits' dtype.

    Raises:
        InvalidDensityError: ``logits`` is not a 2-D map.
        InvalidParameterError: non-positive counts or ``far``, ``plane_z`` = 0, negative ε.
    """
    logits = _float_array(logits)
    _check_ray_arguments(logits, n_samples, far, plane_z, stop_transmittance, chunk_samples)
    dtype = logits.dtype
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    lookup = _PlaneLookup(logits, plane_z)
    t_all = uniform_sample_distances(n_samples, far).astype(dtype)
    ray_o = np.repeat(origins, len(directions), axis=0)
    ray_d = np.tile(directions, (len(origins), 1))
    depth = np.empty(len(ray_o), dtype=dtype)
    for start in range(0, len(ray_o), _RAY_BLOCK):
        block = slice(start, start + _RAY_BLOCK)
        depth[block] = _march_block(
            lookup, ray_o[block], ray_d[block], t_all, plane_z, stop_transmittance, chunk_samples
        )
    return depth.reshape(len(origins), len(directions))


def _check_ray_arguments(
    logits: FloatArray, n_samples: int, far: float, plane_z: float, stop_transmittance: float, chunk_samples: int
) -> None:
    """Raise typed errors for arguments ``render_rays`` cannot march."""
    if logits.ndim != 2 or logits.shape[0] < 4:
        raise InvalidDensityError(f"density logits must be a 2-D (H ≥ 4, W) array, got shape {logits.shape}")
    if n_samples < 1 or chunk_samples < 1 or not far > 0 or plane_z == 0 or not stop_transmittance >= 0:
        raise InvalidParameterError(
            "render_rays needs n_samples ≥ 1, chunk_samples ≥ 1, far > 0, plane_z ≠ 0 and "
            f"stop_transmittance ≥ 0; got {n_samples}, {chunk_samples}, {far}, {plane_z}, {stop_transmittance}"
        )


def _march_block(
    lookup: _PlaneLookup,
    ray_o: NDArray[np.float64],
    ray_d: NDArray[np.float64],
    t_all: FloatArray,
    plane_z: float,
    stop_transmittance: float,
    chunk_samples: int,
) -> FloatArray:
    """Depths (R,) of R rays; see ``render_rays``. Arrays are (samples, rays) inside."""
    dtype = t_all.dtype
    rays = _RayBlock(ray_o, ray_d, plane_z, dtype)
    step = t_all[-1] / len(t_all)  # far / K
    depth = np.full(len(ray_o), t_all[0], dtype=dtype)  # t_1 + Σ_{k≥2} T_k·step
    transmittance = np.ones(len(ray_o), dtype=dtype)
    active = np.arange(len(ray_o))
    for first in range(0, len(t_all), chunk_samples):
        t = t_all[first : first + chunk_samples]
        t_before = t_all[first - 1] if first else dtype.type(0.0)
        decay = np.exp(-rays.optical_depth(lookup, t, t_before))  # (C, A): T_{k+1} / T at chunk start
        counted = decay[:-1] if first + chunk_samples >= len(t_all) else decay
        depth[active] += step * transmittance * counted.sum(axis=0)
        transmittance *= decay[-1]
        keep = transmittance >= stop_transmittance
        if not keep.all():
            active, transmittance = active[keep], transmittance[keep]
            rays = rays.subset(keep)
        if len(active) == 0:
            break
    return depth


class _RayBlock:
    """Per-ray constants of a block of rays o + t·d on the plane z = plane_z, as (1, A) rows."""

    def __init__(self, ray_o: NDArray[np.float64], ray_d: NDArray[np.float64], plane_z: float, dtype: np.dtype) -> None:
        along = np.einsum("ij,ij->i", ray_o, ray_d)  # the line's foot is at t = −o·d
        offset = np.sqrt(plane_z**2 + (ray_o[:, 0] * ray_d[:, 1] - ray_o[:, 1] * ray_d[:, 0]) ** 2)
        columns = (ray_o[:, 0], ray_o[:, 1], ray_d[:, 0], ray_d[:, 1], along, 1.0 / offset)
        self.constants = np.stack(columns).astype(dtype)  # (6, A)
        self.plane_z = dtype.type(plane_z)

    def subset(self, keep: NDArray[np.bool_]) -> _RayBlock:
        block = object.__new__(_RayBlock)
        block.constants, block.plane_z = self.constants[:, keep], self.plane_z
        return block

    def optical_depth(self, lookup: _PlaneLookup, t: FloatArray, t_before: float) -> FloatArray:
        """(C, A) running sums Σ_{j≤k} ρ_j Δ_j over the chunk's samples t (C,).

        ``t_before`` is the distance of the sample before the chunk (0 for the first).
        """
        ox, oy, dx, dy, along, inv_offset = self.constants[:, None, :]
        x = dx * t[:, None]
        x += ox
        y = dy * t[:, None]
        y += oy
        if x.dtype == np.float32:
            azimuth = vector_math.azimuth(x, y)
            elevation = vector_math.elevation(cv2.magnitude(x, y, magnitude=x), float(self.plane_z))
        else:
            azimuth = np.arctan2(x, y)
            elevation = np.arctan2(self.plane_z, cv2.magnitude(x, y, magnitude=x), out=x)
        rho = _softplus_in_place(lookup.sample_in_place(azimuth, elevation))
        tangent = np.concatenate([[t_before], t]).astype(t.dtype)[:, None] + along
        tangent *= inv_offset  # (C + 1, A) tan θ of the angles seen from the camera
        rho *= _angle_steps(tangent)
        rho *= lookup.row_scale  # Δ in pixels: H/π per radian
        return _prefix_sum_rows(rho)


def _angle_steps(tangent: FloatArray) -> FloatArray:
    """(C, A) differences along axis 0 of arctan(tangent); ``tangent`` may be overwritten."""
    steps = vector_math.angle_steps(tangent) if tangent.dtype == np.float32 else None
    if steps is None:
        theta = np.arctan(tangent, out=tangent)
        steps = theta[1:] - theta[:-1]
    return steps


def _prefix_sum_rows(x: FloatArray) -> FloatArray:
    """In-place inclusive prefix sum along axis 0 (Hillis–Steele: log₂(C) vectorised passes)."""
    shift = 1
    while shift < len(x):
        x[shift:] += x[:-shift]
        shift *= 2
    return x
