"""``read_image``: limits checked on the header before decoding, 2:1 check, RGB output."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.service.errors import ImageTooLargeError, InvalidImageError, InvalidParameterError
from seg2reg.service.image_io import ImageLimits, check_aspect, read_image
from tests.service.oracle_model import encode_image, random_panorama

HEADER_FORMATS = [".png", ".jpg", ".webp", ".bmp", ".tiff", ".ppm"]


@pytest.mark.parametrize("extension", HEADER_FORMATS)
def test_pixel_cap_is_read_from_each_supported_header(extension: str) -> None:
    data = encode_image(random_panorama(64), extension)
    pixels = 64 * 128
    image = read_image(data, ImageLimits(max_pixels=pixels))
    assert image.shape == (64, 128, 3) and image.dtype == np.uint8
    with pytest.raises(ImageTooLargeError, match=f"128×64 = {pixels} pixels"):
        read_image(data, ImageLimits(max_pixels=pixels - 1))


def test_lossless_webp_header_gives_its_size() -> None:
    rgb = random_panorama(20)
    ok, buffer = cv2.imencode(".webp", rgb, [cv2.IMWRITE_WEBP_QUALITY, 101])
    assert ok and buffer[12:16].tobytes() == b"VP8L"
    with pytest.raises(ImageTooLargeError, match="40×20"):
        read_image(buffer.tobytes(), ImageLimits(max_pixels=799))


def _patched_png(width: int, height: int) -> bytes:
    data = bytearray(encode_image(random_panorama(8)))
    data[16:24] = struct.pack(">II", width, height)
    return bytes(data)


def _patched_jpeg(width: int, height: int) -> bytes:
    data = bytearray(encode_image(random_panorama(8), ".jpg"))
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


@pytest.mark.parametrize("forge", [_patched_png, _patched_jpeg])
def test_a_bomb_header_is_refused_without_decoding(forge) -> None:  # type: ignore[no-untyped-def]
    # The body is an 8×16 image: decoding it would fail, so a size error proves the header decided.
    with pytest.raises(ImageTooLargeError, match="60000×30000"):
        read_image(forge(60000, 30000))


def test_a_real_decompression_bomb_is_refused() -> None:
    bomb = encode_image(np.zeros((2000, 4000, 3), dtype=np.uint8))
    assert len(bomb) < 100_000
    with pytest.raises(ImageTooLargeError):
        read_image(bomb, ImageLimits(max_pixels=1_000_000))


def test_netpbm_header_comments_are_skipped() -> None:
    grey = b"P5\n# written by hand\n128 # width\n64\n255\n" + bytes(range(256)) * 4 + bytes(128 * 64 - 1024)
    image = read_image(grey)
    assert image.shape == (64, 128, 3) and image[0, 5, 0] == 5
    with pytest.raises(ImageTooLargeError, match="128×64"):
        read_image(grey, ImageLimits(max_pixels=1000))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"GIF89a" + bytes(64), "unsupported image format"),
        (b"plain text, not an image", "unsupported image format"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "malformed or truncated image header"),
        (b"\xff\xd8\xff\xe0\x00\x10JFIF", "malformed or truncated image header"),
        (b"", "empty file"),
    ],
)
def test_unusable_bytes_are_invalid_images(data: bytes, message: str) -> None:
    with pytest.raises(InvalidImageError, match=message):
        read_image(data)


def test_a_corrupt_body_is_an_invalid_image() -> None:
    data = encode_image(random_panorama(64))
    with pytest.raises(InvalidImageError, match="could not decode"):
        read_image(data[:33] + bytes(len(data) - 33))


@pytest.mark.parametrize(
    ("height", "width", "accepted"),
    [(100, 200, True), (100, 202, True), (100, 203, False), (100, 198, True), (100, 197, False), (100, 100, False)],
)
def test_aspect_tolerance_is_relative_to_2h(height: int, width: int, accepted: bool) -> None:
    data = encode_image(np.zeros((height, width, 3), dtype=np.uint8))
    if accepted:
        assert read_image(data).shape == (height, width, 3)
    else:
        with pytest.raises(InvalidImageError, match=f"{width}×{height} is not a 2:1"):
            read_image(data)


def test_aspect_tolerance_is_configurable() -> None:
    data = encode_image(np.zeros((100, 210, 3), dtype=np.uint8))
    assert read_image(data, ImageLimits(aspect_tolerance=0.05)).shape == (100, 210, 3)
    with pytest.raises(InvalidImageError):
        check_aspect(210, 100, 0.049)


def test_byte_cap_applies_to_bytes_and_files(tmp_path: Path) -> None:
    data = encode_image(random_panorama(64))
    path = tmp_path / "pano.png"
    path.write_bytes(data)
    assert read_image(path, ImageLimits(max_bytes=len(data))).shape == (64, 128, 3)
    for source in (data, path, str(path)):
        with pytest.raises(ImageTooLargeError, match=f"limit of {len(data) - 1} bytes"):
            read_image(source, ImageLimits(max_bytes=len(data) - 1))


def test_a_missing_file_is_an_invalid_image(tmp_path: Path) -> None:
    with pytest.raises(InvalidImageError, match="no such file"):
        read_image(tmp_path / "absent.jpg")


def test_output_is_rgb_in_the_stored_orientation() -> None:
    rgb = np.zeros((64, 128, 3), dtype=np.uint8)
    rgb[:, :64] = (255, 0, 0)  # left half red
    rgb[:, 64:] = (0, 0, 255)  # right half blue
    image = read_image(encode_image(rgb))
    np.testing.assert_array_equal(image, rgb)
    assert image.flags.c_contiguous


def test_grey_and_16_bit_images_become_8_bit_rgb() -> None:
    grey16 = np.full((64, 128), 65535, dtype=np.uint16)
    ok, buffer = cv2.imencode(".png", grey16)
    assert ok
    np.testing.assert_array_equal(read_image(buffer.tobytes()), np.full((64, 128, 3), 255, np.uint8))


@pytest.mark.parametrize(("min_height", "rows"), [(None, 256), (200, 256), (128, 128), (64, 64), (32, 32), (16, 32)])
def test_large_jpegs_decode_at_reduced_scale(min_height: int, rows: int) -> None:
    smooth = cv2.resize(random_panorama(8), (512, 256), interpolation=cv2.INTER_CUBIC)
    data = encode_image(smooth, ".jpg")
    image = read_image(data, min_height=min_height)
    assert image.shape == (rows, 2 * rows, 3)
    reference = cv2.resize(read_image(data), (2 * rows, rows), interpolation=cv2.INTER_AREA)
    assert np.abs(image.astype(float) - reference).mean() < 4.0


def test_min_height_does_not_change_other_formats() -> None:
    assert read_image(encode_image(random_panorama(64)), min_height=8).shape == (64, 128, 3)


def test_invalid_limits_are_refused() -> None:
    with pytest.raises(InvalidParameterError):
        ImageLimits(max_pixels=0)
    with pytest.raises(InvalidParameterError):
        ImageLimits(aspect_tolerance=1.5)


def test_opencvs_own_pixel_limit_is_an_invalid_image() -> None:
    # OpenCV reads OPENCV_IO_MAX_IMAGE_PIXELS once, at import: check it in a fresh process.
    script = (
        "import numpy as np, cv2\n"
        "from seg2reg.service.errors import InvalidImageError\n"
        "from seg2reg.service.image_io import read_image\n"
        "ok, png = cv2.imencode('.png', np.zeros((64, 128, 3), np.uint8))\n"
        "try:\n"
        "    read_image(png.tobytes())\n"
        "except InvalidImageError as exc:\n"
        "    print(exc.code, 'OpenCV refused' in exc.message)\n"
    )
    env = {**os.environ, "OPENCV_IO_MAX_IMAGE_PIXELS": "100"}
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "invalid_image True", result.stderr


@pytest.mark.parametrize(("height", "accepted"), [(63, False), (64, True)])
def test_panoramas_need_64_rows(height: int, accepted: bool) -> None:
    data = encode_image(random_panorama(height))
    if accepted:
        assert read_image(data).shape == (64, 128, 3)
    else:
        with pytest.raises(InvalidImageError, match="63 rows is too small a panorama"):
            read_image(data)
