"""Zillow Indoor Dataset (ZInD) loader: ``zind_data.json`` tours → ``LayoutSample``.

ZInD conventions (checked by drawing them on the images, see ``overlay``):

* Local frame per pano, camera at (0, 0), units of camera heights (``camera_height`` is 1.0).
* ZInD's column angle is θ = atan2(−x, y), the paper's is u = atan2(x, y)
  (``seg2reg.service.core.geometry.equirect``), so the ZInD frame is mirrored: a ZInD vertex
  (x, y) is the paper point (−x, y). Both place θ = u = 0 at the centre column.
* Canonical units put the camera 1.6 above the floor: multiply by 1.6 / ``camera_height``.
  The ceiling is ``ceiling_height`` above the floor in the same units.
* Metres: ``camera_height_m = camera_height · floor_plan_transformation.scale ·
  scale_meters_per_coordinate[floor]``.
* ``layout_raw`` lists vertices in increasing column order, ``layout_complete`` and
  ``layout_visible`` in decreasing order; the loader stores every polygon counter-clockwise.
* ``layout_visible`` is missing when the pano is outside its room; such panos are skipped
  for ``layout="visible"``.

Folder layouts: a *tour* folder holds ``zind_data.json`` and ``panos/``; a *dataset* folder
holds one tour folder per home id (``0000``, ``0001``, …) and usually ``zind_partition.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Literal, Optional, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from seg2reg.data.errors import DatasetError
from seg2reg.data.images import check_equirectangular
from seg2reg.data.records import LazySamples, SampleRecord
from seg2reg.data.validation import as_float_polygon, check_floor_polygon, positive_number, require_key
from seg2reg.service.core.geometry.equirect import CANONICAL_CAMERA_HEIGHT
from seg2reg.service.core.geometry.polygon import orient_counterclockwise

ZindLayout = Literal["raw", "complete", "visible"]
ZIND_LAYOUTS: tuple[str, ...] = ("raw", "complete", "visible")
ZIND_PARTITIONS: tuple[str, ...] = ("train", "val", "test")
ANNOTATION_FILE = "zind_data.json"
PARTITION_FILE = "zind_partition.json"


@dataclass(frozen=True)
class ZindFilter:
    """Which panos of a tour become samples.

    Attributes:
        layout: which polygon is the floor polygon: ``raw`` (the annotator's partial room),
            ``complete`` (the merged room) or ``visible`` (the part seen from the pano).
        primary_only: keep only ``is_primary`` panos (one per partial room).
        inside_only: keep only ``is_inside`` panos, and require the camera inside the polygon.
        flat_ceiling_only: keep only ``is_ceiling_flat`` panos.
    """

    layout: ZindLayout = "raw"
    primary_only: bool = True
    inside_only: bool = True
    flat_ceiling_only: bool = False

    def __post_init__(self) -> None:
        if self.layout not in ZIND_LAYOUTS:
            raise ValueError(f"unknown ZInD layout {self.layout!r}; choose one of {ZIND_LAYOUTS}")


def zind_to_canonical(vertices: ArrayLike, camera_height: float) -> NDArray[np.float64]:
    """ZInD local vertices (K, 2), camera-height units → paper frame, canonical units, CCW.

    Returns:
        (K, 2) float64: (−x, y) · 1.6 / camera_height, counter-clockwise.
    """
    v = np.asarray(vertices, dtype=np.float64)
    return orient_counterclockwise(np.stack([-v[:, 0], v[:, 1]], axis=1) * (CANONICAL_CAMERA_HEIGHT / camera_height))


def _normalise_home_id(home_id: str) -> str:
    return home_id.zfill(4) if home_id.isdigit() else home_id


def _tours(root: Path, home_id: Optional[str]) -> list[tuple[str, Path, bool]]:
    """(home id, tour folder, is the root itself a tour) for every tour under ``root``."""
    if (root / ANNOTATION_FILE).is_file():
        return [(_normalise_home_id(home_id or root.name), root, True)]
    if not root.is_dir():
        raise DatasetError(root, "ZInD folder not found")
    tours = [(_normalise_home_id(d.name), d, False) for d in sorted(root.iterdir()) if (d / ANNOTATION_FILE).is_file()]
    if not tours:
        raise DatasetError(root, f"no {ANNOTATION_FILE} here nor in any sub-folder")
    return tours


def _read_json(path: Path) -> Any:
    try:
        with path.open(encoding="utf-8") as stream:
            return json.load(stream)
    except (OSError, json.JSONDecodeError) as exc:
        raise DatasetError(path, f"not readable JSON ({exc})") from None


def _partition_homes(root: Path, partition: str, partition_file: Optional[Path]) -> tuple[Path, dict[str, str]]:
    """(partition file, {home id: split}) of the official split file."""
    if partition not in ZIND_PARTITIONS:
        raise ValueError(f"unknown ZInD partition {partition!r}; choose one of {ZIND_PARTITIONS}")
    candidates = [root / PARTITION_FILE, root.parent / PARTITION_FILE] if partition_file is None else [partition_file]
    path = next((Path(c) for c in candidates if Path(c).is_file()), None)
    if path is None:
        raise DatasetError(candidates[0], "partition file not found")
    splits = _read_json(path)
    homes: dict[str, str] = {}
    for split in ZIND_PARTITIONS:
        ids = require_key(splits, split, path, "partition file")
        if not isinstance(ids, list):
            raise DatasetError(path, f"'{split}' must be a list of home ids")
        homes.update({_normalise_home_id(str(h)): split for h in ids})
    return path, homes


def _annotated_panos(data: Any, path: Path) -> Iterator[tuple[tuple[str, str, str, str], dict]]:
    """((floor, complete room, partial room, pano), annotation) in file order."""
    merger = require_key(data, "merger", path, "top level")
    for floor, rooms in _items(merger, path, "merger"):
        for complete, partials in _items(rooms, path, floor):
            for partial, panos in _items(partials, path, f"{floor}/{complete}"):
                for pano, annotation in _items(panos, path, f"{floor}/{complete}/{partial}"):
                    yield (floor, complete, partial, pano), annotation


def _items(mapping: Any, path: Path, where: str) -> list[tuple[str, Any]]:
    if not isinstance(mapping, dict):
        raise DatasetError(path, f"{where}: expected an object, got {type(mapping).__name__}")
    return list(mapping.items())


def _flag(annotation: dict, key: str, path: Path, where: str) -> bool:
    value = require_key(annotation, key, path, where)
    if not isinstance(value, bool):
        raise DatasetError(path, f"{where}: '{key}' must be true or false, got {value!r}")
    return value


def _keep(annotation: dict, chosen: ZindFilter, path: Path, where: str) -> bool:
    if chosen.primary_only and not _flag(annotation, "is_primary", path, where):
        return False
    if chosen.inside_only and not _flag(annotation, "is_inside", path, where):
        return False
    if chosen.flat_ceiling_only and not _flag(annotation, "is_ceiling_flat", path, where):
        return False
    return f"layout_{chosen.layout}" in annotation


def _layout_polygon(
    annotation: dict, layout: str, camera_height: float, path: Path, where: str, require_camera_inside: bool
) -> NDArray[np.float64]:
    what = f"{where} layout_{layout}"
    entry = require_key(annotation, f"layout_{layout}", path, where)
    vertices = as_float_polygon(require_key(entry, "vertices", path, what), path, what)
    polygon = zind_to_canonical(vertices, camera_height)
    check_floor_polygon(polygon, path, what, require_camera_inside=require_camera_inside)
    return polygon


def _positive_field(annotation: dict, key: str, path: Path, where: str) -> float:
    return positive_number(require_key(annotation, key, path, where), path, f"{where} {key}")


def _metres_per_unit(data: dict, floor: str, annotation: dict, path: Path, where: str) -> Optional[float]:
    per_coordinate = data.get("scale_meters_per_coordinate", {}).get(floor)
    if per_coordinate is None:
        return None
    transformation = require_key(annotation, "floor_plan_transformation", path, where)
    scale = positive_number(require_key(transformation, "scale", path, where), path, f"{where} floor-plan scale")
    return scale * positive_number(per_coordinate, path, f"scale_meters_per_coordinate[{floor}]")


def _pano_record(
    data: dict,
    keys: tuple[str, str, str, str],
    annotation: dict,
    tour: Path,
    path: Path,
    chosen: ZindFilter,
    name: str,
    home: str,
) -> SampleRecord:
    floor, complete, partial, pano = keys
    where = "/".join(keys)
    camera_height = _positive_field(annotation, "camera_height", path, where)
    ceiling = _positive_field(annotation, "ceiling_height", path, where)
    inside = chosen.inside_only
    polygon = _layout_polygon(annotation, chosen.layout, camera_height, path, where, inside)
    visible = None
    if "layout_visible" in annotation:
        visible = _layout_polygon(annotation, "visible", camera_height, path, where, inside)
    image_path = tour / str(require_key(annotation, "image_path", path, where))
    check_equirectangular(image_path)
    metres_per_unit = _metres_per_unit(data, floor, annotation, path, where)
    extra = {
        "source": "zind",
        "home_id": home,
        "floor": floor,
        "complete_room": complete,
        "partial_room": partial,
        "pano": pano,
        "layout": chosen.layout,
        "label": annotation.get("label"),
        "is_primary": annotation.get("is_primary"),
        "is_inside": annotation.get("is_inside"),
        "is_ceiling_flat": annotation.get("is_ceiling_flat"),
        "n_internal": len(annotation.get("layout_complete", {}).get("internal", [])),
    }
    return SampleRecord(
        image_path=image_path,
        floor_polygon=polygon,
        layout_height=ceiling * CANONICAL_CAMERA_HEIGHT / camera_height,
        camera_height_m=None if metres_per_unit is None else camera_height * metres_per_unit,
        visible_polygon=visible,
        name=name,
        extra=extra,
    )


def zind_records(
    root: Union[str, Path],
    chosen: ZindFilter = ZindFilter(),
    *,
    partition: Optional[str] = None,
    partition_file: Optional[Union[str, Path]] = None,
    home_id: Optional[str] = None,
) -> list[SampleRecord]:
    """Parse and validate the labels of every selected pano, without decoding images.

    Args: as ``load_zind``.

    Returns:
        One ``SampleRecord`` per selected pano, tours in home-id order, panos in file order.
    """
    root = Path(root)
    tours = _tours(root, home_id)
    if partition is not None:
        split_path, homes = _partition_homes(root, partition, None if partition_file is None else Path(partition_file))
        for home, tour, _ in tours:
            if home not in homes:
                raise DatasetError(split_path, f"home '{home}' ({tour}) is in none of {ZIND_PARTITIONS}")
        tours = [t for t in tours if homes[t[0]] == partition]
    records = []
    for home, tour, is_single in tours:
        path = tour / ANNOTATION_FILE
        data = _read_json(path)
        for keys, annotation in _annotated_panos(data, path):
            if not _keep(annotation, chosen, path, "/".join(keys)):
                continue
            stem = f"{keys[0]}/{keys[2]}/{keys[3]}"
            name = stem if is_single else f"{home}/{stem}"
            records.append(_pano_record(data, keys, annotation, tour, path, chosen, name, home))
    return records


def load_zind(
    root: Union[str, Path],
    *,
    layout: ZindLayout = "raw",
    primary_only: bool = True,
    inside_only: bool = True,
    flat_ceiling_only: bool = False,
    partition: Optional[str] = None,
    partition_file: Optional[Union[str, Path]] = None,
    home_id: Optional[str] = None,
    image_height: Optional[int] = None,
) -> LazySamples:
    """Load ZInD panos as ``LayoutSample`` (labels validated now, images decoded on access).

    Args:
        root: a tour folder (holding ``zind_data.json``) or a dataset folder of tour folders.
        layout, primary_only, inside_only, flat_ceiling_only: see ``ZindFilter``.
        partition: keep only homes of this split (``train``, ``val`` or ``test``) of the
            official ``zind_partition.json``.
        partition_file: the split file; default ``root/zind_partition.json``, else
            ``root/../zind_partition.json``.
        home_id: home id of a tour folder whose name is not its id (e.g. ``"0000"``).
        image_height: resize images to ``image_height`` × 2·``image_height``.

    Returns:
        Samples named ``floor_01/partial_room_01/pano_15`` (tour folder) or
        ``0000/floor_01/partial_room_01/pano_15`` (dataset folder); ``visible_polygon`` is
        ``layout_visible`` where present; ``extra`` holds the ZInD flags.

    Raises:
        DatasetError: a file is missing or a label is malformed (missing key, NaN, fewer
            than 3 vertices, self-intersection, camera outside the polygon of an inside
            pano, non-2:1 image).
    """
    chosen = ZindFilter(layout, primary_only, inside_only, flat_ceiling_only)
    records = zind_records(root, chosen, partition=partition, partition_file=partition_file, home_id=home_id)
    return LazySamples(records, image_height)


def zind_filter_counts(root: Union[str, Path], **kwargs: Any) -> dict[tuple[str, bool, bool], int]:
    """How many samples each (layout, primary_only, inside_only) filter yields under ``root``.

    Args:
        root: as ``load_zind``.
        **kwargs: ``flat_ceiling_only``, ``partition``, ``partition_file``, ``home_id``.

    Returns:
        {(layout, primary_only, inside_only): sample count} for all 12 combinations.
    """
    flat = kwargs.pop("flat_ceiling_only", False)
    return {
        (layout, primary, inside): len(zind_records(root, ZindFilter(layout, primary, inside, flat), **kwargs))
        for layout in ZIND_LAYOUTS
        for primary in (True, False)
        for inside in (True, False)
    }
