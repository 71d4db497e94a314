"""Upright alignment: gravity and the Manhattan yaw of a tilted panorama, from its line segments.

Phone and handheld captures are rarely level; the network expects an upright panorama. The
estimate works on the 90° perspective faces of two cube maps 45° apart in yaw (twelve faces) of a
grey, downscaled copy, where straight world lines stay straight, and detects segments there with
OpenCV's LSD. The second cube catches whole the lines that the first one's face edges cut (on the
synthetic test rooms it halved the 95th percentile error; the double count weighs all lines alike).

A segment whose endpoint rays are p, q spans the great circle of normal n = p × q / |p × q|. A
*vertical* world line lies in a plane through the camera and the gravity direction g, so n ⟂ g.
Gravity is therefore the direction most orthogonal to the normals of the vertical segments:

1. candidates are the segments with |n_z| < sin(max tilt + 5°) (the prior: g near +z);
2. a RANSAC vote over 1000 length-weighted pairs of candidate normals (g = n_a × n_b, within the
   prior cone), each scored by the length of the segments within ``_VOTE_DEG`` of its great
   circle; the ``_HYPOTHESES`` best distinct ones go on;
3. a least-squares refinement of each: g is the smallest eigenvector of Σ w n nᵀ over the
   inliers, re-weighted (Tukey) over the shrinking bands ``_REFINE_DEG``;
4. the hypothesis with the best vertical score × spread × exp(``_SHARE_GAIN`` · Manhattan share)
   wins (spread and share below).

Horizontal world lines vote for the yaw: the line of a segment that is not vertical runs along
d = g × n; levelled, its azimuth modulo 90° peaks at the Manhattan yaw. The share of the
horizontal lines' weight in that peak also checks a gravity hypothesis: a wrong g bends the
directions and spreads the peak. The spread (λ₂/λ₃ of the inliers' Σ w n nᵀ) rejects bundles of
near-parallel normals, which fit many g. Both turned confident 13° and 51° errors on synthetic rooms
(low contrast; one brick wall) into right or unconfident answers.
A pass whose confidence is under ``_RETRY_CONFIDENCE`` is repeated on a CLAHE-equalised copy and
the more confident of the two is kept.

Most archives are level already, so ``estimate_alignment`` first runs ``level_check``: segments
of the horizon band only, gravity refined from +z, accepted when it stays within
``LEVEL_TILT_DEG`` of +z with ``LEVEL_CONFIDENCE``; only otherwise the full estimate above runs
(``bench/bench_level_check.py`` times both).

All angles are radians inside; ``Alignment`` reports degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.rectify import gravity_to_rotation, yaw_rotation
from seg2reg.service.core.geometry.segments import WORKING_FACE, band_segment_normals, detect_segment_normals

__all__ = [
    "LEVEL_TILT_DEG",
    "MIN_CONFIDENCE",
    "TILT_THRESHOLD_DEG",
    "WORKING_FACE",
    "Alignment",
    "detect_segment_normals",
    "estimate_alignment",
    "level_check",
]

TILT_THRESHOLD_DEG = 1.0
"""Tilts at or below this are left alone (degrees). On upright synthetic rooms (256×512) the
estimated tilt has median 0.07° and 95th percentile 0.22° (``tests/service/test_upright.py``),
and on the upright real demo panoramas it stays under 0.35°, so a larger estimate is a real tilt;
correcting a tilt under 1° would only resample the image."""

MIN_CONFIDENCE = 0.3
"""Below this ``confidence`` the estimate is not trusted (too few, too scattered or too one-sided
vertical lines). Blank and noise images score 0; the synthetic rooms where gravity came out more
than 1.5° off scored under 0.1; real rooms score 0.4–1."""

MAX_TILT_DEG = 30.0
"""The prior: RANSAC draws gravity within this angle of +z, the refinement may leave it by 5°.

Handheld captures tilt up to ~25°; the tilted demo panoramas of HorizonNet and LayoutNet are 30°
off. A wider prior (40°) let spurious line bundles win on a few synthetic rooms."""

LEVEL_TILT_DEG = 0.5
"""``level_check`` answers only for a gravity within this of +z (degrees): half the tilt threshold,
so that what it calls level is left alone by ``should_rectify`` as the full estimate would leave it."""

LEVEL_CONFIDENCE = 0.5
"""…and only with this confidence (the full estimate trusts 0.3)."""

_LEVEL_CANDIDATE_DEG = 8.0
_LEVEL_BANDS_DEG = (5.0, 3.0, 2.0, 1.5, 1.0)
_VOTE_DEG = 1.0
_REFINE_DEG = (2.0, 1.5, 1.0)
_PAIRS = 1000
_HYPOTHESES = 8
_FULL_SUPPORT = 12
_YAW_BAND_DEG = 2.0
_RETRY_CONFIDENCE = MIN_CONFIDENCE
_MARGIN = np.radians(5.0)
_CHANCE_SHARE = 0.15
_SHARE_GAIN = 3.0


@dataclass(frozen=True, eq=False)
class Alignment:
    """How a panorama is tilted, and the rotation that levels it.

    Attributes:
        rotation: (3, 3) float64 (read-only), maps a ray of the input camera frame to the gravity-aligned
            frame (``p_aligned = rotation @ p_input``, both in the ``equirect`` frame, z down).
            It is the smallest levelling rotation (``gravity_to_rotation``): it does not turn
            the panorama about the vertical; ``manhattan_rotation`` also removes the yaw.
        pitch_deg: elevation of the camera's forward axis (+y, the centre column) above the true
            horizon, degrees; positive when the camera looks up. Equals asin(−g_y).
        roll_deg: elevation of the camera's right axis (+x, column 3W/4) above the true horizon,
            degrees; positive when the right side is raised. Equals asin(−g_x).
        yaw_deg: in [−45, 45): azimuth, in the levelled frame, of the Manhattan wall direction
            nearest the centre column (0 when ``yaw_confidence`` is 0).
        confidence: in [0, 1], trust in the gravity estimate (support, inlier share, spread).
        n_segments: line segments detected (all faces).
        yaw_confidence: in [0, 1], how Manhattan the horizontal lines are.
    """

    rotation: NDArray[np.float64]
    pitch_deg: float
    roll_deg: float
    yaw_deg: float
    confidence: float
    n_segments: int
    yaw_confidence: float = 0.0

    @property
    def gravity(self) -> NDArray[np.float64]:
        """(3,) unit gravity (towards the floor) in the input camera frame: the rotation's last row."""
        return self.rotation[2].copy()

    @property
    def tilt_deg(self) -> float:
        """Angle between gravity and the camera's +z, degrees."""
        return float(np.degrees(np.arccos(np.clip(self.rotation[2, 2], -1.0, 1.0))))

    @property
    def manhattan_rotation(self) -> NDArray[np.float64]:
        """(3, 3): ``rotation`` followed by the yaw that puts the Manhattan walls at the centre column."""
        return yaw_rotation(-np.radians(self.yaw_deg)) @ self.rotation

    @property
    def should_rectify(self) -> bool:
        """Trusted (``MIN_CONFIDENCE``) and tilted beyond ``TILT_THRESHOLD_DEG``."""
        return self.confidence >= MIN_CONFIDENCE and self.tilt_deg > TILT_THRESHOLD_DEG


def estimate_alignment(
    image: NDArray, max_tilt_deg: float = MAX_TILT_DEG, face: int = WORKING_FACE, quick: bool = True
) -> Alignment:
    """Gravity and Manhattan yaw of an equirectangular panorama.

    Args:
        image: (H, W, 3) RGB or (H, W) grey, W = 2H, uint8 (or float in [0, 1]).
        max_tilt_deg: prior bound on the tilt, degrees (0 < · < 60).
        face: cube-face side in pixels for the segment detector (speed against precision).
        quick: try ``level_check`` first and return its answer when it finds the panorama level;
            False always runs the full estimate.

    Returns:
        An ``Alignment``; an image without usable lines gives the identity rotation with
        confidence 0 (never an exception).
    """
    if not 0.0 < max_tilt_deg < 60.0:
        raise InvalidParameterError(f"max_tilt_deg must be in (0, 60), got {max_tilt_deg}")
    if not 16 <= face <= 1024:
        raise InvalidParameterError(f"face must be 16 to 1024 pixels, got {face}")
    grey = _grey(image)
    if quick:
        level = level_check(grey)
        if level is not None:
            return level
    alignment = _estimate(grey, np.radians(max_tilt_deg), face, equalize=False)
    if alignment.confidence < _RETRY_CONFIDENCE:
        # Low-contrast rooms: LSD misses faint corners; local histogram equalisation finds them
        # (but adds texture segments, so it is only the fallback).
        retry = _estimate(grey, np.radians(max_tilt_deg), face, equalize=True)
        alignment = retry if retry.confidence > alignment.confidence else alignment
    return alignment


def _estimate(grey: NDArray[np.uint8], max_tilt: float, face: int, equalize: bool) -> Alignment:
    """One pass: segments, gravity hypotheses, each checked against the horizontal lines."""
    normals, lengths = detect_segment_normals(grey, face, equalize)
    candidate = np.abs(normals[:, 2]) < np.sin(max_tilt + _MARGIN)
    gravity, confidence, yaw, yaw_confidence, best = np.array([0.0, 0.0, 1.0]), 0.0, 0.0, 0.0, -1.0
    band = np.sin(np.radians(_REFINE_DEG[-1]))
    for hypothesis, vertical_score in _gravity_hypotheses(normals[candidate], lengths[candidate], max_tilt):
        vertical = np.abs(normals @ hypothesis) < band
        level = gravity_to_rotation(hypothesis)
        found_yaw, found_confidence, share = _estimate_yaw(normals[~vertical], lengths[~vertical], hypothesis, level)
        inlier = vertical & candidate
        # A wrong gravity bends the horizontal lines' directions and spreads their Manhattan peak;
        # a bundle of near-parallel normals (one wall's brick courses) fits many g: low spread.
        score = vertical_score * _spread(normals[inlier], lengths[inlier]) * np.exp(_SHARE_GAIN * share)
        if score > best:
            best, gravity, yaw, yaw_confidence = score, hypothesis, found_yaw, found_confidence
            confidence = _confidence(normals[inlier], lengths[inlier], lengths[candidate].sum())
    return _alignment(gravity, yaw, confidence, len(lengths), yaw_confidence)


def _alignment(gravity: NDArray, yaw: float, confidence: float, n_segments: int, yaw_confidence: float) -> Alignment:
    level = gravity_to_rotation(gravity)
    level.setflags(write=False)
    return Alignment(
        rotation=level,
        pitch_deg=float(np.degrees(np.arcsin(np.clip(-gravity[1], -1.0, 1.0)))),
        roll_deg=float(np.degrees(np.arcsin(np.clip(-gravity[0], -1.0, 1.0)))),
        yaw_deg=float(np.degrees(yaw)),
        confidence=confidence,
        n_segments=n_segments,
        yaw_confidence=yaw_confidence,
    )


def level_check(image: NDArray) -> Alignment | None:
    """The alignment of a panorama that is already level, found cheaply; None when it may not be.

    Segments come from the band around the horizon only (``segments.band_segment_normals``), and
    gravity is refined from +z (no random pairs): the near-vertical segments (``_LEVEL_CANDIDATE_DEG``)
    re-weighted over the widening-to-narrowing bands ``_LEVEL_BANDS_DEG``. The answer stands only
    when that gravity is within ``LEVEL_TILT_DEG`` of +z with ``LEVEL_CONFIDENCE``: a tilted or
    line-poor panorama gets None, and ``estimate_alignment`` then runs the full estimate. On
    synthetic rooms (512×1024) it accepted all upright ones, none tilted by 1° or more.

    Args:
        image: as ``estimate_alignment``'s.
    """
    normals, lengths = band_segment_normals(_grey(image))
    candidate = np.abs(normals[:, 2]) < np.sin(np.radians(_LEVEL_CANDIDATE_DEG))
    if np.count_nonzero(candidate) < 3:
        return None
    gravity = _refine(normals[candidate], lengths[candidate], np.array([0.0, 0.0, 1.0]), _LEVEL_BANDS_DEG)
    if gravity is None or np.degrees(np.arccos(min(gravity[2], 1.0))) > LEVEL_TILT_DEG:
        return None
    vertical = np.abs(normals @ gravity) < np.sin(np.radians(_REFINE_DEG[-1]))
    inlier = vertical & candidate
    confidence = _confidence(normals[inlier], lengths[inlier], lengths[candidate].sum())
    if confidence < LEVEL_CONFIDENCE:
        return None
    level = gravity_to_rotation(gravity)
    yaw, yaw_confidence, _ = _estimate_yaw(normals[~vertical], lengths[~vertical], gravity, level)
    return _alignment(gravity, yaw, confidence, len(lengths), yaw_confidence)


def _grey(image: NDArray) -> NDArray[np.uint8]:
    image = np.asarray(image)
    if image.ndim not in (2, 3) or image.shape[1] != 2 * image.shape[0] or image.shape[0] < 8:
        raise InvalidParameterError(f"panorama must be H × 2H (× 3) with H ≥ 8, got shape {image.shape}")
    if image.dtype != np.uint8:
        image = np.clip(np.nan_to_num(image.astype(np.float32)) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.shape[2] == 3 else image[..., 0]
    return np.ascontiguousarray(image)


def _gravity_hypotheses(normals: NDArray, weights: NDArray, max_tilt: float) -> list[tuple[NDArray, float]]:
    """Refined gravity hypotheses (3,) within the prior, each with its vertical score.

    Args:
        normals: (N, 3) great-circle normals of the candidate (vertical-ish) segments.
        weights: (N,) their lengths, radians.
        max_tilt: the prior, radians.

    Returns:
        Up to ``_HYPOTHESES`` (gravity, score): score = Σ w (1 − (n·g / sin 1°)²)₊.
    """
    if len(weights) < 3:
        return []
    refined = [_refine(normals, weights, g) for g in _ransac_gravity(normals, weights, max_tilt)]
    refined = [g for g in refined if g is not None and np.arccos(min(g[2], 1.0)) <= max_tilt + _MARGIN]
    band = np.sin(np.radians(_REFINE_DEG[-1]))
    return [(g, float(weights @ np.clip(1.0 - (normals @ g / band) ** 2, 0.0, None))) for g in refined]


def _refine(
    normals: NDArray, weights: NDArray, gravity: NDArray, bands_deg: tuple[float, ...] = _REFINE_DEG
) -> NDArray | None:
    """Tukey-reweighted least squares from ``gravity`` over the shrinking bands ``bands_deg``."""
    for band_deg in bands_deg:
        residual = np.abs(normals @ gravity) / np.sin(np.radians(band_deg))
        weight = weights * np.clip(1.0 - residual**2, 0.0, None) ** 2
        if np.count_nonzero(weight) < 3:
            return None
        gravity = _smallest_eigenvector(normals, weight)
    return gravity


def _ransac_gravity(normals: NDArray, weights: NDArray, max_tilt: float) -> list[NDArray]:
    """The ``_HYPOTHESES`` best-supported, mutually distinct g = n_a × n_b over random pairs (seeded)."""
    rng = np.random.default_rng(0)
    pairs = rng.choice(len(weights), size=(_PAIRS, 2), p=weights / weights.sum())
    g = np.cross(normals[pairs[:, 0]], normals[pairs[:, 1]])
    sine = np.linalg.norm(g, axis=1)
    ok = sine > np.sin(np.radians(5.0))
    g = g[ok] / sine[ok, None]
    g *= np.sign(g[:, 2:3] + 1e-300)
    g = g[g[:, 2] > np.cos(max_tilt)]
    residual = np.abs(normals @ g.T) / np.sin(np.radians(_VOTE_DEG))
    order = np.argsort(-(weights @ np.clip(1.0 - residual**2, 0.0, None)))
    best: list[NDArray] = []
    for candidate in g[order]:
        if all(candidate @ other < np.cos(np.radians(2.0)) for other in best):
            best.append(candidate)
        if len(best) == _HYPOTHESES:
            break
    return best


def _smallest_eigenvector(normals: NDArray, weights: NDArray) -> NDArray:
    """Unit g minimising Σ w (n·g)², with g_z ≥ 0."""
    scatter = (normals * weights[:, None]).T @ normals
    g = np.linalg.eigh(scatter)[1][:, 0]
    return g if g[2] >= 0 else -g


def _confidence(normals: NDArray, lengths: NDArray, candidate_length: float) -> float:
    """In [0, 1]: inlier share of the candidates' length × support (count) × spread of azimuths.

    The share is rescaled from ``_CHANCE_SHARE`` (0) to 0.5 (1): on noise images the best
    great-circle bundle holds 9–13 % of the candidates' length, on rooms 30–65 %.

    The spread is λ₂/λ₃ of the inliers' scatter Σ w n nᵀ: near 0 when all vertical lines share one
    azimuth (gravity then is free about it), 1 when they surround the camera evenly.
    """
    if len(lengths) < 3:
        return 0.0
    share = lengths.sum() / candidate_length
    support = min(1.0, len(lengths) / _FULL_SUPPORT)
    spread = _spread(normals, lengths)
    share_term = np.clip((share - _CHANCE_SHARE) / (0.5 - _CHANCE_SHARE), 0.0, 1.0)
    return float(np.clip(share_term * support * spread, 0.0, 1.0))


def _spread(normals: NDArray, lengths: NDArray) -> float:
    """min(1, 4 λ₂/λ₃) of Σ w n nᵀ over (N, 3) normals: 0 for parallel normals, 1 for well spread."""
    if len(lengths) < 3:
        return 0.0
    eig = np.linalg.eigvalsh((normals * lengths[:, None]).T @ normals)
    return float(min(1.0, 4.0 * eig[1] / max(eig[2], 1e-300)))


def _estimate_yaw(normals: NDArray, lengths: NDArray, gravity: NDArray, level: NDArray) -> tuple[float, float, float]:
    """(yaw radians in [−π/4, π/4), yaw confidence, raw share) from the non-vertical segments.

    The raw share (in [0, 1]) is the weight within ±``_YAW_BAND_DEG`` of the yaw, modulo 90°.
    """
    direction = np.cross(gravity, normals)
    sine = np.linalg.norm(direction, axis=1)
    keep = sine > np.sin(np.radians(10.0))
    if keep.sum() < 3:
        return 0.0, 0.0, 0.0
    d = (direction[keep] / sine[keep, None]) @ level.T
    weight = lengths[keep] * sine[keep] ** 2
    quad = 4.0 * np.arctan2(d[:, 0], d[:, 1])  # azimuth × 4: the Manhattan period becomes 2π
    bins = 180
    hist = np.bincount(((quad % (2 * np.pi)) / (2 * np.pi) * bins).astype(int) % bins, weight, bins)
    smooth = hist + np.roll(hist, 1) + np.roll(hist, -1)
    peak = (np.argmax(smooth) + 0.5) / bins * 2 * np.pi
    offset = np.angle(np.exp(1j * (quad - peak)))
    near = np.abs(offset) < 4 * np.radians(3.0)
    mean = peak + np.angle(np.sum(weight[near] * np.exp(1j * offset[near])))
    yaw = (np.angle(np.exp(1j * mean)) / 4.0 + np.pi / 4) % (np.pi / 2) - np.pi / 4
    in_band = np.abs(np.angle(np.exp(1j * (quad - 4 * yaw)))) < 4 * np.radians(_YAW_BAND_DEG)
    baseline = 2 * _YAW_BAND_DEG / 90.0
    raw = float(weight[in_band].sum() / weight.sum())
    support = min(1.0, in_band.sum() / _FULL_SUPPORT)
    confidence = float(np.clip((raw - baseline) / (0.5 - baseline), 0.0, 1.0) * support)
    return (float(yaw), confidence, raw) if confidence > 0 else (0.0, 0.0, raw)
