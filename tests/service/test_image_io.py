"""``read_image``: format, limits checked on Pillow's header parse before decoding, 2:1 check, RGB output."""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from seg2reg.service.core.errors import ImageTooLargeError, InvalidImageError, InvalidParameterError
from seg2reg.service.runtime.image_formats import KNOWN_FORMATS, file_size, probe
from seg2reg.service.runtime.image_io import (
    OPENCV_PIXEL_LIMIT_VARIABLE,
    ImageLimits,
    check_aspect,
    decode_cost,
    decoded_bytes,
    opencv_pixel_limit_env,
    read_image,
)
from tests.service.oracle_model import encode_image, random_panorama

HEADER_FORMATS = [".png", ".jpg", ".webp", ".bmp", ".tiff", ".ppm"]
OPTIONAL = {".bmp": "BMP", ".tiff": "TIFF", ".ppm": "PNM"}
EVERY_FORMAT = ImageLimits(formats=KNOWN_FORMATS)


@pytest.mark.parametrize("extension", HEADER_FORMATS)
def test_pixel_cap_is_read_from_each_supported_header(extension: str) -> None:
    data = encode_image(random_panorama(64), extension)
    pixels = 64 * 128
    image = read_image(data, ImageLimits(max_pixels=pixels, formats=KNOWN_FORMATS))
    assert image.shape == (64, 128, 3) and image.dtype == np.uint8
    with pytest.raises(ImageTooLargeError, match=f"128×64 = {pixels} pixels"):
        read_image(data, ImageLimits(max_pixels=pixels - 1, formats=KNOWN_FORMATS))


@pytest.mark.parametrize("extension", sorted(OPTIONAL))
def test_tiff_bmp_and_pnm_need_the_setting(extension: str) -> None:
    data = encode_image(random_panorama(64), extension)
    with pytest.raises(InvalidImageError, match=f"{OPTIONAL[extension]} images are not accepted here"):
        read_image(data)
    formats = frozenset({"JPEG", OPTIONAL[extension]})
    assert read_image(data, ImageLimits(formats=formats)).shape == (64, 128, 3)


def test_unknown_format_names_are_refused() -> None:
    with pytest.raises(InvalidParameterError, match="image formats must be some of"):
        ImageLimits(formats=frozenset({"GIF"}))


def test_lossless_webp_header_gives_its_size() -> None:
    rgb = random_panorama(20)
    ok, buffer = cv2.imencode(".webp", rgb, [cv2.IMWRITE_WEBP_QUALITY, 101])
    assert ok and buffer[12:16].tobytes() == b"VP8L"
    with pytest.raises(ImageTooLargeError, match="40×20"):
        read_image(buffer.tobytes(), ImageLimits(max_pixels=799))


def _patched_png(width: int, height: int) -> bytes:
    data = bytearray(encode_image(random_panorama(8)))
    data[16:24] = struct.pack(">II", width, height)
    data[29:33] = struct.pack(">I", zlib.crc32(data[12:29]))  # a consistent chunk: Pillow checks the CRC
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
    image = read_image(grey, EVERY_FORMAT)
    assert image.shape == (64, 128, 3) and image[0, 5, 0] == 5
    with pytest.raises(ImageTooLargeError, match="128×64"):
        read_image(grey, ImageLimits(max_pixels=1000, formats=KNOWN_FORMATS))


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
    pixels = data.index(b"IDAT") + 4
    with pytest.raises(InvalidImageError, match="could not decode"):
        read_image(data[: pixels + 16] + bytes(len(data) - pixels - 16))
    with pytest.raises(InvalidImageError, match="malformed or truncated image header"):
        read_image(data[:33] + bytes(len(data) - 33))  # the chunk after IHDR is no chunk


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


@pytest.mark.parametrize("fmt", ["JPEG", "WEBP", "PNG"])
def test_a_panorama_stored_on_its_side_with_an_exif_turn_is_refused_saying_so(fmt: str) -> None:
    stored = Image.fromarray(np.zeros((128, 64, 3), dtype=np.uint8))
    exif = Image.Exif()
    exif[0x0112] = 6  # rotate 90° clockwise to display: shown 128×64, a 2:1 panorama
    turned, plain = io.BytesIO(), io.BytesIO()
    stored.save(turned, fmt, exif=exif.tobytes())
    stored.save(plain, fmt)
    assert probe(turned.getvalue()).orientation == 6
    with pytest.raises(InvalidImageError, match="stored as 64×128, which its EXIF orientation tag turns to 128×64"):
        read_image(turned.getvalue())
    with pytest.raises(InvalidImageError, match="stored as 64×128"):
        decoded_bytes(turned.getvalue(), ImageLimits())
    with pytest.raises(InvalidImageError, match="64×128 is not a 2:1 equirectangular panorama"):
        read_image(plain.getvalue())


def test_an_unreadable_exif_block_counts_as_no_orientation() -> None:
    data = bytearray(encode_image(random_panorama(64), ".jpg"))
    app1 = b"Exif\x00\x00" + b"\xff" * 12
    segment = b"\xff\xe1" + (len(app1) + 2).to_bytes(2, "big") + app1
    data[2:2] = segment
    assert probe(bytes(data)).orientation == 1
    assert read_image(bytes(data)).shape == (64, 128, 3)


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


def test_a_pipe_or_a_folder_is_not_read_as_an_image(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "pipe.jpg")  # reading it would wait for a writer forever
    (tmp_path / "folder.jpg").mkdir()
    for name in ("pipe.jpg", "folder.jpg"):
        with pytest.raises(InvalidImageError, match="not a regular file"):
            read_image(tmp_path / name)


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
        "from seg2reg.service.core.errors import InvalidImageError\n"
        "from seg2reg.service.runtime.image_io import read_image\n"
        "ok, png = cv2.imencode('.png', np.zeros((64, 128, 3), np.uint8))\n"
        "try:\n"
        "    read_image(png.tobytes())\n"
        "except InvalidImageError as exc:\n"
        "    print(exc.code, 'the decoder refused' in exc.message, 'OpenCV' in exc.message)\n"
    )
    env = {**os.environ, "OPENCV_IO_MAX_IMAGE_PIXELS": "100"}
    result = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60)
    assert result.stdout.strip() == "invalid_image True False", result.stderr


@pytest.mark.parametrize(("height", "accepted"), [(63, False), (64, True)])
def test_panoramas_need_64_rows(height: int, accepted: bool) -> None:
    data = encode_image(random_panorama(height))
    if accepted:
        assert read_image(data).shape == (64, 128, 3)
    else:
        with pytest.raises(InvalidImageError, match="63 rows is too small a panorama"):
            read_image(data)


def _tiff(*sizes: tuple[int, int]) -> bytes:
    """A little-endian 8-bit grey TIFF whose IFD lists ImageWidth/ImageLength once per ``sizes``."""
    entries = []
    for width, height in sizes:
        entries += [(256, 4, width), (257, 4, height)]
    entries += [(258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 8), (277, 3, 1), (278, 4, 1 << 16), (279, 4, 16)]
    ifd = struct.pack("<H", len(entries)) + b"".join(struct.pack("<HHII", t, k, 1, v) for t, k, v in entries)
    return b"II*\x00" + struct.pack("<I", 24) + bytes(16) + ifd + bytes(4)


def test_duplicated_tiff_size_tags_count_as_the_decoder_reads_them() -> None:
    # libtiff keeps the first of duplicated tags: 44000×22000 (5.6 GB to decode), not the last 1024×512.
    limits = ImageLimits(formats=frozenset({"TIFF"}))
    with pytest.raises(ImageTooLargeError, match="44000×22000"):
        read_image(_tiff((44000, 22000), (1024, 512)), limits)
    with pytest.raises(ImageTooLargeError, match="44000×22000"):
        decoded_bytes(_tiff((44000, 22000), (1024, 512)), limits)
    assert probe(_tiff((1024, 512), (44000, 22000)), limits.formats).width == 1024


def _jpeg(height: int, *params: int) -> bytes:
    smooth = cv2.resize(random_panorama(8), (2 * height, height), interpolation=cv2.INTER_LINEAR)
    ok, buffer = cv2.imencode(".jpg", smooth, list(params))
    assert ok
    return buffer.tobytes()


PROGRESSIVE_444 = (cv2.IMWRITE_JPEG_PROGRESSIVE, 1, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, 0x111111)


def test_a_progressive_jpeg_is_charged_its_full_size_coefficients() -> None:
    # 1024×2048 at 4:4:4: 128×256 blocks of 64 two-byte coefficients for each of 3 components,
    # held whatever the DCT reduction; the reduced output (1/8: 128×256) twice (OpenCV's copy), and
    # libjpeg's row buffers of 64 bytes a column.
    coefficients = 3 * 128 * 256 * 64 * 2
    output = 2 * 3 * 128 * 256
    rows = 64 * 2048
    progressive = _jpeg(1024, *PROGRESSIVE_444)
    assert probe(progressive).buffered
    assert decoded_bytes(progressive, ImageLimits(), 128) == coefficients + output + rows + len(progressive)
    baseline = _jpeg(1024, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, 0x111111)
    assert not probe(baseline).buffered
    assert decoded_bytes(baseline, ImageLimits(), 128) == output + rows + len(baseline)


def test_an_exif_thumbnail_does_not_make_a_baseline_jpeg_dear() -> None:
    # The thumbnail's own start-of-scan lies inside APP1, whose length the marker walk skips.
    thumbnail = _jpeg(64)
    main = _jpeg(256)
    app1 = b"Exif\x00\x00" + thumbnail
    data = main[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + main[2:]
    assert probe(data).width == 512 and not probe(data).buffered
    assert read_image(data).shape == (256, 512, 3)


def test_the_measured_decode_peak_stays_within_the_charge(tmp_path: Path) -> None:
    # What bench/bench_decode_memory.py measures, on one progressive 4:4:4 JPEG, in a fresh process
    # (after a small one, so that the codec's code and tables are in place).
    (tmp_path / "small.jpg").write_bytes(_jpeg(64, *PROGRESSIVE_444))
    script = (
        "import sys\n"
        "from seg2reg.service.runtime.image_io import read_image\n"
        "def kib(field):\n"
        "    return next(int(l.split()[1]) for l in open('/proc/self/status') if l.startswith(field))\n"
        "data = sys.stdin.buffer.read()\n"
        f"read_image({str(tmp_path / 'small.jpg')!r})\n"
        "open('/proc/self/clear_refs', 'w').write('5')\n"
        "before = kib('VmRSS:')\n"
        "read_image(data, min_height=128)\n"
        "print(1024 * (kib('VmHWM:') - before))\n"
    )
    data = _jpeg(1024, *PROGRESSIVE_444)
    result = subprocess.run([sys.executable, "-c", script], input=data, capture_output=True, timeout=120)
    peak = int(result.stdout)
    charge = decode_cost(probe(data), 8)
    assert 0.7 * charge <= peak <= 1.1 * charge, (peak, charge)


@pytest.mark.parametrize("fmt", ["PNG", "WEBP"])
def test_animated_images_are_refused(fmt: str) -> None:
    frames = [Image.fromarray(random_panorama(64, seed)) for seed in range(2)]
    out = io.BytesIO()
    frames[0].save(out, fmt, save_all=True, append_images=frames[1:])
    with pytest.raises(InvalidImageError, match=f"an animated {fmt} is not a panorama"):
        read_image(out.getvalue())


def test_the_worker_environment_makes_opencv_refuse_above_the_cap(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(OPENCV_PIXEL_LIMIT_VARIABLE, raising=False)
    assert opencv_pixel_limit_env(5000) == {OPENCV_PIXEL_LIMIT_VARIABLE: "5000"}
    monkeypatch.setenv(OPENCV_PIXEL_LIMIT_VARIABLE, "300")
    assert opencv_pixel_limit_env(5000) == {OPENCV_PIXEL_LIMIT_VARIABLE: "300"}  # a lower one is kept
    script = (
        "import sys\n"
        "from seg2reg.service.core.errors import InvalidImageError\n"
        "from seg2reg.service.runtime.image_io import read_image\n"
        "try:\n"
        "    read_image(sys.stdin.buffer.read())\n"
        "except InvalidImageError as exc:\n"
        "    print(exc.message)\n"
    )
    env = {**os.environ, **opencv_pixel_limit_env(64 * 128 - 1)}
    png = encode_image(random_panorama(64))
    result = subprocess.run([sys.executable, "-c", script], input=png, env=env, capture_output=True, timeout=60)
    assert b"the decoder refused the image" in result.stdout, result.stderr


def test_a_tiff_file_size_is_read_from_its_header_only(tmp_path: Path) -> None:
    path = tmp_path / "big.tiff"
    path.write_bytes(_tiff((44000, 22000)))  # its pixels are absent: only the header can say this
    assert file_size(path) == (44000, 22000)
