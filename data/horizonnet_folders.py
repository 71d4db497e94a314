"""HorizonNet-format datasets: ``img/*.png|jpg`` + ``label_cor/*.txt`` corner pixel pairs.

This is how HorizonNet prepares MatterportLayout, PanoContext, Stanford2D3D and Structured3D.

``label_cor`` format: one ``x y`` line per point in pixels of the image (origin top-left);
lines come in pairs, the ceiling corner then the floor corner of the same wall–wall edge
(same x), pairs in the order of the layout polygon (HorizonNet files go by increasing
column, i.e. clockwise in the paper frame). Pixel centres follow the paper's convention,
u = ((x + 0.5)/W − 0.5)·2π and v = ((y + 0.5)/H − 0.5)·π, exactly HorizonNet's reader.

Conversion (``seg2reg.service.core.geometry.equirect``): each floor corner is the point of the
floor plane z = 1.6 (canonical camera height) seen at its pixel. The layout height is 1.6
plus the camera-to-ceiling distance, estimated from the ceiling corners either as
``"mean"`` (HorizonNet's ``eval_general``: the mean over corners of r·tan(−v_ceiling),
r being the corner's floor distance) or ``"least_squares"`` (the h minimising
Σ (h / r_i − tan(−v_i))², i.e. h = Σ tan(−v_i)/r_i / Σ 1/r_i²). The format carries no
metric scale: ``camera_height_m`` is ``None``.

The writing side (``CornerLabel``, ``layout_to_corners`` and the ``label_cor`` text) lives in the
runtime, ``seg2reg.service.outputs.horizonnet_json``, which ``seg2reg predict --format horizonnet`` uses;
it is re-exported here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional, Union

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.errors import DatasetError
from seg2reg.data.images import check_equirectangular
from seg2reg.data.records import LazySamples, SampleRecord
from seg2reg.data.sample import LayoutSample
from seg2reg.data.validation import check_floor_polygon
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.outputs.horizonnet_json import CornerLabel, format_label_cor, layout_to_corners

__all__ = [
    "CornerLabel",
    "corners_to_layout",
    "layout_to_corners",
    "load_horizonnet_dir",
    "read_label_cor",
    "write_label_cor",
]

HeightEstimator = Literal["mean", "least_squares"]
IMAGE_DIR, LABEL_DIR = "img", "label_cor"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
_SAME_COLUMN_TOLERANCE_PX = 0.5


def _parse_lines(path: Path) -> NDArray[np.float64]:
    try:
        lines = [line.split() for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    except (OSError, UnicodeDecodeError) as exc:
        raise DatasetError(path, f"label file not readable ({exc})") from None
    for number, fields in enumerate(lines, start=1):
        if len(fields) < 2:
            raise DatasetError(path, f"point {number} has {len(fields)} value(s), expected 'x y'")
    try:
        points = np.array([[float(f[0]), float(f[1])] for f in lines], dtype=np.float64).reshape(-1, 2)
    except ValueError as exc:
        raise DatasetError(path, f"corner coordinates are not numbers ({exc})") from None
    if not np.all(np.isfinite(points)):
        raise DatasetError(path, "corner coordinates contain NaN or infinity")
    if len(points) % 2:
        raise DatasetError(path, f"odd number of corner lines ({len(points)}); expected ceiling/floor pairs")
    if len(points) < 6:
        raise DatasetError(path, f"{len(points) // 2} corner pair(s); a polygon needs at least 3")
    return points


def read_label_cor(path: Union[str, Path], width: int, height: int) -> CornerLabel:
    """Parse and check a ``label_cor`` file for a ``width`` × ``height`` image.

    Raises:
        DatasetError: unreadable, odd number of lines, fewer than 3 pairs, NaN, a pair not
            in one column, a ceiling corner not above the horizon or a floor corner not below.
    """
    path = Path(path)
    points = _parse_lines(path)
    ceiling, floor = points[0::2], points[1::2]
    mismatch = np.abs(ceiling[:, 0] - floor[:, 0])
    if np.any(mismatch > _SAME_COLUMN_TOLERANCE_PX):
        pair = int(np.argmax(mismatch)) + 1
        raise DatasetError(path, f"corner pair {pair}: ceiling and floor x differ by {mismatch.max():.2f} px")
    horizon = height / 2.0 - 0.5
    if np.any(ceiling[:, 1] >= horizon) or np.any(floor[:, 1] <= horizon):
        raise DatasetError(path, "a ceiling corner is not above the horizon or a floor corner is not below it")
    inside_image = (points >= -0.5) & (points <= np.array([width, height]) - 0.5)
    if not inside_image.all():
        raise DatasetError(path, f"corner outside the {width}x{height} image")
    return CornerLabel(ceiling=ceiling, floor=floor)


def corners_to_layout(
    label: CornerLabel, width: int, height: int, height_estimator: HeightEstimator = "mean"
) -> tuple[NDArray[np.float64], float]:
    """Corner pixels → (floor polygon (K, 2) canonical units in label order, layout height).

    See the module docstring for the two height estimators.
    """
    u = equirect.col_to_u(label.floor[:, 0], width)
    floor_v = equirect.row_to_v(label.floor[:, 1], height)
    polygon = equirect.uv_to_plane_xy(u, floor_v, equirect.CANONICAL_CAMERA_HEIGHT)
    r = np.hypot(polygon[:, 0], polygon[:, 1])
    ceiling_slope = np.tan(-equirect.row_to_v(label.ceiling[:, 1], height))
    if height_estimator == "mean":
        camera_to_ceiling = float(np.mean(r * ceiling_slope))
    elif height_estimator == "least_squares":
        camera_to_ceiling = float(np.sum(ceiling_slope / r) / np.sum(1.0 / r**2))
    else:
        raise ValueError(f"unknown height estimator {height_estimator!r}; choose 'mean' or 'least_squares'")
    return polygon, equirect.CANONICAL_CAMERA_HEIGHT + camera_to_ceiling


def write_label_cor(sample: LayoutSample, path: Union[str, Path], width: int, height: int) -> None:
    """Write ``sample``'s layout as a ``label_cor`` file for a ``width`` × ``height`` image (atomically)."""
    corners = layout_to_corners(sample.floor_polygon, sample.layout_height, width, height)
    write_atomically(path, format_label_cor(corners))


def _record(
    image_path: Path, label_path: Path, height_estimator: HeightEstimator, require_camera_inside: bool
) -> SampleRecord:
    height, width = check_equirectangular(image_path)
    polygon, layout_height = corners_to_layout(
        read_label_cor(label_path, width, height), width, height, height_estimator
    )
    check_floor_polygon(polygon, label_path, "floor corners", require_camera_inside=require_camera_inside)
    if not layout_height > equirect.CANONICAL_CAMERA_HEIGHT:
        raise DatasetError(label_path, f"ceiling corners give a layout height {layout_height:.3f} below the camera")
    return SampleRecord(
        image_path=image_path,
        floor_polygon=orient_counterclockwise(polygon),
        layout_height=layout_height,
        name=image_path.stem,
        extra={"source": "horizonnet", "label_path": str(label_path), "n_corners": len(polygon)},
    )


def load_horizonnet_dir(
    root: Union[str, Path],
    *,
    image_height: Optional[int] = None,
    height_estimator: HeightEstimator = "mean",
    require_camera_inside: bool = True,
) -> LazySamples:
    """Load a HorizonNet-format folder (``img/`` + ``label_cor/``) as ``LayoutSample``.

    Args:
        root: folder holding ``img/`` and ``label_cor/`` (``<stem>.txt`` per image).
        image_height: resize images to ``image_height`` × 2·``image_height``.
        height_estimator: ``"mean"`` (HorizonNet) or ``"least_squares"``; module docstring.
        require_camera_inside: reject layouts whose polygon does not contain the camera.

    Returns:
        Samples named by image stem, floor polygons counter-clockwise, in file-name order.

    Raises:
        DatasetError: a folder or label is missing, a label is malformed, an image is not 2:1.
    """
    root = Path(root)
    image_dir, label_dir = root / IMAGE_DIR, root / LABEL_DIR
    for folder in (image_dir, label_dir):
        if not folder.is_dir():
            raise DatasetError(folder, "folder not found (expected img/ and label_cor/)")
    images = sorted(p for p in image_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    records = []
    for image_path in images:
        label_path = label_dir / f"{image_path.stem}.txt"
        if not label_path.is_file():
            raise DatasetError(label_path, f"label for {image_path.name} not found")
        records.append(_record(image_path, label_path, height_estimator, require_camera_inside))
    return LazySamples(records, image_height)
