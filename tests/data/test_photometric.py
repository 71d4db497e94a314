"""Photometric augmentation: each operation does what it claims; RandAugment is reproducible."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from seg2reg.data.augment import photometric as P
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidImageError, InvalidParameterError


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    """A smooth colourful gradient plus mild noise, values spanning 20..235 (64 × 128 RGB)."""
    rows, cols = np.mgrid[0:64, 0:128].astype(np.float32)
    base = np.stack([20 + 215 * cols / 127, 20 + 215 * rows / 63, 128 + 60 * np.sin(cols / 9)], axis=-1)
    noise = np.random.default_rng(0).normal(0, 4, base.shape)
    return np.clip(base + noise, 20, 235).astype(np.uint8)


def test_every_op_keeps_shape_dtype_and_is_deterministic(image):
    for name, op in P.RANDAUGMENT_OPS.items():
        first = op(image, 0.7, np.random.default_rng(3))
        second = op(image, 0.7, np.random.default_rng(3))
        assert first.shape == image.shape and first.dtype == np.uint8, name
        np.testing.assert_array_equal(first, second, err_msg=name)


def test_brightness_and_contrast(image):
    assert P.adjust_brightness(image, 1.3).mean() > image.mean() + 20
    assert P.adjust_brightness(image, 0.5).mean() == pytest.approx(image.mean() * 0.5, abs=0.6)
    assert P.adjust_contrast(image, 1.5).astype(float).std() > 1.3 * image.astype(float).std()
    flat = P.adjust_contrast(image, 0.0)
    assert np.ptp(flat) <= 1  # factor 0: every pixel becomes the mean grey level


def test_saturation_zero_is_grey_and_two_is_more_colourful(image):
    grey = P.adjust_saturation(image, 0.0)
    assert np.abs(grey[..., 0].astype(int) - grey[..., 2]).max() <= 1
    by_hand = 0.299 * image[..., 0] + 0.587 * image[..., 1] + 0.114 * image[..., 2]
    np.testing.assert_allclose(grey[..., 0], by_hand, atol=1)
    spread = lambda im: (im.max(axis=2).astype(float) - im.min(axis=2)).mean()  # noqa: E731
    assert spread(P.adjust_saturation(image, 2.0)) > 1.5 * spread(image)


def test_sharpness_changes_high_frequencies(image):
    laplacian_energy = lambda im: np.abs(cv2.Laplacian(im.astype(np.float32), cv2.CV_32F)).mean()  # noqa: E731
    assert laplacian_energy(P.adjust_sharpness(image, 2.0)) > 1.3 * laplacian_energy(image)
    assert laplacian_energy(P.adjust_sharpness(image, 0.0)) < 0.8 * laplacian_energy(image)


def test_posterize_solarize_by_hand(image):
    poster = P.posterize(image, 3)
    assert len(np.unique(poster)) <= 8 and len(np.unique(poster)) < len(np.unique(image))
    np.testing.assert_array_equal(poster, (image // 32) * 32)
    solar = P.solarize(image, 128)
    np.testing.assert_array_equal(solar[image >= 128], 255 - image[image >= 128])
    np.testing.assert_array_equal(solar[image < 128], image[image < 128])
    np.testing.assert_array_equal(P.solarize(image, 256), image)


def test_equalize_and_autocontrast_stretch_the_range(image):
    stretched = P.autocontrast(image)
    assert stretched.min(axis=(0, 1)).tolist() == [0, 0, 0] and stretched.max(axis=(0, 1)).tolist() == [255, 255, 255]
    low, high = image[..., 0].min(), image[..., 0].max()
    np.testing.assert_allclose(stretched[..., 0], (image[..., 0].astype(float) - low) * 255 / (high - low), atol=0.51)
    equalized = P.equalize(image)
    histogram = np.bincount(equalized[..., 1].ravel(), minlength=256)
    assert equalized[..., 1].max() == 255
    assert np.cumsum(histogram)[127] / histogram.sum() == pytest.approx(0.5, abs=0.06)  # half the pixels below mid-grey


def test_noise_blur_jpeg(image):
    noisy = P.add_noise(image, 10.0, np.random.default_rng(1))
    assert (noisy.astype(float) - image).std() == pytest.approx(10.0, rel=0.1)
    blurred = P.gaussian_blur(image, 2.0)
    assert (blurred.astype(float) - image).std() < 0.5 * (noisy.astype(float) - image).std()
    assert np.abs(np.diff(blurred.astype(float), axis=1)).mean() < np.abs(np.diff(image.astype(float), axis=1)).mean()
    low_quality, high_quality = P.jpeg_compress(image, 10), P.jpeg_compress(image, 95)
    assert np.abs(high_quality.astype(float) - image).mean() < np.abs(low_quality.astype(float) - image).mean()
    assert np.abs(high_quality.astype(float) - image).mean() < 4.0
    red = np.zeros((16, 32, 3), np.uint8)
    red[..., 0] = 230
    np.testing.assert_allclose(P.jpeg_compress(red, 50).reshape(-1, 3).mean(axis=0), [230, 0, 0], atol=3)


def test_gamma_gain_by_hand():
    ramp = np.repeat(np.arange(256, dtype=np.uint8)[None, :, None], 3, axis=2)  # (1, 256, 3)
    squared = np.rint(255 * (np.arange(256) / 255) ** 2)
    np.testing.assert_array_equal(P.gamma_gain(ramp, 2.0, 1.0)[0, :, 0], squared)
    np.testing.assert_array_equal(P.gamma_gain(ramp, 1.0, 0.5)[0, :, 2], np.rint(np.arange(256) * 0.5))


def test_luminance_jitter_and_randaugment_on_samples(image):
    sample = LayoutSample(image, np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]), 3.0, name="s")
    for augment in (P.LuminanceJitter(), P.RandAugment(n_ops=3, magnitude=8)):
        first, second = augment(sample, np.random.default_rng(9)), augment(sample, np.random.default_rng(9))
        assert isinstance(first, LayoutSample) and first.name == "s"
        np.testing.assert_array_equal(first.image, second.image)
        assert first.floor_polygon is sample.floor_polygon
        assert not np.array_equal(first.image, augment(sample, np.random.default_rng(10)).image)
        array = augment(image, np.random.default_rng(9))
        np.testing.assert_array_equal(array, first.image)


def test_randaugment_with_one_op_matches_the_op(image):
    augment = P.RandAugment(n_ops=1, magnitude=10, ops=["solarize"])
    np.testing.assert_array_equal(augment(image, np.random.default_rng(0)), P.solarize(image, 128))
    assert np.array_equal(P.RandAugment(n_ops=0)(image, np.random.default_rng(0)), image)


def test_bad_inputs_raise(image):
    with pytest.raises(InvalidImageError):
        P.RandAugment()(image.astype(np.float32), np.random.default_rng(0))
    with pytest.raises(InvalidParameterError):
        P.RandAugment(ops=["rotate"])
    with pytest.raises(InvalidParameterError):
        P.RandAugment(magnitude=11)
    with pytest.raises(InvalidParameterError):
        P.posterize(image, 0)
    with pytest.raises(InvalidParameterError):
        P.LuminanceJitter(gamma_range=(0.0, 1.0))
