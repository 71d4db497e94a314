"""What decoding one panorama really holds, per format, against what the service charges for it.

For each case (a format and its variant: baseline and progressive JPEG at 4:2:0 and 4:4:4, a CMYK
JPEG, 8- and 16-bit PNG, an RGBA PNG, an interlaced PNG, lossy and lossless WebP, and TIFF, BMP
and PNM, which a deployment may enable), an image of ``--height`` × 2·``--height`` (default 4096,
an 8K panorama) is encoded once, then decoded by ``read_image`` in a fresh process of its own,
at full size and at the service's reduction (``--min-height``, the bundled model's input height
by default): the peak resident memory over the decode (``VmHWM`` after ``/proc/self/clear_refs``,
minus the resident memory just before) against ``decode_cost`` of its header (what admission
charges, less the encoded bytes the service holds anyway). Prints one row per case and decode:
the file size, the decoded shape, the measured peak, the charge and measured ÷ charge, which
stays ≤ 1.10 (the issue's bound: the charge + 10 %). Exit status 1 when a row exceeds it.

    python bench/bench_decode_memory.py [--height 4096] [--min-height 256] [--cases jpeg-progressive-444 ...]

Measured (OpenCV 5.1.0, Pillow 13.0, 2-core Linux, 4096×8192; MB = 10⁶ bytes; full / 1/8 decode):

    case                  file MB  peak MB (full, 1/8)  charge MB (full, 1/8)  worst ratio
    jpeg-baseline-420        4.40       201.9,   3.4         201.9,   3.7           1.00
    jpeg-progressive-420     6.58       201.8, 102.2         302.5, 104.3           0.98
    jpeg-progressive-444     9.82       302.0, 202.7         403.2, 205.0           0.99
    jpeg-cmyk               14.25       201.7,   3.4         201.9,   3.7           1.00
    png-rgb8 / rgb16 / rgba8   55–95    201.7                201.3                  1.00
    webp-lossy               2.15       203.6                201.3                  1.01
    webp-lossless           44.24       236.1                335.5                  0.70
    tiff / bmp / pnm       61–101       201.7                201.3                  1.00

A full-size decode holds the RGB array twice (OpenCV's own and the copy its Python binding
returns); a progressive 4:4:4 8K JPEG holds 201 MB of coefficients even at 1/8 scale (it used to be
charged 2.1 MB).
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
from numpy.typing import NDArray
from PIL import Image

from seg2reg.service.runtime.image_formats import KNOWN_FORMATS, probe
from seg2reg.service.runtime.image_io import ImageLimits, decode_cost, jpeg_reduction

BOUND = 1.10
"""Largest accepted measured ÷ charged."""


def _panorama(height: int) -> NDArray[np.uint8]:
    """A smooth BGR panorama with some noise (compresses like a photograph, not like noise)."""
    rng = np.random.default_rng(0)
    coarse = rng.integers(0, 256, (height // 64, height // 32, 3), dtype=np.uint8)
    image = cv2.resize(coarse, (2 * height, height), interpolation=cv2.INTER_LINEAR)
    return cv2.add(image, rng.integers(0, 8, image.shape, dtype=np.uint8))


def _cv(extension: str, *params: int) -> Callable[[NDArray[np.uint8]], bytes]:
    def encode(bgr: NDArray[np.uint8]) -> bytes:
        ok, buffer = cv2.imencode(extension, bgr, list(params))
        assert ok, extension
        return buffer.tobytes()

    return encode


def _pil(mode: str, fmt: str, **options: object) -> Callable[[NDArray[np.uint8]], bytes]:
    def encode(bgr: NDArray[np.uint8]) -> bytes:
        out = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(bgr[..., ::-1])).convert(mode).save(out, fmt, **options)
        return out.getvalue()

    return encode


def _heif(bgr: NDArray[np.uint8]) -> bytes:
    import pillow_heif  # the heic extra

    pillow_heif.register_heif_opener()
    return _pil("RGB", "HEIF", quality=90)(bgr)


def _png16(bgr: NDArray[np.uint8]) -> bytes:
    return _cv(".png")(bgr.astype(np.uint16) * 257)


def _png_rgba(bgr: NDArray[np.uint8]) -> bytes:
    return _cv(".png")(cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA))


S444 = (cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444)
CASES: dict[str, Callable[[NDArray[np.uint8]], bytes]] = {
    "jpeg-baseline-420": _cv(".jpg", cv2.IMWRITE_JPEG_QUALITY, 90),
    "jpeg-baseline-444": _cv(".jpg", cv2.IMWRITE_JPEG_QUALITY, 90, *S444),
    "jpeg-progressive-420": _cv(".jpg", cv2.IMWRITE_JPEG_PROGRESSIVE, 1),
    "jpeg-progressive-444": _cv(".jpg", cv2.IMWRITE_JPEG_PROGRESSIVE, 1, *S444),
    "jpeg-cmyk": _pil("CMYK", "JPEG", quality=90),
    "png-rgb8": _cv(".png", cv2.IMWRITE_PNG_COMPRESSION, 1),
    "png-rgb16": _png16,
    "png-rgba8": _png_rgba,
    "png-interlaced": _pil("RGB", "PNG", interlace=1),  # Pillow writes no Adam7, so this checks the plain path
    "webp-lossy": _cv(".webp", cv2.IMWRITE_WEBP_QUALITY, 90),
    "webp-lossless": _cv(".webp", cv2.IMWRITE_WEBP_QUALITY, 101),
    "tiff-rgb8": _cv(".tiff"),
    "bmp-rgb8": _cv(".bmp"),
    "pnm-rgb8": _cv(".ppm"),
    "heif": _heif,
}

CHILD = """
import json, sys
from seg2reg.service.runtime.image_io import ImageLimits, read_image
def kib(field):
    for line in open('/proc/self/status'):
        if line.startswith(field):
            return int(line.split()[1])
path, small, min_height = sys.argv[1], sys.argv[2], None if sys.argv[3] == 'none' else int(sys.argv[3])
data = open(path, 'rb').read()
limits = ImageLimits(max_bytes=1 << 30, max_pixels=1 << 30, formats=frozenset({formats}))
read_image(open(small, 'rb').read(), limits)  # the codec's code and tables, on a small image: no freed heap to reuse
open('/proc/self/clear_refs', 'w').write('5')
before = kib('VmRSS:')
image = read_image(data, limits, min_height=min_height)
print(json.dumps({{"peak": 1024 * (kib('VmHWM:') - before), "shape": list(image.shape)}}))
"""


def measure(path: Path, small: Path, min_height: int | None) -> dict[str, object]:
    """Peak bytes over one ``read_image`` of ``path`` in a fresh process (after one of ``small``)."""
    script = CHILD.format(formats=sorted(KNOWN_FORMATS))
    argument = "none" if min_height is None else str(min_height)
    out = subprocess.run(
        [sys.executable, "-c", script, str(path), str(small), argument],
        capture_output=True,
        text=True,
        check=True,
        timeout=600,
    )
    return json.loads(out.stdout)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--height", type=int, default=4096)
    parser.add_argument("--min-height", type=int, default=256)
    parser.add_argument("--cases", nargs="*", default=list(CASES))
    args = parser.parse_args()
    bgr = _panorama(args.height)
    limits = ImageLimits(max_bytes=1 << 30, max_pixels=1 << 30, formats=KNOWN_FORMATS)
    print(f"{'case':22} {'file MB':>8} {'decoded':>16} {'peak MB':>8} {'charge MB':>9} {'ratio':>6}")
    worst = 0.0
    with tempfile.TemporaryDirectory() as folder:
        for case in args.cases:
            data = CASES[case](bgr)
            path = Path(folder) / case
            path.write_bytes(data)
            small = Path(folder) / f"{case}.small"
            small.write_bytes(CASES[case](_panorama(64)))
            header = probe(data, limits.formats)
            for min_height in (None, args.min_height):
                scale = jpeg_reduction(header, min_height)[0]
                result = measure(path, small, min_height)
                charge = decode_cost(header, scale)
                ratio = result["peak"] / charge  # type: ignore[operator]
                worst = max(worst, ratio)
                shape = "×".join(str(n) for n in result["shape"][:2])  # type: ignore[index]
                print(
                    f"{case:22} {len(data) / 1e6:8.2f} {shape:>16} {result['peak'] / 1e6:8.1f} "  # type: ignore[operator]
                    f"{charge / 1e6:9.1f} {ratio:6.2f}"
                )
    print(f"worst measured ÷ charged: {worst:.2f} (bound {BOUND:.2f})")
    return 0 if worst <= BOUND else 1


if __name__ == "__main__":
    sys.exit(main())
