"""What an image file is, from its header alone: the accepted formats and Pillow's header parse.

**One view of the size.** The dimensions come from Pillow's header parse (``Image.open`` reads
the header and stops; no pixel is decoded), the same libraries' view that the decoders take: a
JPEG's first start-of-frame, a PNG's IHDR, a WebP's VP8/VP8L/VP8X canvas, a TIFF's first IFD with
the *first* of duplicated width/length tags (as libtiff keeps). ``image_io`` checks its limits on
that size before anything is decoded.

**Formats.** A panorama comes as JPEG, PNG, WebP or, from a phone, HEIC/HEIF (``DEFAULT_FORMATS``);
TIFF, BMP and PNM (P1–P6) are accepted only when listed in ``ImageLimits.formats``
(``SEG2REG_IMAGE_FORMATS``). HEIF is read by libheif through Pillow (``pillow-heif``, the ``heic``
extra; its size from the same plugin's header parse): without it a HEIF upload is
``InvalidImageError`` saying which extra to install.
Anything else, an animated image (APNG, animated WebP) included, is ``InvalidImageError``.

The header also says whether a decode buffers the whole image (``ImageHeader.buffered``, what
``image_io.decode_cost`` charges) and the EXIF orientation tag, which decoding ignores.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from typing import BinaryIO, Iterable, Union

from PIL import Image

from seg2reg.service.core.errors import InvalidImageError

DEFAULT_FORMATS = frozenset({"JPEG", "PNG", "WEBP", "HEIF"})
"""Formats accepted by default: those a panorama comes in."""
OPTIONAL_FORMATS = frozenset({"TIFF", "BMP", "PNM"})
"""Formats accepted only when a deployment lists them (``ImageLimits.formats``)."""
KNOWN_FORMATS = DEFAULT_FORMATS | OPTIONAL_FORMATS
_PILLOW_NAME = {
    "JPEG": "JPEG", "PNG": "PNG", "WEBP": "WEBP", "HEIF": "HEIF", "TIFF": "TIFF", "BMP": "BMP", "PNM": "PPM",
}  # fmt: skip
FORMAT_SUFFIXES = {
    "JPEG": (".jpg", ".jpeg"), "PNG": (".png",), "WEBP": (".webp",), "HEIF": (".heic", ".heif"),
    "TIFF": (".tif", ".tiff"), "BMP": (".bmp",), "PNM": (".ppm", ".pgm", ".pnm"),
}  # fmt: skip
"""The file suffixes of each format, lower case: how a folder's panoramas are found (batch, predict, review)."""


def format_suffixes(formats: Iterable[str]) -> tuple[str, ...]:
    """The file suffixes of ``formats`` (names of ``KNOWN_FORMATS``), in ``FORMAT_SUFFIXES``' order."""
    wanted = set(formats)
    return tuple(suffix for fmt, suffixes in FORMAT_SUFFIXES.items() if fmt in wanted for suffix in suffixes)


IMAGE_SUFFIXES = format_suffixes(KNOWN_FORMATS)
"""The suffixes of every known format: a folder's file with one of them is taken for a panorama."""
_HEIF_BRANDS = frozenset({b"heic", b"heix", b"heim", b"heis", b"hevc", b"hevx", b"mif1", b"msf1"})
"""Major brands of an ISO-BMFF ``ftyp`` box that mean a HEIF still image (what a phone writes)."""
_OUR_NAME = {pillow: ours for ours, pillow in _PILLOW_NAME.items()}
QUARTER_TURN_ORIENTATIONS = frozenset({5, 6, 7, 8})
"""EXIF orientations (tag 0x0112) that swap width and height for display."""
_SEQUENTIAL_HUFFMAN = (0xC0, 0xC1)
"""Start-of-frame markers libjpeg decodes without buffering the image's coefficients (when the
first scan holds every component)."""


@dataclass(frozen=True)
class ImageHeader:
    """What the header says, as Pillow parsed it.

    Attributes:
        format: one of ``KNOWN_FORMATS``.
        width, height: pixels.
        components: a JPEG's (horizontal, vertical) sampling factor per component; () otherwise.
        buffered: a JPEG whose decoder holds all its coefficients (progressive, arithmetic,
            lossless or multi-scan), or a lossless WebP (its ARGB picture).
        orientation: the EXIF orientation tag (1 when absent); ignored when decoding.
    """

    format: str
    width: int
    height: int
    components: tuple[tuple[int, int], ...] = ()
    buffered: bool = False
    orientation: int = 1


def probe(data: bytes, formats: frozenset[str] = KNOWN_FORMATS, name: str = "image") -> ImageHeader:
    """The header of ``data`` as Pillow parses it (no pixel decoded), for an image in ``formats``.

    Raises:
        InvalidImageError: not an image of ``formats``, a malformed or truncated header, or an
            animated image.
        ImageTooLargeError: a header declaring more pixels than Pillow will even describe.
    """
    image = open_lazily(data, formats, name)
    with image:
        fmt = _OUR_NAME[image.format]
        width, height = image.size
        if getattr(image, "n_frames", 1) != 1:
            raise InvalidImageError(f"{name}: an animated {fmt} is not a panorama (send a single still image)")
        components: tuple[tuple[int, int], ...] = ()
        buffered = False
        if fmt == "JPEG":
            components = tuple((int(layer[1]), int(layer[2])) for layer in image.layer)
            buffered = bool(image.info.get("progressive")) or _jpeg_buffers_coefficients(data, len(components))
        elif fmt == "WEBP":
            buffered = data[12:16] == b"VP8L" or (data[12:16] == b"VP8X" and b"VP8L" in data[30:64])
        orientation = _exif_orientation(image)
    if width <= 0 or height <= 0:
        raise InvalidImageError(f"{name}: malformed or truncated image header")
    return ImageHeader(fmt, width, height, components, buffered, orientation)


def _exif_orientation(image: Image.Image) -> int:
    """The EXIF orientation tag of a lazily opened image, 1 when absent or unreadable: from the EXIF
    block its header parse kept (``Image.getexif`` would decode a PNG's pixels to look further)."""
    raw = image.info.get("exif")
    if not raw:
        return 1
    try:
        exif = Image.Exif()
        exif.load(raw)
        orientation = exif.get(0x0112, 1)
    except Exception:  # noqa: BLE001 — a malformed EXIF block says nothing about the pixels
        return 1
    return orientation if isinstance(orientation, int) else 1


def file_size(path: Union[str, os.PathLike], formats: frozenset[str] = KNOWN_FORMATS) -> tuple[int, int]:
    """(width, height) of the image file at ``path`` from Pillow's header parse (the file is read only
    as far as its header); ``InvalidImageError`` as ``probe``."""
    with open(path, "rb") as stream:
        with open_lazily(stream, formats, str(path)) as image:
            return image.size


def open_lazily(data: Union[bytes, BinaryIO], formats: frozenset[str], name: str) -> Image.Image:
    """Pillow's lazily opened image of ``data`` (its plugin for the format whose signature ``data``
    starts with, as ``Image.open`` runs it, less Pillow's own bomb check: ``image_io`` checks the size),
    or our own error for what it cannot open."""
    Image.init()
    stream = io.BytesIO(data) if isinstance(data, bytes) else data
    prefix = stream.read(16)
    for fmt in sorted(formats):
        if _signature(prefix, fmt):
            if fmt == "HEIF" and not _heif_plugin():
                raise InvalidImageError(
                    f"{name}: HEIF images need the optional pillow-heif package (pip install 'seg2reg[heic]')"
                )
            try:
                stream.seek(0)
                return Image.OPEN[_PILLOW_NAME[fmt]][0](stream, "")
            except Exception as exc:  # noqa: BLE001 — whatever the plugin raises, the header is unusable
                raise InvalidImageError(f"{name}: malformed or truncated image header") from exc
    accepted = ", ".join(sorted(formats))
    known = next((fmt for fmt in sorted(KNOWN_FORMATS - formats) if _signature(prefix, fmt)), None)
    if known is not None:
        raise InvalidImageError(
            f"{name}: {known} images are not accepted here (accepted: {accepted}; set by SEG2REG_IMAGE_FORMATS "
            "for the service, LayoutPredictor(image_formats=...) in Python)"
        )
    raise InvalidImageError(f"{name}: unsupported image format (accepted: {accepted})")


def _signature(prefix: bytes, fmt: str) -> bool:
    """Whether a file starting with ``prefix`` is what Pillow's plugin for ``fmt`` expects (its
    ``accept`` test; for HEIF, whose plugin is optional, the ``ftyp`` box's major brand)."""
    if fmt == "HEIF":
        return prefix[4:8] == b"ftyp" and prefix[8:12] in _HEIF_BRANDS
    accept = Image.OPEN[_PILLOW_NAME[fmt]][1]
    return accept is None or bool(accept(prefix))


def _heif_plugin() -> bool:
    """Whether Pillow can open HEIF: ``pillow-heif`` is installed (its opener registered here)."""
    try:
        import pillow_heif
    except ImportError:
        return False
    if "HEIF" not in Image.OPEN:
        pillow_heif.options.DECODE_THREADS = 1  # libheif on one thread, as OpenCV in an inference worker
        pillow_heif.register_heif_opener()
    return True


def _jpeg_buffers_coefficients(data: bytes, components: int) -> bool:
    """Whether libjpeg holds the whole image's coefficients: a frame other than sequential Huffman,
    or a first scan without every component (a multi-scan image). Walks the marker segments (their
    lengths skip an EXIF thumbnail) to the first start-of-scan; anything unexpected counts as
    buffering, the dearer case."""
    position, frame = 2, None
    while position + 4 <= len(data):
        if data[position] != 0xFF:
            return True
        marker = data[position + 1]
        if marker == 0xFF:
            position += 1
            continue
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:
            position += 2
            continue
        length = int.from_bytes(data[position + 2 : position + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            frame = marker
        elif marker == 0xDA:
            return frame not in _SEQUENTIAL_HUFFMAN or position + 4 >= len(data) or data[position + 4] < components
        position += 2 + length
    return True


def header_size(data: bytes, name: str = "image", formats: frozenset[str] = KNOWN_FORMATS) -> tuple[int, int]:
    """(width, height) in pixels from the file header (``probe``)."""
    header = probe(data, formats, name)
    return header.width, header.height
