"""Read an equirectangular panorama safely: byte cap, pixel cap and 2:1 check before decoding.

The pixel cap is enforced from the file header, before any pixel is decoded, so a small
file that expands to gigapixels ("decompression bomb") is refused cheaply. Dimensions are
read from the headers of the formats below; a file in any other format is refused with
``InvalidImageError`` even when OpenCV could decode it, because its size cannot be known
without decoding it:

    JPEG (SOFn marker), PNG (IHDR), WebP (VP8 / VP8L / VP8X), BMP (DIB header),
    TIFF (first IFD, classic TIFF only) and Netpbm (P1–P6, PF/Pf).

After decoding, the decoded shape is checked again (it must match the header). OpenCV's
own limit (environment variable ``OPENCV_IO_MAX_IMAGE_PIXELS``, read when cv2 is first
imported, default 2³⁰ pixels) stays in force as a backstop; an image it refuses is an
``InvalidImageError``.
EXIF orientation is ignored: a panorama is used as stored, so that the header's size is
the decoded size.
"""

from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.errors import ImageTooLargeError, InvalidImageError, InvalidParameterError

ImageSource = Union[str, os.PathLike, bytes]
"""A path to an image file, or the encoded file content."""

DEFAULT_MAX_BYTES = 64 * 1024 * 1024
"""Largest accepted encoded file, bytes (an 8K JPEG is typically 5–20 MB)."""

DEFAULT_MAX_PIXELS = 8192 * 4096
"""Largest accepted image, pixels (8K equirectangular; 100 MB once decoded to RGB)."""

DEFAULT_ASPECT_TOLERANCE = 0.01
"""Accepted relative deviation |W − 2H| / 2H of a panorama from 2:1."""

MIN_IMAGE_HEIGHT = 64
"""Smallest accepted panorama height, pixels (64×128): below it no wall line is resolvable and the
engine would return a room from a handful of pixels."""

_JPEG_REDUCTIONS = ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4), (2, cv2.IMREAD_REDUCED_COLOR_2))
_DECODE_FLAGS = cv2.IMREAD_IGNORE_ORIENTATION


@dataclass(frozen=True)
class ImageLimits:
    """What ``read_image`` accepts.

    Attributes:
        max_bytes: largest encoded size, bytes.
        max_pixels: largest H·W, pixels, checked on the header before decoding.
        aspect_tolerance: accepted |W − 2H| / 2H.
    """

    max_bytes: int = DEFAULT_MAX_BYTES
    max_pixels: int = DEFAULT_MAX_PIXELS
    aspect_tolerance: float = DEFAULT_ASPECT_TOLERANCE

    def __post_init__(self) -> None:
        if self.max_bytes <= 0 or self.max_pixels <= 0 or not 0 <= self.aspect_tolerance < 1:
            raise InvalidParameterError(
                "image limits need max_bytes > 0, max_pixels > 0 and 0 ≤ aspect_tolerance < 1, "
                f"got {self.max_bytes}, {self.max_pixels}, {self.aspect_tolerance}"
            )


def read_image(
    source: ImageSource, limits: ImageLimits = ImageLimits(), *, min_height: Optional[int] = None
) -> NDArray[np.uint8]:
    """Read and validate an equirectangular panorama.

    Args:
        source: a file path, or the encoded bytes of an image file.
        limits: byte, pixel and aspect limits.
        min_height: when given, a JPEG larger than needed is decoded at 1/2, 1/4 or 1/8
            scale (libjpeg's DCT scaling) as long as it keeps at least this many rows.

    Returns:
        (H, W, 3) uint8 RGB, C-contiguous.

    Raises:
        ImageTooLargeError: above ``limits.max_bytes`` or ``limits.max_pixels``.
        InvalidImageError: missing file, unsupported format, undecodable, or not 2:1.
    """
    data, name = _read_bytes(source, limits.max_bytes)
    width, height = header_size(data, name)
    _check_size(width, height, limits, name)
    scale, flags = _jpeg_reduction(data, height, min_height)
    try:
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags | _DECODE_FLAGS)
    except cv2.error as exc:  # e.g. OpenCV's own OPENCV_IO_MAX_IMAGE_PIXELS limit
        raise InvalidImageError(f"{name}: OpenCV refused to decode the image: {exc.msg}") from exc
    if bgr is None:
        raise InvalidImageError(f"{name}: could not decode the image (corrupt or truncated file)")
    expected = (-(-height // scale), -(-width // scale))
    if bgr.shape[:2] != expected:
        raise InvalidImageError(f"{name}: decoded size {bgr.shape[:2]} contradicts its header {expected}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB, dst=bgr)  # in place: no second full-size buffer


def check_aspect(width: int, height: int, tolerance: float, name: str = "image") -> None:
    """Raise ``InvalidImageError`` unless W ≈ 2H within the relative ``tolerance``."""
    if height <= 0 or width <= 0:
        raise InvalidImageError(f"{name}: empty image ({width}×{height})")
    if abs(width - 2 * height) > tolerance * 2 * height:
        raise InvalidImageError(
            f"{name}: {width}×{height} is not a 2:1 equirectangular panorama (tolerance {tolerance:.1%})"
        )


def _check_size(width: int, height: int, limits: ImageLimits, name: str) -> None:
    if width * height > limits.max_pixels:
        raise ImageTooLargeError(
            f"{name}: {width}×{height} = {width * height} pixels exceeds the limit of {limits.max_pixels}"
        )
    check_aspect(width, height, limits.aspect_tolerance, name)
    check_min_height(height, name)


def check_min_height(height: int, name: str = "image") -> None:
    """Raise ``InvalidImageError`` for a panorama shorter than ``MIN_IMAGE_HEIGHT`` rows."""
    if height < MIN_IMAGE_HEIGHT:
        raise InvalidImageError(
            f"{name}: {height} rows is too small a panorama (at least {MIN_IMAGE_HEIGHT}×{2 * MIN_IMAGE_HEIGHT})"
        )


def decoded_bytes(data: bytes, limits: ImageLimits, min_height: Optional[int] = None) -> int:
    """Bytes that ``read_image(data, limits, min_height=min_height)`` will hold once decoded, from
    the header alone (the JPEG reduction included), after the same byte, pixel and shape checks.

    Raises:
        ImageTooLargeError, InvalidImageError: as ``read_image`` would, before any decoding.
    """
    if len(data) > limits.max_bytes:
        raise ImageTooLargeError(f"image: {len(data)} bytes exceeds the limit of {limits.max_bytes} bytes")
    if not data:
        raise InvalidImageError("image: empty file")
    width, height = header_size(data, "image")
    _check_size(width, height, limits, "image")
    scale, _ = _jpeg_reduction(data, height, min_height)
    return 3 * -(-height // scale) * -(-width // scale) + len(data)


def _read_bytes(source: ImageSource, max_bytes: int) -> tuple[bytes, str]:
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, name = bytes(source), "image"
    else:
        path = Path(source)
        name = str(path)
        if not path.is_file():
            raise InvalidImageError(f"{name}: no such file")
        if path.stat().st_size > max_bytes:
            raise ImageTooLargeError(f"{name}: file is larger than the limit of {max_bytes} bytes")
        data = path.read_bytes()
    if len(data) > max_bytes:
        raise ImageTooLargeError(f"{name}: {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    if not data:
        raise InvalidImageError(f"{name}: empty file")
    return data, name


def _jpeg_reduction(data: bytes, height: int, min_height: Optional[int]) -> tuple[int, int]:
    """(scale, imdecode flag) for decoding ``data`` as small as ``min_height`` allows."""
    if min_height is not None and data[:2] == b"\xff\xd8":
        for scale, flag in _JPEG_REDUCTIONS:
            if height // scale >= min_height:
                return scale, flag
    return 1, cv2.IMREAD_COLOR


def header_size(data: bytes, name: str = "image") -> tuple[int, int]:
    """(width, height) in pixels from the file header; refuses unknown formats (``InvalidImageError``)."""
    for magic, parser in _PARSERS:
        if data.startswith(magic):
            try:
                size = parser(data)
            except (struct.error, IndexError, ValueError):
                size = None
            if size is None or min(size) <= 0:
                raise InvalidImageError(f"{name}: malformed or truncated image header")
            return size
    raise InvalidImageError(f"{name}: unsupported image format (use JPEG, PNG, WebP, BMP, TIFF or PNM)")


def _png_size(data: bytes) -> Optional[tuple[int, int]]:
    if data[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", data[16:24])
    return width, height


_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_STANDALONE = frozenset(range(0xD0, 0xDA)) | {0x01}


def _jpeg_size(data: bytes) -> Optional[tuple[int, int]]:
    """Walk the JPEG marker segments to the first start-of-frame (SOFn) marker."""
    position = 2
    while position + 4 <= len(data):
        if data[position] != 0xFF:
            return None
        marker = data[position + 1]
        if marker == 0xFF:
            position += 1
            continue
        if marker in _JPEG_STANDALONE:
            position += 2
            continue
        (length,) = struct.unpack(">H", data[position + 2 : position + 4])
        if marker in _JPEG_SOF:
            height, width = struct.unpack(">HH", data[position + 5 : position + 9])
            return width, height
        if marker == 0xDA or length < 2:
            return None
        position += 2 + length
    return None


def _webp_size(data: bytes) -> Optional[tuple[int, int]]:
    if data[8:12] != b"WEBP":
        return None
    chunk = data[12:16]
    if chunk == b"VP8X":
        width = int.from_bytes(data[24:27], "little") + 1
        height = int.from_bytes(data[27:30], "little") + 1
        return width, height
    if chunk == b"VP8L" and data[20] == 0x2F:
        bits = int.from_bytes(data[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8 " and data[23:26] == b"\x9d\x01\x2a":
        width, height = struct.unpack("<HH", data[26:30])
        return width & 0x3FFF, height & 0x3FFF
    return None


def _bmp_size(data: bytes) -> Optional[tuple[int, int]]:
    (header_size,) = struct.unpack("<I", data[14:18])
    if header_size == 12:
        width, height = struct.unpack("<HH", data[18:22])
        return width, height
    width, height = struct.unpack("<ii", data[18:26])
    return width, abs(height)


def _tiff_size(data: bytes) -> Optional[tuple[int, int]]:
    """Image width/length tags (256/257) of the first IFD of a classic TIFF."""
    order = "<" if data[:2] == b"II" else ">"
    (ifd,) = struct.unpack(order + "I", data[4:8])
    (count,) = struct.unpack(order + "H", data[ifd : ifd + 2])
    tags: dict[int, int] = {}
    for entry in range(ifd + 2, ifd + 2 + 12 * count, 12):
        tag, kind = struct.unpack(order + "HH", data[entry : entry + 4])
        if tag in (256, 257):
            fmt = "H" if kind == 3 else "I"
            (tags[tag],) = struct.unpack(order + fmt, data[entry + 8 : entry + 8 + struct.calcsize(fmt)])
    if 256 not in tags or 257 not in tags:
        return None
    return tags[256], tags[257]


_PNM_HEADER = re.compile(rb"\A(?:P[1-6]|P[Ff])(?:\s+|#[^\n]*\n)+(\d+)(?:\s+|#[^\n]*\n)+(\d+)")


def _pnm_size(data: bytes) -> Optional[tuple[int, int]]:
    match = _PNM_HEADER.match(data[:4096])
    if match is None:
        return None
    return int(match.group(1)), int(match.group(2))


_PARSERS: tuple[tuple[bytes, Callable[[bytes], Optional[tuple[int, int]]]], ...] = (
    (b"\x89PNG\r\n\x1a\n", _png_size),
    (b"\xff\xd8", _jpeg_size),
    (b"RIFF", _webp_size),
    (b"BM", _bmp_size),
    (b"II*\x00", _tiff_size),
    (b"MM\x00*", _tiff_size),
    *((magic, _pnm_size) for magic in (b"P1", b"P2", b"P3", b"P4", b"P5", b"P6", b"PF", b"Pf")),
)
