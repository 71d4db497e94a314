"""Writing many synthetic samples (across processes) and contact sheets of them."""

from __future__ import annotations

import multiprocessing
import re
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth.config import SynthConfig
from seg2reg.data.synth.generator import generate_sample
from seg2reg.data.synth.storage import write_sample
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.geometry.layout_maps import boundary_rows

_SIZE_PATTERN = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")


def parse_size(text: str) -> tuple[int, int]:
    """``"512x1024"`` → (512, 1024); anything else (or width ≠ 2 · height) raises ``InvalidParameterError``."""
    match = _SIZE_PATTERN.match(text)
    if not match:
        raise InvalidParameterError(f"size must look like HEIGHTxWIDTH, e.g. 512x1024; got {text!r}")
    height, width = int(match.group(1)), int(match.group(2))
    if height < 8 or width != 2 * height:
        raise InvalidParameterError(f"size must be H×2H with H ≥ 8 (equirectangular), got {height}x{width}")
    return height, width


def _single_threaded_worker() -> None:
    cv2.setNumThreads(1)


def _write_one(job: tuple[int, int, int, SynthConfig, str, str]) -> str:
    seed, height, width, config, out_dir, image_format = job
    sample = generate_sample(seed, height, width, config)
    return write_sample(sample, out_dir, config, image_format).name


def write_dataset(
    out_dir: Union[str, Path],
    seeds: Sequence[int],
    height: int,
    width: int,
    config: Optional[SynthConfig] = None,
    workers: int = 1,
    image_format: str = "jpg",
    on_done: Optional[Callable[[int], None]] = None,
) -> list[str]:
    """Render and write ``seeds`` into ``out_dir`` with ``workers`` processes.

    Workers are spawned, not forked, and run OpenCV single-threaded: one image per core.

    Args:
        on_done: called with the number of finished samples after each one.

    Returns:
        Names of the written label files, in completion order.
    """
    if workers < 1:
        raise InvalidParameterError(f"workers must be ≥ 1, got {workers}")
    config = config or SynthConfig()
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    jobs = [(int(s), height, width, config, str(out_dir), image_format) for s in seeds]
    done: list[str] = []
    if workers == 1:
        results: Iterable[str] = map(_write_one, jobs)
        for name in results:
            done.append(name)
            if on_done:
                on_done(len(done))
        return done
    with multiprocessing.get_context("spawn").Pool(workers, initializer=_single_threaded_worker) as pool:
        for name in pool.imap_unordered(_write_one, jobs, chunksize=1):
            done.append(name)
            if on_done:
                on_done(len(done))
    return done


def contact_sheet(
    samples: Sequence[LayoutSample], columns: int = 4, tile_height: int = 256, draw_layout: bool = False
) -> NDArray[np.uint8]:
    """A grid of downscaled panoramas (RGB uint8), optionally with the GT boundaries drawn.

    Returns:
        (rows · tile_height, columns · 2 · tile_height, 3) uint8 RGB.
    """
    if not samples:
        raise InvalidParameterError("contact_sheet needs at least one sample")
    tiles = []
    for sample in samples:
        tile = cv2.resize(sample.image, (2 * tile_height, tile_height), interpolation=cv2.INTER_AREA)
        if draw_layout:
            ceiling, floor = boundary_rows(sample.floor_polygon, sample.layout_height, tile_height, 2 * tile_height)
            cols = np.arange(2 * tile_height)
            for rows, colour in ((ceiling, (255, 60, 60)), (floor, (60, 255, 60))):
                ok = np.isfinite(rows)
                tile[np.clip(np.round(rows[ok]).astype(int), 0, tile_height - 1), cols[ok]] = colour
        tiles.append(tile)
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % columns)
    rows = [np.hstack(tiles[i : i + columns]) for i in range(0, len(tiles), columns)]
    return np.vstack(rows)


CONTACT_SHEET_SUFFIXES = (".png", ".jpg", ".jpeg")


def check_contact_sheet_path(path: Union[str, Path]) -> None:
    """Raise ``InvalidParameterError`` unless ``path`` names a PNG or JPEG file (checked before rendering)."""
    if Path(path).suffix.lower() not in CONTACT_SHEET_SUFFIXES:
        raise InvalidParameterError(f"{path}: the contact sheet is a PNG or JPEG file; name it .png or .jpg")


def write_contact_sheet(path: Union[str, Path], samples: Sequence[LayoutSample], draw_layout: bool = False) -> Path:
    """Write ``contact_sheet(samples)`` to ``path`` (.png or .jpg), atomically."""
    out = Path(path)
    check_contact_sheet_path(out)
    ok, encoded = cv2.imencode(out.suffix.lower(), contact_sheet(samples, draw_layout=draw_layout)[..., ::-1])
    if not ok:
        raise InvalidParameterError(f"{out}: OpenCV could not encode the contact sheet")
    write_atomically(out, encoded.tobytes())
    return out
