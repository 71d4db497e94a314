"""float32 angles and softplus for the ray marcher, on vectorised kernels.

NumPy's ``arctan2``, ``arctan`` and ``log1p`` run one element at a time on CPUs without
AVX-512 (its SIMD versions of them are AVX-512 only): on an AVX2 AMD EPYC they cost 33, 15 and
15 ns per float32 element, against 0.3 ns for a multiply, and made up most of the secondary
marching (``bench/bench_layout.py``). OpenCV's ``phase``, ``log`` and ``exp`` are vectorised on
AVX2, and a polynomial in NumPy's multiplies and adds is too. The float64 path of
``seg2reg.service.core.geometry.raymarch`` keeps NumPy's functions (it is the exact one, for parity
with the torch twin); these are for its float32 fast path.

Accuracy (``tests/service/test_vector_math.py`` checks each against float64 NumPy):

* ``azimuth`` and ``elevation`` carry OpenCV's ``phase`` error, ≤ 2·10⁻⁴ rad: a lookup
  position moves by ≤ 0.03 pixel at 512×1024, far below the bilinear kernel's width;
* ``angle_steps`` (the segment angles Δθ, whose errors would add up along a ray) is exact to
  float32 rounding, relative error ≤ 5·10⁻⁷ per step;
* ``softplus_in_place`` is within 10⁻⁶ of log(1 + eˣ) (absolute, as a density).

``softplus_any_in_place`` and ``prefix_sum_rows`` take either float dtype: float32 goes to the
kernels above, float64 stays in NumPy.
"""

from __future__ import annotations

from typing import Optional

import cv2
import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]

_ARCTAN_COEFFICIENTS = np.array(
    [0.99999991, -0.33332093, 0.19971375, -0.14029415, 0.09942744, -0.05990447, 0.02455694, -0.0047804],
    dtype=np.float32,
)
"""arctan(w) ≈ w · Σ_k c_k w^{2k} on [−1, 1] (a least-squares fit reweighted to the minimax, of
degree 7 in w²): largest relative error 2.4·10⁻⁷ in float32, about its rounding."""


_SERIES_LIMIT = 0.3
"""Up to this largest step tangent the Taylor series needs ≤ 7 terms and is used instead."""


def azimuth(x: F32, y: F32) -> F32:
    """u = atan2(x, y) ∈ [−π, π) of plan points (the geometry module's azimuth), elementwise.

    Args:
        x, y: float32 arrays of one shape (canonical units).

    Returns:
        float32 radians, a new array.
    """
    u = cv2.phase(-y, -x).reshape(x.shape)  # atan2(−x, −y) ∈ [0, 2π): the azimuth + π, no wrap
    u -= np.float32(np.pi)
    return u


def elevation(radius: F32, plane_z: float) -> F32:
    """v = atan2(plane_z, r) of points at horizontal distance r ≥ 0 on the plane z = plane_z.

    Args:
        radius: float32 array of horizontal distances (canonical units).
        plane_z: the plane's height, ≠ 0 (> 0 the floor: v > 0, z points down).

    Returns:
        float32 radians in (−π/2, π/2), in a new array.
    """
    depth = np.full_like(radius, abs(plane_z))
    v = cv2.phase(radius, depth).reshape(radius.shape)
    if plane_z < 0:
        np.negative(v, out=v)
    return v


def angle_steps(tangents: F32) -> Optional[F32]:
    """Differences Δθ_k = arctan(s_k) − arctan(s_{k−1}) along axis 0 of increasing tangents s.

    Uses arctan a − arctan b = arctan((a − b) / (1 + ab)), which holds while that argument lies in
    [0, 1] (steps of at most π/4): always for the ray marcher's default sampling.

    Args:
        tangents: (C + 1, A) float32, increasing along axis 0.

    Returns:
        (C, A) float32 radians, or None where some step is over π/4 (the caller then takes
        differences of ``np.arctan``).
    """
    later, earlier = tangents[1:], tangents[:-1]
    w = np.subtract(later, earlier)
    denominator = later * earlier
    denominator += np.float32(1.0)
    w /= denominator
    largest = float(w.max())
    if not (0.0 <= w.min() and largest <= 1.0):
        return None
    square = w * w
    coefficients = _series_coefficients(largest) if largest <= _SERIES_LIMIT else _ARCTAN_COEFFICIENTS
    poly = square * coefficients[-1]
    poly += coefficients[-2]
    for coefficient in coefficients[-3::-1]:
        poly *= square
        poly += coefficient
    poly *= w
    return poly


def _series_coefficients(largest: float) -> F32:
    """The fewest terms (≥ 2) of arctan's Taylor series w · Σ_k (−1)ᵏ w^{2k} / (2k + 1) whose
    truncation error, below w^{2n} / (2n + 1) relative, is under 10⁻⁷ for |w| ≤ ``largest``."""
    terms = 2
    while largest ** (2 * terms) / (2 * terms + 1) > 1e-7:
        terms += 1
    return np.array([(-1.0) ** k / (2 * k + 1) for k in range(terms)], dtype=np.float32)


def softplus_in_place(x: F32) -> F32:
    """log(1 + eˣ) = max(x, 0) + log(1 + e^−|x|) of a float32 array, in its own memory (returned)."""
    tail = np.abs(x)
    np.negative(tail, out=tail)
    tail = cv2.exp(tail).reshape(x.shape)  # (OpenCV returns a 1-D input as a column)
    tail += np.float32(1.0)
    tail = cv2.log(tail).reshape(x.shape)
    np.maximum(x, 0, out=x)
    x += tail
    return x


def numpy_softplus_in_place(x: NDArray[np.floating]) -> NDArray[np.floating]:
    """log(1 + eˣ) in NumPy alone (the float64 path's), computed in ``x``'s memory (returned)."""
    tail = np.abs(x)
    np.negative(tail, out=tail)
    np.exp(tail, out=tail)
    np.log1p(tail, out=tail)
    np.maximum(x, 0, out=x)
    x += tail
    return x


def softplus_any_in_place(x: NDArray[np.floating]) -> NDArray[np.floating]:
    """Softplus of an (n ≥ 1)-D float32 (``softplus_in_place``) or float64 array, in its memory."""
    return softplus_in_place(x) if x.dtype == np.float32 else numpy_softplus_in_place(x)


def prefix_sum_rows(x: NDArray[np.floating]) -> NDArray[np.floating]:
    """In-place inclusive prefix sum along axis 0 (Hillis–Steele: log₂(C) vectorised passes),
    rather than ``np.cumsum`` (slow along either axis) or a BLAS product (which stalls when
    OpenBLAS threads compete for busy cores)."""
    shift = 1
    while shift < len(x):
        x[shift:] += x[:-shift]
        shift *= 2
    return x


def rows_from_first_true(mask: NDArray[np.bool_]) -> NDArray[np.int16]:
    """(A,) how many rows of a (C, A) boolean array, C < 2¹⁵, lie at or after each column's first
    True (0 where it has none): ``np.logical_or.accumulate(mask, axis=0).sum(axis=0)``, whose
    strided loop took 1.5 ms for 16 × 8192 against 55 µs for these row passes."""
    running = mask.view(np.uint8).copy()
    for row in range(1, len(running)):
        np.bitwise_or(running[row], running[row - 1], out=running[row])
    count = running[0].astype(np.int16)
    for row in running[1:]:
        count += row
    return count
