"""From linear radiance to a photo: exposure, white balance, tone curve and camera defects."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.synth.config import SynthConfig

_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


def develop(rng: np.random.Generator, radiance: NDArray[np.float32], config: SynthConfig) -> NDArray[np.uint8]:
    """Expose, white-balance, tone-map and degrade a linear (H, W, 3) float32 render.

    Returns:
        (H, W, 3) uint8 sRGB-like photo.
    """
    height = radiance.shape[0]
    effects = config.camera_effects
    key = float(np.percentile(radiance[::4, ::4] @ _LUMA, 55)) + 1e-6
    target = rng.uniform(0.24, 0.42) * (2.0 ** rng.uniform(*config.exposure_ev) if effects else 1.0)
    grey_world = radiance[::8, ::8].reshape(-1, 3).mean(axis=0) + 1e-6
    balance = (grey_world.mean() / grey_world) ** rng.uniform(0.55, 1.0)
    if effects:
        balance = balance * (1.0 + rng.normal(0.0, config.white_balance_jitter, 3))
    gain = (balance * (target / key)).astype(np.float32)[None, None, :]
    if effects:
        rows = np.linspace(-1.0, 1.0, height, dtype=np.float32)[:, None, None]
        gain = gain * (np.float32(1.0) - np.float32(rng.uniform(*config.vignetting)) * rows**4)
    exposed = radiance * gain
    exposed += _bloom(exposed, rng.uniform(0.05, 0.25))
    image = _tone_curve(exposed, rng.uniform(2.5, 8.0), rng.uniform(0.0, 0.6))
    if effects:
        image = _degrade(rng, image, config, height)
    return np.clip(image * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint8)


_TONE_LEVELS = 65536


def _tone_curve(exposed: NDArray[np.float32], white: float, contrast: float) -> NDArray[np.float32]:
    """Extended Reinhard (white point ``white``), gamma 1/2.2, then an S-curve blend of ``contrast``.

    Evaluated through a 16-bit table indexed by y = x / (1 + x), which maps [0, ∞) to [0, 1).
    """
    y = np.linspace(0.0, 1.0 - 1.0 / _TONE_LEVELS, _TONE_LEVELS)
    x = y / (1.0 - y)
    display = np.clip(x * (1.0 + x / white**2) / (1.0 + x), 0.0, 1.0) ** (1 / 2.2)
    display = display + contrast * (display * display * (3.0 - 2.0 * display) - display)
    table = display.astype(np.float32)
    index = (exposed / (np.float32(1.0) + exposed) * np.float32(_TONE_LEVELS - 1)).astype(np.uint16)
    return table[index]


def _bloom(exposed: NDArray[np.float32], strength: float) -> NDArray[np.float32]:
    """Glare around over-exposed windows and lamps: the clipped excess, blurred at 1/8 scale."""
    h, w = exposed.shape[:2]
    small = cv2.resize(exposed, (max(w // 8, 1), max(h // 8, 1)), interpolation=cv2.INTER_AREA)
    excess = np.clip(small - 1.0, 0.0, 8.0)
    glow = cv2.GaussianBlur(excess, (0, 0), max(h / 256.0, 0.8))
    return cv2.resize(glow, (w, h), interpolation=cv2.INTER_LINEAR) * np.float32(strength)


def _degrade(
    rng: np.random.Generator, image: NDArray[np.float32], config: SynthConfig, height: int
) -> NDArray[np.float32]:
    sigma = rng.uniform(*config.blur_sigma_px) * height / 512.0
    if sigma > 0.3:
        image = cv2.GaussianBlur(image, (0, 0), sigma)
    noise_sigma = np.float32(rng.uniform(*config.noise_sigma))
    h, w = image.shape[:2]
    luma_noise = rng.standard_normal((h, w), dtype=np.float32) * np.float32(0.8)
    chroma = rng.standard_normal((h // 2 + 1, w // 2 + 1, 3), dtype=np.float32) * np.float32(0.4)
    chroma = cv2.resize(chroma, (w, h), interpolation=cv2.INTER_LINEAR)
    noise = (chroma + luma_noise[..., None]) * noise_sigma
    return image + noise * (np.float32(0.5) + np.float32(0.5) * image)


def add_nadir_blob(rng: np.random.Generator, image: NDArray[np.uint8]) -> None:
    """In place: a dark, blurred, wavy band at the bottom rows, like the tripod mask of ZInD."""
    height, width = image.shape[:2]
    cols = np.arange(width, dtype=np.float32)
    phase = rng.uniform(0, 2 * np.pi, 3)
    reach = rng.uniform(0.03, 0.1) * height
    top = height - reach * (
        1
        + 0.25 * np.sin(2 * np.pi * cols / width * 2 + phase[0])
        + 0.15 * np.sin(2 * np.pi * cols / width * 5 + phase[1])
    )
    rows = np.arange(height, dtype=np.float32)[:, None]
    softness = rng.uniform(0.005, 0.02) * height + 1.0
    start = int(max(0, top.min() - 4 * softness))
    alpha = 1.0 / (1.0 + np.exp(-(rows[start:] - top[None, :]) / softness))
    colour = rng.uniform(8, 55) * (1 + 0.15 * rng.standard_normal((height - start, width), dtype=np.float32))
    band = image[start:].astype(np.float32)
    image[start:] = np.clip(band * (1 - alpha[..., None]) + (colour * alpha)[..., None], 0, 255).astype(np.uint8)


def add_black_band(rng: np.random.Generator, image: NDArray[np.uint8]) -> None:
    """In place: a cropped-capture black band at the top or the bottom (2–12 % of the rows)."""
    rows = int(rng.uniform(0.02, 0.12) * image.shape[0])
    if rng.random() < 0.5:
        image[:rows] = 0
    else:
        image[image.shape[0] - rows :] = 0


def jpeg_round_trip(rng: np.random.Generator, image: NDArray[np.uint8], quality: tuple[int, int]) -> NDArray[np.uint8]:
    """Encode and decode as JPEG at a random quality (RGB in, RGB out)."""
    ok, encoded = cv2.imencode(
        ".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(rng.integers(quality[0], quality[1] + 1))]
    )
    if not ok:
        raise RuntimeError("OpenCV could not JPEG-encode the synthetic image")
    return cv2.imdecode(encoded, cv2.IMREAD_COLOR)[..., ::-1].copy()
