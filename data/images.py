"""Reading dataset panoramas: size from the file header, RGB decoding with optional downscaling."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.errors import DatasetError
from seg2reg.service.core.errors import Seg2RegError
from seg2reg.service.runtime.image_formats import file_size

PathLike = Union[str, Path]

_REDUCED_READ_FLAGS = (
    (8, cv2.IMREAD_REDUCED_COLOR_8),
    (4, cv2.IMREAD_REDUCED_COLOR_4),
    (2, cv2.IMREAD_REDUCED_COLOR_2),
)


def image_size(path: PathLike) -> tuple[int, int]:
    """(height, width) in pixels from the header, as the service reads it (``image_formats.file_size``: JPEG,
    PNG, WebP, TIFF, BMP, PNM); other formats are decoded.

    Raises:
        DatasetError: the file is missing or not a readable image.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(path, "image file not found")
    try:
        width, height = file_size(path)
    except Seg2RegError:
        pass
    else:
        return height, width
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
