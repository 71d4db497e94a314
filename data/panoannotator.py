"""MatterportLayout / PanoAnnotator JSON labels → ``LayoutSample``, and back.

Format (verified by drawing the demo example on its image, see ``overlay``):

* ``cameraHeight``: camera-to-floor distance. MatterportLayout rescales every room to
  1.6, so a value of exactly 1.6 carries no metric scale and gives ``camera_height_m =
  None``; any other value is taken as metres.
* ``layoutHeight``: floor-to-ceiling distance; PanoAnnotator files may give
  ``cameraCeilingHeight`` (camera-to-ceiling) instead, then layoutHeight = cameraHeight +
  cameraCeilingHeight.
* ``layoutPoints.points[i].xyz`` = (x, y, z): the corner at camera level (y = 0, y points
  down), in the units of ``cameraHeight``. Its azimuth is atan2(x, −z), so the paper-frame
  floor point is (x, −z) · 1.6 / cameraHeight. ``coords`` ([u, v] normalised image
  coordinates) repeats the azimuth and is not used.
* ``layoutWalls.walls[k].pointsIdx`` = [i, j]: wall k joins point i to point j; the walls
  chain into the polygon (files go by increasing column, i.e. clockwise in the paper frame).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.errors import DatasetError
from seg2reg.data.images import check_equirectangular
from seg2reg.data.records import LazySamples, SampleRecord
from seg2reg.data.sample import LayoutSample
from seg2reg.data.validation import as_float_polygon, check_floor_polygon, positive_number, require_key
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.json_text import parse_json

RESCALED_CAMERA_HEIGHT = 1.6
"""MatterportLayout's rescaled camera height: such files have no metric scale."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


def _wall_order(walls: Any, n_points: int, path: Path) -> list[int]:
    """Point indices in polygon order, following the chain of ``pointsIdx`` pairs."""
    if not isinstance(walls, list) or len(walls) < 3:
        raise DatasetError(path, "layoutWalls.walls must list at least 3 walls")
    pairs = []
    for k, wall in enumerate(walls):
        pair = require_key(wall, "pointsIdx", path, f"layoutWalls.walls[{k}]")
        indices_ok = isinstance(pair, list) and all(isinstance(i, int) and 0 <= i < n_points for i in pair)
        if not (indices_ok and len(pair) == 2):
            problem = f"pointsIdx must be two point indices < {n_points}, got {pair!r}"
            raise DatasetError(path, f"layoutWalls.walls[{k}].{problem}")
        pairs.append(pair)
    order = [pairs[0][0]]
    for k, (start, end) in enumerate(pairs):
        if start != order[-1]:
            problem = f"starts at point {start}, the previous wall ended at {order[-1]}"
            raise DatasetError(path, f"layoutWalls.walls[{k}] {problem}")
        order.append(end)
    if order[-1] != order[0] or len(set(order[:-1])) != len(pairs):
        raise DatasetError(path, "layoutWalls do not form one closed loop through distinct points")
    return order[:-1]


def _heights(label: dict, path: Path) -> tuple[float, float]:
    """(cameraHeight, layoutHeight) in the file's units."""
    camera = positive_number(require_key(label, "cameraHeight", path, "top level"), path, "cameraHeight")
    if "layoutHeight" in label:
        layout = positive_number(label["layoutHeight"], path, "layoutHeight")
    elif "cameraCeilingHeight" in label:
        layout = camera + positive_number(label["cameraCeilingHeight"], path, "cameraCeilingHeight")
    else:
        raise DatasetError(path, "missing key 'layoutHeight' (or 'cameraCeilingHeight')")
    if layout <= camera:
        raise DatasetError(path, f"layoutHeight {layout} is not above cameraHeight {camera}")
    return camera, layout


def read_panoannotator_json(path: Union[str, Path]) -> tuple[NDArray[np.float64], float, Optional[float]]:
    """Parse a label file → (floor polygon (K, 2) canonical, CCW; layout height canonical; camera_height_m).

    Raises:
        DatasetError: unreadable JSON, missing keys, NaN, broken wall chain, < 3 corners,
            self-intersection, camera outside the polygon.
    """
    path = Path(path)
    try:
        label = parse_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(path, f"not readable JSON ({exc})") from None
    camera, layout = _heights(label, path)
    points = require_key(require_key(label, "layoutPoints", path, "top level"), "points", path, "layoutPoints")
    if not isinstance(points, list):
        raise DatasetError(path, "layoutPoints.points must be a list")
    xyz = [require_key(p, "xyz", path, f"layoutPoints.points[{i}]") for i, p in enumerate(points)]
    walls = require_key(require_key(label, "layoutWalls", path, "top level"), "walls", path, "layoutWalls")
    order = _wall_order(walls, len(points), path)
    try:
        corners = np.asarray([xyz[i] for i in order], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DatasetError(path, f"layoutPoints xyz are not numbers ({exc})") from None
    if corners.ndim != 2 or corners.shape[1] != 3:
        raise DatasetError(path, f"layoutPoints xyz must be [x, y, z] triples, got shape {corners.shape}")
    scale = equirect.CANONICAL_CAMERA_HEIGHT / camera
    polygon = as_float_polygon(np.stack([corners[:, 0], -corners[:, 2]], axis=1) * scale, path, "layout")
    check_floor_polygon(polygon, path, "layout", require_camera_inside=True)
    camera_height_m = None if abs(camera - RESCALED_CAMERA_HEIGHT) < 1e-9 else camera
    return orient_counterclockwise(polygon), layout * scale, camera_height_m


def panoannotator_label(sample: LayoutSample) -> dict[str, Any]:
    """The PanoAnnotator JSON object of ``sample``, in metres when ``camera_height_m`` is known."""
    camera = sample.camera_height_m if sample.camera_height_m is not None else RESCALED_CAMERA_HEIGHT
    scale = camera / equirect.CANONICAL_CAMERA_HEIGHT
    clockwise = orient_counterclockwise(sample.floor_polygon)[::-1] * scale
    u = equirect.xy_to_u(clockwise)
    points = [
        {"coords": [float(ui / (2 * np.pi) + 0.5), 0.5], "id": i, "xyz": [float(x), 0.0, float(-y)]}
        for i, ((x, y), ui) in enumerate(zip(clockwise, u))
    ]
    walls = []
    for i, start in enumerate(clockwise):
        end = clockwise[(i + 1) % len(clockwise)]
        edge = end - start
        normal = np.array([edge[1], 0.0, edge[0]]) / np.hypot(*edge)  # (x, y, z) frame: z = −paper y
        walls.append(
            {
                "id": i,
                "pointsIdx": [i, (i + 1) % len(clockwise)],
                "normal": normal.tolist(),
                "planeEquation": [*normal.tolist(), float(-(normal[0] * start[0] - normal[2] * start[1]))],
                "width": float(np.hypot(*edge)),
            }
        )
    layout = sample.layout_height * scale
    return {
        "cameraHeight": camera,
        "layoutHeight": layout,
        "cameraCeilingHeight": layout - camera,
        "layoutPoints": {"num": len(points), "points": points},
        "layoutWalls": {"num": len(walls), "walls": walls},
        "layoutObj2ds": {"num": 0, "obj2ds": []},
    }


def write_panoannotator_json(sample: LayoutSample, path: Union[str, Path]) -> None:
    """Write ``sample``'s layout as a MatterportLayout / PanoAnnotator JSON file."""
    Path(path).write_text(json.dumps(panoannotator_label(sample), indent=2), encoding="utf-8")


def _record(label_path: Path, image_path: Path) -> SampleRecord:
    check_equirectangular(image_path)
    polygon, layout_height, camera_height_m = read_panoannotator_json(label_path)
    return SampleRecord(
        image_path=image_path,
        floor_polygon=polygon,
        layout_height=layout_height,
        camera_height_m=camera_height_m,
        name=image_path.stem,
        extra={"source": "panoannotator", "label_path": str(label_path)},
    )


def load_panoannotator_file(
    label_path: Union[str, Path], image_path: Optional[Union[str, Path]] = None, *, image_height: Optional[int] = None
) -> LayoutSample:
    """Load one label file with its image (default: the same stem next to it, .png or .jpg)."""
    label_path = Path(label_path)
    if image_path is None:
        image_path = next(
            (label_path.with_suffix(s) for s in IMAGE_SUFFIXES if label_path.with_suffix(s).is_file()),
            label_path.with_suffix(".png"),
        )
    return _record(label_path, Path(image_path)).to_sample(image_height)


def load_panoannotator_dir(
    root: Union[str, Path], *, image_dir: str = "image", label_dir: str = "label", image_height: Optional[int] = None
) -> LazySamples:
    """Load ``root/<image_dir>/<stem>.png|jpg`` with ``root/<label_dir>/<stem>[_label].json``.

    This is MatterportLayout as LGT-Net arranges it (``image/`` + ``label/``); the
    MatterportLayout release names labels ``<stem>_label.json``, which is accepted too.
    """
    root = Path(root)
    images, labels = root / image_dir, root / label_dir
    for folder in (images, labels):
        if not folder.is_dir():
            raise DatasetError(folder, "folder not found")
    records = []
    for image_path in sorted(p for p in images.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        candidates = [labels / f"{image_path.stem}.json", labels / f"{image_path.stem}_label.json"]
        label_path = next((c for c in candidates if c.is_file()), None)
        if label_path is None:
            raise DatasetError(candidates[0], f"label for {image_path.name} not found")
        records.append(_record(label_path, image_path))
    return LazySamples(records, image_height)


def load_panoannotator(root: Union[str, Path], *, image_height: Optional[int] = None) -> Sequence[LayoutSample]:
    """MatterportLayout/PanoAnnotator labels at ``root``: one ``.json`` file (its image beside it),
    a folder of labels with their images beside them, or ``image/`` + ``label/`` folders.

    Raises:
        InvalidParameterError: no label found.
    """
    root = Path(root)
    if root.is_file():
        return [load_panoannotator_file(root, image_height=image_height)]
    if (root / "image").is_dir() and (root / "label").is_dir():
        return load_panoannotator_dir(root, image_height=image_height)
    labels = sorted(root.glob("*.json"))
    if not labels:
        raise InvalidParameterError(f"{root}: no MatterportLayout .json labels found")
    return [load_panoannotator_file(label, image_height=image_height) for label in labels]
