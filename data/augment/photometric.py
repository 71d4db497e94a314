"""Photometric augmentation: luminance jitter and RandAugment without geometric operations.

Seg2Reg trains with a modified RandAugment whose geometric operations (shear, translate,
rotate) are removed, since geometry is LayoutWarp's job. The operations here only change
pixel values, never where a pixel is. They are implemented with NumPy and OpenCV (no PIL);
the enhance-style operations follow PIL's definitions (blend with a degenerate image).

Every callable takes ``(LayoutSample or (H, W, 3) uint8 RGB image, rng)`` and returns the
same kind; the result depends only on the input and the rng state.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Sequence, TypeVar, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidImageError, InvalidParameterError

Image = NDArray[np.uint8]
ImageOrSample = TypeVar("ImageOrSample", bound=Union[LayoutSample, np.ndarray])

_LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114], dtype=np.float32)  # ITU-R 601, RGB order
_LEVELS = np.arange(256, dtype=np.float64)  # every uint8 value, for lookup tables
_SMOOTH_KERNEL = np.array([[1, 1, 1], [1, 5, 1], [1, 1, 1]], dtype=np.float32) / 13.0  # PIL's SMOOTH


def _to_uint8(values: NDArray[np.floating]) -> Image:
    return np.clip(np.rint(values), 0, 255).astype(np.uint8)


def _blend(degenerate: NDArray[np.floating], image: Image, factor: float) -> Image:
    """degenerate + factor · (image − degenerate): factor 0 gives the degenerate image, 1 the input."""
    return _to_uint8(degenerate + np.float32(factor) * (image.astype(np.float32) - degenerate))


def luma(image: Image) -> NDArray[np.float32]:
    """(H, W, 3) RGB uint8 → (H, W) float32 luma in [0, 255]."""
    return image.astype(np.float32) @ _LUMA_WEIGHTS


def adjust_saturation(image: Image, factor: float) -> Image:
    """Colour: blend with the grey image (0 → grey, 1 → unchanged, > 1 → more saturated)."""
    return _blend(luma(image)[..., None], image, factor)


def adjust_contrast(image: Image, factor: float) -> Image:
    """Contrast: blend with the mean grey level (0 → flat grey, > 1 → more contrast)."""
    return _blend(np.float32(luma(image).mean()), image, factor)


def adjust_brightness(image: Image, factor: float) -> Image:
    """Brightness: scale every value by ``factor`` (0 → black)."""
    return cv2.LUT(image, _to_uint8(_LEVELS * factor))


def adjust_sharpness(image: Image, factor: float) -> Image:
    """Sharpness: blend with a smoothed copy (0 → smoothed, > 1 → sharpened)."""
    smoothed = cv2.filter2D(image.astype(np.float32), -1, _SMOOTH_KERNEL, borderType=cv2.BORDER_REFLECT)
    return _blend(smoothed, image, factor)


def posterize(image: Image, bits: int) -> Image:
    """Keep the ``bits`` (1–8) most significant bits of every value."""
    if not 1 <= bits <= 8:
        raise InvalidParameterError(f"posterize bits must be in 1..8, got {bits}")
    return image & np.uint8((0xFF << (8 - bits)) & 0xFF)


def solarize(image: Image, threshold: int) -> Image:
    """Invert (255 − value) every value ≥ ``threshold``."""
    return cv2.LUT(image, np.where(_LEVELS >= threshold, 255 - _LEVELS, _LEVELS).astype(np.uint8))


def equalize(image: Image) -> Image:
    """Histogram-equalise each channel."""
    return np.stack([cv2.equalizeHist(np.ascontiguousarray(image[..., c])) for c in range(3)], axis=-1)


def autocontrast(image: Image) -> Image:
    """Stretch each channel linearly so its minimum becomes 0 and its maximum 255."""
    channels = cv2.split(image)  # contiguous planes: much faster reductions than strided axes
    low = np.array([channel.min() for channel in channels], dtype=np.float64)
    high = np.array([channel.max() for channel in channels], dtype=np.float64)
    span = np.where(high > low, high - low, 1.0)
    stretched = _to_uint8((_LEVELS[:, None] - low) * (255.0 / span))  # (256, 3): one table per channel
    tables = np.where(high > low, stretched, _LEVELS[:, None].astype(np.uint8))
    return cv2.LUT(image, np.ascontiguousarray(tables.reshape(1, 256, 3)))


def add_noise(image: Image, sigma: float, rng: np.random.Generator) -> Image:
    """Add i.i.d. Gaussian noise of standard deviation ``sigma`` (grey levels)."""
    noise = rng.standard_normal(image.shape, dtype=np.float32) * np.float32(sigma)
    return _to_uint8(image.astype(np.float32) + noise)


def gaussian_blur(image: Image, sigma_px: float) -> Image:
    """Gaussian blur of standard deviation ``sigma_px`` pixels (0 → unchanged copy)."""
    if sigma_px <= 0:
        return image.copy()
    return cv2.GaussianBlur(image, (0, 0), sigmaX=float(sigma_px), borderType=cv2.BORDER_REFLECT)


def jpeg_compress(image: Image, quality: int) -> Image:
    """Encode as JPEG at ``quality`` (1–100) and decode again."""
    ok, encoded = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise InvalidImageError("JPEG encoding failed")
    return cv2.cvtColor(cv2.imdecode(encoded, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def gamma_gain(image: Image, gamma: float, gain: float) -> Image:
    """Tone curve 255 · gain · (value / 255)^gamma applied to every channel alike."""
    return cv2.LUT(image, _to_uint8(255.0 * gain * (_LEVELS / 255.0) ** gamma))


def _signed_factor(level: float, rng: np.random.Generator) -> float:
    """Enhancement factor 1 ± 0.9 · level, the sign drawn at random (RandAugment convention)."""
    return 1.0 + (0.9 * level if rng.random() < 0.5 else -0.9 * level)


RandAugmentOp = Callable[[Image, float, np.random.Generator], Image]
"""An operation ``(image, level in [0, 1], rng) -> image``."""

RANDAUGMENT_OPS: dict[str, RandAugmentOp] = {
    "color": lambda im, level, rng: adjust_saturation(im, _signed_factor(level, rng)),
    "contrast": lambda im, level, rng: adjust_contrast(im, _signed_factor(level, rng)),
    "brightness": lambda im, level, rng: adjust_brightness(im, _signed_factor(level, rng)),
    "sharpness": lambda im, level, rng: adjust_sharpness(im, _signed_factor(level, rng)),
    "posterize": lambda im, level, rng: posterize(im, 8 - int(round(4 * level))),
    "solarize": lambda im, level, rng: solarize(im, 256 - int(round(128 * level))),
    "equalize": lambda im, level, rng: equalize(im),
    "autocontrast": lambda im, level, rng: autocontrast(im),
    "noise": lambda im, level, rng: add_noise(im, 20.0 * level, rng),
    "blur": lambda im, level, rng: gaussian_blur(im, 2.0 * level),
    "jpeg": lambda im, level, rng: jpeg_compress(im, 95 - int(round(75 * level))),
}
"""The modified RandAugment: photometric operations only. Levels map to strengths as:
factor 1 ± 0.9·level (colour, contrast, brightness, sharpness), 8 → 4 bits (posterize),
threshold 256 → 128 (solarize), noise σ 0 → 20, blur σ 0 → 2 px, JPEG quality 95 → 20."""

MAX_MAGNITUDE = 10.0
"""RandAugment's magnitude scale: magnitude M maps to level M / 10."""


def _check_image(image: np.ndarray) -> None:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise InvalidImageError("photometric augmentation needs an (H, W, 3) uint8 RGB image")


def _apply(target: ImageOrSample, change: Callable[[Image], Image]) -> ImageOrSample:
    if isinstance(target, LayoutSample):
        return dataclasses.replace(target, image=change(target.image))
    _check_image(target)
    return change(target)


@dataclass(frozen=True)
class LuminanceJitter:
    """Random global tone change: gamma log-uniform in ``gamma_range``, gain uniform in ``gain_range``."""

    gamma_range: tuple[float, float] = (0.67, 1.5)
    gain_range: tuple[float, float] = (0.8, 1.2)

    def __post_init__(self) -> None:
        for name in ("gamma_range", "gain_range"):
            low, high = getattr(self, name)
            if not 0.0 < low <= high:
                raise InvalidParameterError(f"{name} must satisfy 0 < low ≤ high, got {(low, high)}")

    def __call__(self, target: ImageOrSample, rng: np.random.Generator) -> ImageOrSample:
        gamma = float(np.exp(rng.uniform(*np.log(self.gamma_range))))
        gain = float(rng.uniform(*self.gain_range))
        return _apply(target, lambda image: gamma_gain(image, gamma, gain))


@dataclass(frozen=True)
class RandAugment:
    """Apply ``n_ops`` operations drawn with replacement from ``ops``, each at level magnitude / 10.

    Attributes:
        n_ops: operations per call (N of RandAugment).
        magnitude: strength on RandAugment's 0–10 scale (M).
        ops: names from ``RANDAUGMENT_OPS`` to draw from (default: all).
    """

    n_ops: int = 2
    magnitude: float = 9.0
    ops: Sequence[str] = tuple(RANDAUGMENT_OPS)

    def __post_init__(self) -> None:
        if self.n_ops < 0:
            raise InvalidParameterError(f"n_ops must be ≥ 0, got {self.n_ops}")
        if not 0.0 <= self.magnitude <= MAX_MAGNITUDE:
            raise InvalidParameterError(f"magnitude must be in [0, {MAX_MAGNITUDE}], got {self.magnitude}")
        unknown = sorted(set(self.ops) - set(RANDAUGMENT_OPS))
        if unknown or not self.ops:
            raise InvalidParameterError(
                f"unknown or empty RandAugment ops {unknown}; choose from {sorted(RANDAUGMENT_OPS)}"
            )
        object.__setattr__(self, "ops", tuple(self.ops))

    def __call__(self, target: ImageOrSample, rng: np.random.Generator) -> ImageOrSample:
        chosen = [self.ops[i] for i in rng.integers(len(self.ops), size=self.n_ops)]
        level = self.magnitude / MAX_MAGNITUDE

        def change(image: Image) -> Image:
            for name in chosen:
                image = RANDAUGMENT_OPS[name](image, level, rng)
            return image

        return _apply(target, change)
