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

Speed: secondary rays are marched in chunks of samples held as (samples, rays) arrays, rays
whose transmittance has fallen below ε are dropped between chunks, and with ``coarse`` > 1 the
free floor before the wall is marched at every ``coarse``-th sample (``marching``). Running
sums use log₂-step vectorised passes (``vector_math.prefix_sum_rows``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.service.core.errors import InvalidDensityError, InvalidParameterError
from seg2reg.service.core.geometry import equirect, marching, vector_math

FloatArray = NDArray[np.floating]

FAR_CANONICAL = 16.0
"""Distance of the last sample of a secondary ray, canonical units (the paper's far; supplementary E)."""

PAPER_SECONDARY_SAMPLES = 1024
"""Samples per secondary ray in the paper (K): the default of the renderers and of training."""

NO_WALL_FRACTION = 0.999
"""A ray (secondary, or a decoder's horizon column) whose depth reaches this × ``FAR_CANONICAL``
met no wall: depths stop at far when nothing stops the ray."""

DEFAULT_STOP_TRANSMITTANCE = 1e-4
"""Secondary rays are dropped once their transmittance falls below this (see ``render_rays``)."""

DEFAULT_CHUNK_SAMPLES = 32
"""Samples marched per step of ``render_rays``; rays are dropped between steps."""

DEFAULT_COARSE = 4
"""Coarse factor of the layout engine's secondary rays (``marching``): every 4th sample until the
density rises. ``render_rays`` itself defaults to 1 (every sample, exact)."""

LAYOUT_STOP_TRANSMITTANCE = 1e-2
"""ε of the layout engine's secondary rays: they stop at T < 10⁻² and the rest of their depth is
extrapolated (``marching``, fine pass); ``render_rays`` itself defaults to
``DEFAULT_STOP_TRANSMITTANCE``."""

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
    optical = vector_math.prefix_sum_rows(softplus(_primary_half(logits, plane_z)))  # row k: Σ_{j≤k} ρ_j (Δ = 1)
    t = primary_sample_distances(logits.shape[0], plane_z).astype(logits.dtype)
    residual = np.exp(-optical[-1])
    transmittance = np.exp(-optical[:-1], out=optical[:-1])  # row k: T_{k+2}
    transmittance *= np.diff(t)[:, None]
    return t[0] + transmittance.sum(axis=0), residual


OPEN_RESIDUAL = 0.5
"""A primary ray whose residual transmittance T_{K+1} is above this met no wall (an open column)."""


def primary_wall_depths(logits: ArrayLike, plane_z: float) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Primary depths given that the ray met a wall, and which columns met none.

    ``render_primary`` puts the residual T_{K+1} at the horizon row's distance t_K (260 canonical
    units at H = 256), so a column that lets 1 % of its weight through renders 2.6 units too far.
    The depth given a wall renormalises the weights that met one: (depth − T_{K+1} t_K) / (1 − T_{K+1}),
    = Σ_k T_k α_k t_k / Σ_k T_k α_k. Where T_{K+1} > ``OPEN_RESIDUAL`` the column met no wall and its
    depth is t_K, as rendered (the caller leaves it out: ``polygon.fill_star_gaps``).

    Args:
        logits: (H, W) density logits.
        plane_z: > 0 renders the floor half, < 0 the ceiling half.

    Returns:
        depth (W,) float64 canonical units, and open (W,) bool.
    """
    depth, residual = render_primary(logits, plane_z)
    depth, residual = depth.astype(np.float64), residual.astype(np.float64)
    far = primary_sample_distances(np.shape(logits)[0], plane_z)[-1]
    open_column = residual > OPEN_RESIDUAL
    met = np.where(open_column, 0.0, residual)
    return np.where(open_column, far, (depth - met * far) / (1.0 - met)), open_column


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


def render_rays(
    logits: ArrayLike,
    origins: ArrayLike,
    directions: ArrayLike,
    n_samples: int = PAPER_SECONDARY_SAMPLES,
    far: float = FAR_CANONICAL,
    plane_z: float = equirect.CANONICAL_CAMERA_HEIGHT,
    *,
    stop_transmittance: float = DEFAULT_STOP_TRANSMITTANCE,
    chunk_samples: int = DEFAULT_CHUNK_SAMPLES,
    coarse: int = 1,
) -> FloatArray:
    """Depths of every direction from every origin on the plane z = plane_z (secondary cameras).

    Samples t_k = far·k/K (``uniform_sample_distances``), bilinear logits of the plane's half
    of the map, Δ from the exact segment angles (module docstring). Rays are marched in
    chunks of ``chunk_samples``; a ray whose transmittance has fallen below
    ``stop_transmittance`` is dropped and the terms it did not march are extrapolated at its
    last sample's density (``marching``), which changes its depth by less than ε·far;
    ``stop_transmittance=0`` marches every ray to the end (exact). With ``coarse`` = r > 1 the
    free floor before each ray's wall is marched at every r-th sample (``marching``): about
    1 / r of the samples, depths within a fraction of a sample step of the fine march.

    Args:
        logits: (H, W) density logits (float32 fast path, float64 exact path).
        origins: (N, 2) camera positions on the plan, canonical units.
        directions: (M, 2) unit ray directions.
        n_samples: K samples per ray.
        far: distance of the last sample.
        plane_z: the plane (> 0 floor half of the map, < 0 ceiling half).
        coarse: coarse factor r ≥ 1 (1: every sample).

    Returns:
        (N, M) depths along each direction, canonical units, logits' dtype.

    Raises:
        InvalidDensityError: ``logits`` is not a 2-D map.
        InvalidParameterError: non-positive counts or ``far``, ``plane_z`` = 0, negative ε.
    """
    logits = _float_array(logits)
    _check_ray_arguments(logits, n_samples, far, plane_z, stop_transmittance, chunk_samples, coarse)
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 2)
    lookup = marching.PlaneLookup(logits, plane_z)
    settings = marching.MarchSettings(n_samples, far / n_samples, plane_z, stop_transmittance, chunk_samples, coarse)
    ray_o = np.repeat(origins, len(directions), axis=0)
    ray_d = np.tile(directions, (len(origins), 1))
    depth = np.empty(len(ray_o), dtype=logits.dtype)
    for start in range(0, len(ray_o), _RAY_BLOCK):
        block = slice(start, start + _RAY_BLOCK)
        depth[block] = marching.march_block(lookup, ray_o[block], ray_d[block], settings, logits.dtype)
    return depth.reshape(len(origins), len(directions))


def _check_ray_arguments(
    logits: FloatArray,
    n_samples: int,
    far: float,
    plane_z: float,
    stop_transmittance: float,
    chunk_samples: int,
    coarse: int,
) -> None:
    """Raise typed errors for arguments ``render_rays`` cannot march."""
    if logits.ndim != 2 or logits.shape[0] < 4:
        raise InvalidDensityError(f"density logits must be a 2-D (H ≥ 4, W) array, got shape {logits.shape}")
    counts_valid = n_samples >= 1 and chunk_samples >= 1 and coarse >= 1
    if not counts_valid or not far > 0 or plane_z == 0 or not stop_transmittance >= 0:
        raise InvalidParameterError(
            "render_rays needs n_samples ≥ 1, chunk_samples ≥ 1, coarse ≥ 1, far > 0, plane_z ≠ 0 and "
            f"stop_transmittance ≥ 0; got {n_samples}, {chunk_samples}, {coarse}, {far}, {plane_z}, "
            f"{stop_transmittance}"
        )
