"""Reading dataset panoramas: size from the file header, RGB decoding with optional downscaling."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO, Optional, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.errors import DatasetError

PathLike = Union[str, Path]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_JPEG_START = b"\xff\xd8"
# Start-of-frame markers (baseline, progressive, …); C4, C8 and CC are other segments.
_JPEG_FRAME_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_REDUCED_READ_FLAGS = (
    (8, cv2.IMREAD_REDUCED_COLOR_8),
    (4, cv2.IMREAD_REDUCED_COLOR_4),
    (2, cv2.IMREAD_REDUCED_COLOR_2),
)


def _jpeg_size(stream: BinaryIO) -> Optional[tuple[int, int]]:
    stream.seek(2)
    while True:
        byte = stream.read(1)
        if not byte:
            return None
        if byte != b"\xff":
            continue
        while byte == b"\xff":
            byte = stream.read(1)
        if not byte:
            return None
        marker = byte[0]
        if marker in _JPEG_FRAME_MARKERS:
            header = stream.read(7)
            if len(header) < 7:
                return None
            height, width = struct.unpack(">HH", header[3:7])
            return height, width
        if marker == 0x01 or 0xD0 <= marker <= 0xD9:
            continue
        length_bytes = stream.read(2)
        if len(length_bytes) < 2:
            return None
        stream.seek(struct.unpack(">H", length_bytes)[0] - 2, 1)


def image_size(path: PathLike) -> tuple[int, int]:
    """(height, width) in pixels of a PNG or JPEG from its header; other formats are decoded.

    Raises:
        DatasetError: the file is missing or not a readable image.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "image file not found")
    with path.open("rb") as stream:
        head = stream.read(24)
        if head.startswith(_PNG_SIGNATURE) and head[12:16] == b"IHDR":
            width, height = struct.unpack(">II", head[16:24])
            return int(height), int(width)
        if head.startswith(_JPEG_START):
            size = _jpeg_size(stream)
            if size is not None:
                return size
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(path, "not a readable image")
    return int(image.shape[0]), int(image.shape[1])


def check_equirectangular(path: PathLike) -> tuple[int, int]:
    """(height, width) of the image at ``path``; ``DatasetError`` unless width = 2 · height."""
    height, width = image_size(path)
    if width != 2 * height:
        raise DatasetError(path, f"image is {width}x{height}, an equirectangular panorama must be 2:1")
    return height, width


def read_rgb(path: PathLike, height: Optional[int] = None) -> NDArray[np.uint8]:
    """Decode an image as RGB, optionally resized to ``height`` × 2·``height``.

    Downscaling uses the decoder's reduced modes (JPEG DCT scaling) when they suffice, then
    area interpolation to the exact size.

    Returns:
        (H, W, 3) uint8 RGB.

    Raises:
        DatasetError: the file is missing or cannot be decoded.
    """
    path = Path(path)
    flag = cv2.IMREAD_COLOR
    if height is not None:
        original_height = image_size(path)[0]
        flag = next((f for factor, f in _REDUCED_READ_FLAGS if original_height >= height * factor), flag)
    bgr = cv2.imread(str(path), flag)
    if bgr is None:
        raise DatasetError(path, "image could not be decoded")
    if height is not None and bgr.shape[:2] != (height, 2 * height):
        bgr = cv2.resize(bgr, (2 * height, height), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[..., ::-1])
