"""Steps 1–3 of the wall-line regularisation (``walls``): straight runs of a dense floor ring,
their total-least-squares lines, and the ring's dominant (Manhattan) direction.

Lengths are canonical units, with the camera at the origin: the split tolerance grows with the
distance from it, as a pixel's footprint on a plane does (r² / z).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

DEFAULT_TOLERANCE = 0.08
"""Largest distance of the boundary from its wall within ``REFERENCE_DISTANCE``: a wall 2 m away is
rendered to a 256-row pixel's footprint, (r² + z²)/z · π/256 ≈ 5 cm, so 8 cm holds its noise."""

REFERENCE_DISTANCE = 2.0
"""Beyond this distance from the camera the tolerance grows as the squared distance."""

MAX_TOLERANCE_FACTOR = 2.0
"""At most to this multiple (from 2.8 m): 4× merged a 30 cm doorway step into a wall 4 m away."""

SNAP_ANGLE_DEG = 12.0
"""Runs within this of an axis may snap: a 1 m run with 5 cm noise is uncertain by 3–6°."""

REFINE_ANGLE_DEG = 3.0
"""Refinement window of the peak: at 12° an 82° wall pulled the frame of 0° and 90° walls by 2°."""

_HISTOGRAM_BINS = 90
"""Bins of the direction histogram over [0°, 90°): 1° each."""

_HISTOGRAM_KERNEL = np.array([1.0, 2.0, 3.0, 2.0, 1.0])
"""Circular smoothing of the histogram (±2°), so a wall split over two bins still peaks."""


@dataclass(frozen=True)
class Runs:
    """Walls in boundary order: (W, 6) float64 moments [length, Σx, Σy, Σxx, Σxy, Σyy] of their
    runs (length-weighted integrals), and (W, 2) first and last boundary points.

    ``memo`` holds what is derived from these walls alone (``walls._lines`` per frame), so the
    regularisation's passes, which ask for it several times, compute it once; the arrays are
    never modified. Each memo entry is a tuple of arrays with one row per wall, computed wall by
    wall, so ``take`` and ``concatenate`` carry it over to the walls they keep.
    """

    stats: NDArray[np.float64]
    starts: NDArray[np.float64]
    ends: NDArray[np.float64]
    memo: dict = field(default_factory=dict, compare=False, repr=False)

    def __len__(self) -> int:
        return len(self.stats)

    def take(self, index: NDArray[np.int64]) -> "Runs":
        memo = {key: tuple(rows[index] for rows in value) for key, value in self.memo.items()}
        return Runs(*(array[index] for array in self.arrays()), memo=memo)

    def concatenate(self, other: "Runs") -> "Runs":
        """These walls, then ``other``'s; memo entries that both hold are joined row by row."""
        memo = {
            key: tuple(np.concatenate([a, b]) for a, b in zip(value, other.memo[key]))
            for key, value in self.memo.items()
            if key in other.memo
        }
        return Runs(*(np.concatenate([a, b]) for a, b in zip(self.arrays(), other.arrays())), memo=memo)

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        return self.stats, self.starts, self.ends


def shift_rows(array: NDArray, shift: int = 1) -> NDArray:
    """``np.roll(array, -shift, axis=0)``: row i holds row i + shift (mod n), without its overhead."""
    if not len(array):
        return array
    shift %= len(array)
    return np.concatenate([array[shift:], array[:shift]])


def tolerances(points: NDArray[np.float64], tolerance: float) -> NDArray[np.float64]:
    """(P,) tolerance at (P, 2) points: it grows as the squared distance from the camera."""
    squared = (points[:, 0] ** 2 + points[:, 1] ** 2) / REFERENCE_DISTANCE**2
    return tolerance * np.clip(squared, 1.0, MAX_TOLERANCE_FACTOR)


def split_breaks(ring: NDArray[np.float64], tolerance: float) -> NDArray[np.int64]:
    """Sorted (R,) vertex indices where the closed (N, 2) ring is split into straight runs: where
    it leaves the chord by more than the tolerance there (``tolerances``)."""
    n = len(ring)
    closed = np.vstack([ring, ring[:1]])
    allowed = tolerances(closed, tolerance)
    far = int(np.argmax(np.hypot(*(ring - ring[0]).T)))
    stack, breaks = [(0, far), (far, n)] if far > 0 else [(0, n)], []
    while stack:
        a, b = stack.pop()
        if b - a >= 2:
            chord, points = closed[b] - closed[a], closed[a + 1 : b] - closed[a]
            norm = np.hypot(*chord)
            cross = np.abs(chord[0] * points[:, 1] - chord[1] * points[:, 0])
            excess = (cross / norm if norm > 0 else np.hypot(*points.T)) / allowed[a + 1 : b]
            k = int(np.argmax(excess))
            if excess[k] > 1.0:
                stack += [(a, a + 1 + k), (a + 1 + k, b)]
                continue
        breaks.append(a)
    return np.unique(np.asarray(breaks, dtype=np.int64))


def runs_between(ring: NDArray[np.float64], breaks: NDArray[np.int64]) -> Runs:
    """The runs between consecutive breaks as ``Runs`` (moments of each polyline)."""
    ring = np.roll(ring, -int(breaks[0]), axis=0)
    breaks = breaks - breaks[0]
    start, vector = ring, shift_rows(ring) - ring
    length = np.hypot(*vector.T)
    mid = start + 0.5 * vector
    # ∫ over a segment of p pᵀ = L (m mᵀ + v vᵀ / 12) for p uniform on it.
    second = mid[:, [0, 0, 1]] * mid[:, [0, 1, 1]] + vector[:, [0, 0, 1]] * vector[:, [0, 1, 1]] / 12.0
    moments = np.column_stack([length, length[:, None] * mid, length[:, None] * second])
    stats = np.add.reduceat(moments, breaks, axis=0)
    return Runs(stats, ring[breaks], ring[shift_rows(breaks)])


def run_moments(walls: Runs) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centroids (W, 2) and covariances (W, 3) [cxx, cxy, cyy] of the runs (units, units²)."""
    s = walls.stats
    mean = s[:, 1:3] / s[:, :1]
    return mean, s[:, 3:6] / s[:, :1] - mean[:, [0, 0, 1]] * mean[:, [0, 1, 1]]


def rms_distance(covariance: NDArray[np.float64], angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """(W,) RMS distance of runs from the lines through their centroids at ``angle``."""
    sin, cos = np.sin(angle), np.cos(angle)
    cxx, cxy, cyy = covariance.T
    return np.sqrt(np.maximum(cxx * sin**2 - 2.0 * cxy * sin * cos + cyy * cos**2, 0.0))


def fitted_lines(walls: Runs) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Centroids (W, 2), total-least-squares directions (W,) radians oriented along the boundary,
    and the covariances (W, 3) of ``run_moments``."""
    mean, covariance = run_moments(walls)
    cxx, cxy, cyy = covariance.T
    angle = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)
    chord = walls.ends - walls.starts
    backwards = chord[:, 0] * np.cos(angle) + chord[:, 1] * np.sin(angle) < 0
    return mean, np.where(backwards, angle + np.pi, angle), covariance


def wrap_angle(angle: ArrayLike, period: float) -> NDArray[np.float64]:
    """Angles wrapped into [−period/2, period/2)."""
    return (np.asarray(angle, dtype=np.float64) + period / 2) % period - period / 2


def dominant_angle(angles: ArrayLike, weights: ArrayLike) -> tuple[float, float]:
    """The Manhattan direction of a set of wall directions.

    Args:
        angles: (R,) wall directions, radians (any range; only mod 90° matters).
        weights: (R,) non-negative weights, e.g. wall lengths.

    Returns:
        (α in [0, π/2) radians, share of the weight within ``SNAP_ANGLE_DEG`` of the axes α + k·90°).
    """
    folded = np.asarray(angles, dtype=np.float64) % (np.pi / 2)
    weights = np.asarray(weights, dtype=np.float64)
    bins = np.minimum((folded / (np.pi / 2) * _HISTOGRAM_BINS).astype(np.int64), _HISTOGRAM_BINS - 1)
    histogram = np.bincount(bins, weights=weights, minlength=_HISTOGRAM_BINS)
    half = len(_HISTOGRAM_KERNEL) // 2
    padded = np.concatenate([histogram[-half:], histogram, histogram[:half]])
    smooth = np.convolve(padded, _HISTOGRAM_KERNEL, mode="valid")
    peak = (int(np.argmax(smooth)) + 0.5) * (np.pi / 2) / _HISTOGRAM_BINS
    deviation = wrap_angle(folded - peak, np.pi / 2)
    near = np.abs(deviation) <= np.deg2rad(REFINE_ANGLE_DEG)
    alpha = (peak + np.average(deviation[near], weights=weights[near] + 1e-12)) % (np.pi / 2)
    aligned = np.abs(wrap_angle(folded - alpha, np.pi / 2)) <= np.deg2rad(SNAP_ANGLE_DEG)
    return float(alpha), float(weights[aligned].sum() / max(weights.sum(), 1e-12))
