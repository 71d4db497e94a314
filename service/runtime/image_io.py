"""Read an equirectangular panorama safely: byte cap, format, pixel cap and 2:1 check before decoding.

**One view of the size.** The dimensions come from Pillow's header parse (``image_formats.probe``:
no pixel is decoded), the same libraries' view that the decoders take. The pixel cap is checked
on that size, so a small file that expands to gigapixels ("decompression bomb") is refused
cheaply. Then OpenCV decodes; the decoded shape is checked against the header, and OpenCV's own
pixel limit (``OPENCV_IO_MAX_IMAGE_PIXELS``, read once when cv2 is imported) is the decoder
refusing before it allocates: the service's inference workers start with it set to the service's
pixel cap (``opencv_pixel_limit_env``), so that even a header the two libraries read differently
cannot make a worker allocate more than the cap. Which formats are accepted is
``image_formats``' (``ImageLimits.formats``).

**What a decode costs** (``decode_cost``), measured per format by ``bench/bench_decode_memory.py``:
the RGB output (at the JPEG reduction's scale) plus what the decoder holds beside it: a
progressive, arithmetic, lossless or multi-scan JPEG keeps every DCT coefficient of the full
image (2 bytes per coefficient per component, at full resolution, whatever the reduction:
about 6 bytes a pixel at 4:4:4), a lossless WebP its 4-byte ARGB picture; a HEIF decode holds
``HEIF_DECODE_BYTES_PER_PIXEL``. The encoded bytes count too.

EXIF orientation is ignored: a panorama is used as stored, so that the header's size is the
decoded size. A panorama stored 1:2 whose orientation tag turns it to 2:1 for display is refused
with that said, and how to store it upright.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import ImageTooLargeError, InvalidImageError, InvalidParameterError
from seg2reg.service.runtime.image_formats import (
    DEFAULT_FORMATS,
    KNOWN_FORMATS,
    QUARTER_TURN_ORIENTATIONS,
    ImageHeader,
    open_lazily,
    probe,
)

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


OPENCV_PIXEL_LIMIT_VARIABLE = "OPENCV_IO_MAX_IMAGE_PIXELS"

_JPEG_REDUCTIONS = ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4), (2, cv2.IMREAD_REDUCED_COLOR_2))
_DECODE_FLAGS = cv2.IMREAD_IGNORE_ORIENTATION
OPENCV_OUTPUT_COPIES = 2
"""RGB images OpenCV holds at the peak of ``cv2.imdecode``: its own decoded one and the NumPy copy its
Python binding returns (OpenCV 5.1: a 4096×8192 JPEG or PNG peaks at 192 MiB for a 96 MiB array)."""
JPEG_WORK_BYTES_PER_COLUMN = 64
"""libjpeg's row buffers (an MCU row of every component, at full width, whatever the reduction):
about 50 bytes a column measured, which matters beside a reduced decode's small output."""
HEIF_DECODE_BYTES_PER_PIXEL = 14
"""Peak bytes a HEIF decode holds per pixel: libheif's planes and its RGB picture, Pillow's image
and the NumPy copy (pillow-heif 1.9.0, VmHWM growth over ``read_image``: 11.9 at 4096×2048,
14.1 at 2048×1024)."""


@dataclass(frozen=True)
class ImageLimits:
    """What ``read_image`` accepts.

    Attributes:
        max_bytes: largest encoded size, bytes.
        max_pixels: largest H·W, pixels, checked on the header before decoding.
        aspect_tolerance: accepted |W − 2H| / 2H.
        formats: accepted formats, a subset of ``KNOWN_FORMATS``.
    """

    max_bytes: int = DEFAULT_MAX_BYTES
    max_pixels: int = DEFAULT_MAX_PIXELS
    aspect_tolerance: float = DEFAULT_ASPECT_TOLERANCE
    formats: frozenset[str] = DEFAULT_FORMATS

    def __post_init__(self) -> None:
        whole = all(
            isinstance(v, numbers.Integral) and not isinstance(v, bool) for v in (self.max_bytes, self.max_pixels)
        )
        real = isinstance(self.aspect_tolerance, numbers.Real) and not isinstance(self.aspect_tolerance, bool)
        if not (whole and real) or self.max_bytes <= 0 or self.max_pixels <= 0 or not 0 <= self.aspect_tolerance < 1:
            raise InvalidParameterError(
                "image limits need whole numbers max_bytes > 0, max_pixels > 0 and 0 ≤ aspect_tolerance < 1, "
                f"got {self.max_bytes!r}, {self.max_pixels!r}, {self.aspect_tolerance!r}"
            )
        try:
            object.__setattr__(self, "formats", frozenset(self.formats))
        except TypeError as exc:
            raise InvalidParameterError(f"image formats must be a set of format names, got {self.formats!r}") from exc
        if not self.formats or not self.formats <= KNOWN_FORMATS:
            raise InvalidParameterError(
                f"image formats must be some of {', '.join(sorted(KNOWN_FORMATS))}, got {sorted(self.formats)}"
            )


def opencv_pixel_limit_env(max_pixels: int) -> dict[str, str]:
    """The environment that makes a process started with it refuse, in OpenCV's decoders, any image
    above ``max_pixels`` before allocating it (kept when the environment already sets a lower one)."""
    current = os.environ.get(OPENCV_PIXEL_LIMIT_VARIABLE, "")
    limit = min(max_pixels, int(current)) if current.isdigit() else max_pixels
    return {OPENCV_PIXEL_LIMIT_VARIABLE: str(limit)}


def read_image(
    source: ImageSource, limits: ImageLimits = ImageLimits(), *, min_height: Optional[int] = None
) -> NDArray[np.uint8]:
    """Read and validate an equirectangular panorama.

    Args:
        source: a file path, or the encoded bytes of an image file.
        limits: byte, pixel, aspect and format limits.
        min_height: when given, a JPEG larger than needed is decoded at 1/2, 1/4 or 1/8
            scale (libjpeg's DCT scaling) as long as it keeps at least this many rows.

    Returns:
        (H, W, 3) uint8 RGB, C-contiguous.

    Raises:
        ImageTooLargeError: above ``limits.max_bytes`` or ``limits.max_pixels``.
        InvalidImageError: missing file, unaccepted format, undecodable, or not 2:1.
    """
    data, name = _read_bytes(source, limits.max_bytes)
    header = probe(data, limits.formats, name)
    _check_size(header, limits, name)
    if header.format == "HEIF":
        return _decode_heif(data, header, name)
    scale, flags = jpeg_reduction(header, min_height)
    try:
        bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags | _DECODE_FLAGS)
    except cv2.error as exc:  # e.g. OpenCV's own OPENCV_IO_MAX_IMAGE_PIXELS limit
        raise InvalidImageError(f"{name}: the decoder refused the image (above its pixel limit)") from exc
    if bgr is None:
        raise InvalidImageError(f"{name}: could not decode the image (corrupt or truncated file)")
    expected = (-(-header.height // scale), -(-header.width // scale))
    if bgr.shape[:2] != expected:
        raise InvalidImageError(f"{name}: decoded size {bgr.shape[:2]} contradicts its header {expected}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB, dst=bgr)  # in place: no second full-size buffer


def _decode_heif(data: bytes, header: ImageHeader, name: str) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 RGB of a HEIF still, decoded by libheif through Pillow (``pillow-heif``)."""
    with open_lazily(data, frozenset({"HEIF"}), name) as image:
        try:
            rgb = np.array(image.convert("RGB"))
        except Exception as exc:  # noqa: BLE001 — whatever libheif raises, the file is undecodable
            raise InvalidImageError(f"{name}: could not decode the image (corrupt or truncated file)") from exc
    if rgb.shape[:2] != (header.height, header.width):
        raise InvalidImageError(f"{name}: decoded size {rgb.shape[:2]} contradicts its header")
    return rgb


def check_aspect(width: int, height: int, tolerance: float, name: str = "image") -> None:
    """Raise ``InvalidImageError`` unless W ≈ 2H within the relative ``tolerance``."""
    if height <= 0 or width <= 0:
        raise InvalidImageError(f"{name}: empty image ({width}×{height})")
    if not _is_two_to_one(width, height, tolerance):
        raise InvalidImageError(
            f"{name}: {width}×{height} is not a 2:1 equirectangular panorama (tolerance {tolerance:.1%})"
        )


def _check_size(header: ImageHeader, limits: ImageLimits, name: str) -> None:
    width, height = header.width, header.height
    if width * height > limits.max_pixels:
        raise ImageTooLargeError(
            f"{name}: {width}×{height} = {width * height} pixels exceeds the limit of {limits.max_pixels}"
        )
    if header.orientation in QUARTER_TURN_ORIENTATIONS and _is_two_to_one(height, width, limits.aspect_tolerance):
        raise InvalidImageError(
            f"{name}: stored as {width}×{height}, which its EXIF orientation tag turns to {height}×{width} "
            "for display; seg2reg reads the pixels as stored: save the panorama upright "
            "(e.g. `exiftran -ai FILE`, or export it again without the rotation)"
        )
    check_aspect(width, height, limits.aspect_tolerance, name)
    check_min_height(height, name)


def _is_two_to_one(width: int, height: int, tolerance: float) -> bool:
    return width > 0 and height > 0 and abs(width - 2 * height) <= tolerance * 2 * height


def check_min_height(height: int, name: str = "image") -> None:
    """Raise ``InvalidImageError`` for a panorama shorter than ``MIN_IMAGE_HEIGHT`` rows."""
    if height < MIN_IMAGE_HEIGHT:
        raise InvalidImageError(
            f"{name}: {height} rows is too small a panorama (at least {MIN_IMAGE_HEIGHT}×{2 * MIN_IMAGE_HEIGHT})"
        )


def decoded_bytes(data: bytes, limits: ImageLimits, min_height: Optional[int] = None) -> int:
    """Bytes that ``read_image(data, limits, min_height=min_height)`` will hold while decoding, from
    the header alone (``decode_cost``), after the same byte, format, pixel and shape checks.

    Raises:
        ImageTooLargeError, InvalidImageError: as ``read_image`` would, before any decoding.
    """
    if len(data) > limits.max_bytes:
        raise ImageTooLargeError(f"image: {len(data)} bytes exceeds the limit of {limits.max_bytes} bytes")
    if not data:
        raise InvalidImageError("image: empty file")
    header = probe(data, limits.formats)
    _check_size(header, limits, "image")
    return decode_cost(header, jpeg_reduction(header, min_height)[0]) + len(data)


def decode_cost(header: ImageHeader, scale: int = 1) -> int:
    """Peak bytes OpenCV holds to decode ``header``'s image at 1/``scale``: the RGB output plus the
    decoder's own buffers (module docstring; ``bench/bench_decode_memory.py`` measures them)."""
    output = OPENCV_OUTPUT_COPIES * 3 * -(-header.height // scale) * -(-header.width // scale)
    if header.format == "JPEG":
        work = JPEG_WORK_BYTES_PER_COLUMN * header.width
        return output + work + (_jpeg_coefficient_bytes(header) if header.buffered else 0)
    if header.format == "WEBP" and header.buffered:
        return output + 4 * header.width * header.height
    if header.format == "HEIF":
        return HEIF_DECODE_BYTES_PER_PIXEL * header.width * header.height
    return output


def _jpeg_coefficient_bytes(header: ImageHeader) -> int:
    """libjpeg's whole-image coefficient buffer: 64 16-bit coefficients per 8×8 block of every
    component, the block counts rounded up to whole MCUs as libjpeg allocates them."""
    components = header.components or ((1, 1),) * 3
    h_max = max(h for h, _ in components)
    v_max = max(v for _, v in components)
    total = 0
    for h, v in components:
        blocks_wide = math.ceil(header.width * h / (8 * h_max))
        blocks_high = math.ceil(header.height * v / (8 * v_max))
        total += (-(-blocks_wide // h) * h) * (-(-blocks_high // v) * v) * 64 * 2
    return total


def _read_bytes(source: ImageSource, max_bytes: int) -> tuple[bytes, str]:
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, name = bytes(source), "image"
    else:
        path = Path(source)
        name = str(path)
        if not path.is_file():
            what = "no such file" if not path.exists() else "not a regular file (a folder, a pipe or a device)"
            raise InvalidImageError(f"{name}: {what}")
        if path.stat().st_size > max_bytes:
            raise ImageTooLargeError(f"{name}: file is larger than the limit of {max_bytes} bytes")
        data = path.read_bytes()
    if len(data) > max_bytes:
        raise ImageTooLargeError(f"{name}: {len(data)} bytes exceeds the limit of {max_bytes} bytes")
    if not data:
        raise InvalidImageError(f"{name}: empty file")
    return data, name


def jpeg_reduction(header: ImageHeader, min_height: Optional[int]) -> tuple[int, int]:
    """(scale, imdecode flag) for decoding a JPEG as small as ``min_height`` allows."""
    if min_height is not None and header.format == "JPEG":
        for scale, flag in _JPEG_REDUCTIONS:
            if header.height // scale >= min_height:
                return scale, flag
    return 1, cv2.IMREAD_COLOR
