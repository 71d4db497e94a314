"""Write the hostile-image corpus of ``tests/assets/hostile/`` (issue 35, item 6).

Run ``python tests/assets/make_hostile_images.py`` to regenerate it; the files are deterministic
(seeded noise, fixed encoder settings) and each is at most 64 KB. ``EXPECTED`` says what
``POST /layout`` answers each with under the default settings: ``(status, code)``, ``code`` ``None``
for a layout. Pillow cannot write an arithmetic-coded JPEG, so that file is a Huffman-coded JPEG
whose frame marker says arithmetic (SOF9): what a decoder must survive is the same lie.
"""

from __future__ import annotations

import io
import struct
import sys
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Optional

import numpy as np
from PIL import Image

OUT = Path(__file__).resolve().parent / "hostile"
MAX_FILE_BYTES = 64 * 1024
HEIGHT = 64

EXPECTED: dict[str, tuple[int, Optional[str]]] = {
    "tiff_duplicate_size_tags.tif": (422, "invalid_image"),  # TIFF is off by default
    "png_header_30000x15000.png": (413, "payload_too_large"),
    "png_header_more_rows_than_data.png": (422, "invalid_image"),
    "jpeg_header_60000x30000.jpg": (413, "payload_too_large"),
    "jpeg_progressive_444.jpg": (200, None),
    "jpeg_sof9_arithmetic_marker.jpg": (200, None),  # libjpeg decodes the Huffman bytes as arithmetic: noise
    "png_16bit.png": (200, None),
    "webp_animated.webp": (422, "invalid_image"),
    "jpeg_cmyk.jpg": (200, None),
    "jpeg_exif_rotated.jpg": (200, None),
    "png_truncated.png": (422, "invalid_image"),
    "jpeg_truncated.jpg": (422, "invalid_image"),
}


def _noise(height: int = HEIGHT, channels: int = 3, seed: int = 0) -> np.ndarray:
    """A smooth random panorama (blurred noise compresses, yet shows edges to the layout)."""
    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 256, (height // 8, height // 4, channels), dtype=np.uint8)
    return np.kron(coarse, np.ones((8, 8, 1), dtype=np.uint8))


def _encode(image: Image.Image, fmt: str, **options: object) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, fmt, **options)
    return buffer.getvalue()


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def _png_with_size(data: bytes, width: int, height: int) -> bytes:
    """``data`` (a PNG) with its IHDR's width and height replaced, its CRC recomputed."""
    ihdr = data[16:29]
    new = struct.pack(">II", width, height) + ihdr[8:]
    return data[:8] + _png_chunk(b"IHDR", new) + data[33:]


def _jpeg_with_frame(data: bytes, width: int, height: int, marker: Optional[int] = None) -> bytes:
    """``data`` (a baseline JPEG) with its SOF0's size (and, given, its marker) replaced."""
    at = data.index(b"\xff\xc0")
    out = bytearray(data)
    struct.pack_into(">HH", out, at + 5, height, width)
    if marker is not None:
        out[at + 1] = marker
    return bytes(out)


def _tiff_duplicate_size_tags() -> bytes:
    """A 1024×512 RGB strip TIFF whose IFD lists ImageWidth/ImageLength twice: 44000×22000 first
    (what libtiff keeps), 1024×512 after (what a last-wins reader keeps)."""
    pixels = b"\x80" * 96
    entries = [
        (256, 4, 1, 44000),
        (257, 4, 1, 22000),
        (256, 4, 1, 1024),
        (257, 4, 1, 512),
        (258, 3, 1, 8),
        (259, 3, 1, 1),
        (262, 3, 1, 2),
        (273, 4, 1, 0),  # strip offset, patched below
        (277, 3, 1, 3),
        (278, 4, 1, 512),
        (279, 4, 1, len(pixels)),
    ]
    ifd_offset = 8
    data_offset = ifd_offset + 2 + 12 * len(entries) + 4
    ifd = struct.pack("<H", len(entries))
    for tag, kind, count, value in entries:
        value = data_offset if tag == 273 else value
        packed = struct.pack("<HH", value, 0) if kind == 3 else struct.pack("<I", value)
        ifd += struct.pack("<HHI", tag, kind, count) + packed
    return b"II*\x00" + struct.pack("<I", ifd_offset) + ifd + struct.pack("<I", 0) + pixels


def _exif_rotated() -> bytes:
    image = Image.fromarray(_noise(seed=5))
    exif = Image.Exif()
    exif[0x0112] = 6  # Orientation: rotate 90° CW to display; honoured, the panorama would be 1:2
    return _encode(image, "JPEG", quality=85, exif=exif.tobytes())


def _animated_webp() -> bytes:
    frames = [Image.fromarray(_noise(seed=seed)) for seed in (6, 7)]
    return _encode(frames[0], "WEBP", save_all=True, append_images=frames[1:], duration=100, loop=0, quality=60)


def _png_16bit() -> bytes:
    rgb16 = _noise(seed=3).astype(np.uint16) * 257
    # Pillow writes 16-bit RGB PNGs only through raw mode; build the PNG by hand (colour type 2, depth 16).
    rows = b"".join(b"\x00" + row.astype(">u2").tobytes() for row in rgb16)
    ihdr = struct.pack(">IIBBBBB", rgb16.shape[1], rgb16.shape[0], 16, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _png_chunk(b"IHDR", ihdr)
        + _png_chunk(b"IDAT", zlib.compress(rows, 9))
        + (_png_chunk(b"IEND", b""))
    )


def builders() -> dict[str, Callable[[], bytes]]:
    """File name → the function that writes its bytes."""
    png = _encode(Image.fromarray(_noise(seed=1)), "PNG", optimize=True)
    jpeg = _encode(Image.fromarray(_noise(seed=2)), "JPEG", quality=85)
    return {
        "tiff_duplicate_size_tags.tif": _tiff_duplicate_size_tags,
        "png_header_30000x15000.png": lambda: _png_with_size(png, 30000, 15000),
        "png_header_more_rows_than_data.png": lambda: _png_with_size(png, 2 * 2 * HEIGHT, 2 * HEIGHT),
        "jpeg_header_60000x30000.jpg": lambda: _jpeg_with_frame(jpeg, 60000, 30000),
        "jpeg_progressive_444.jpg": lambda: _encode(
            Image.fromarray(_noise(seed=4)), "JPEG", quality=90, progressive=True, subsampling=0
        ),
        "jpeg_sof9_arithmetic_marker.jpg": lambda: _jpeg_with_frame(jpeg, 2 * HEIGHT, HEIGHT, marker=0xC9),
        "png_16bit.png": _png_16bit,
        "webp_animated.webp": _animated_webp,
        "jpeg_cmyk.jpg": lambda: _encode(Image.fromarray(_noise(channels=4, seed=8), "CMYK"), "JPEG", quality=85),
        "jpeg_exif_rotated.jpg": _exif_rotated,
        "png_truncated.png": lambda: png[: len(png) // 2],
        "jpeg_truncated.jpg": lambda: jpeg[: len(jpeg) // 3],
    }


def main(out: Path = OUT) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for name, build in builders().items():
        data = build()
        if len(data) > MAX_FILE_BYTES:
            print(f"error: {name} is {len(data)} bytes, over {MAX_FILE_BYTES}", file=sys.stderr)
            return 1
        (out / name).write_bytes(data)
        print(f"{name}: {len(data)} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
