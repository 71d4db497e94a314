"""A user's labelled panoramas: a folder of images, each with a layout file beside it.

The folder form ``seg2reg finetune`` trains on and ``seg2reg evaluate --dataset labelled`` scores.
Each panorama ``<stem>.<jpg|jpeg|png|webp>`` takes the first label found beside it of:

1. ``<stem>.edited.json``: seg2reg's layout JSON as the web editor saves a correction
   (``"source": "edited"``);
2. ``<stem>.json``: seg2reg's layout JSON as ``seg2reg predict --out`` writes it (or a copy
   corrected by hand);
3. ``<stem>.txt``: a HorizonNet ``label_cor`` file (corner pixel pairs).

seg2reg's layout JSON (``seg2reg.service.outputs.document``) holds the floor polygon and the layout height
in metres with the ``camera_height`` they were scaled by; they become canonical units (camera
1.6 above the floor) by the factor 1.6 / ``camera_height``. With ``alignment.applied`` the polygon
is in the gravity-aligned frame, so the image is levelled with the same rotation (rebuilt from
``pitch_deg`` and ``roll_deg`` by ``rectify.tilt_to_rotation``) before training on it.

Every label is validated when the folder is read, and the first bad one raises ``DatasetError``
naming the file and the reason: a missing or unreadable image, an image that is not 2:1, a
polygon that is not simple, one that runs clockwise (seg2reg's JSON is counter-clockwise),
a camera outside the room, a ceiling below the camera, a camera height outside
``CAMERA_HEIGHT_RANGE_M`` or a room higher than ``MAX_LAYOUT_HEIGHT_M`` (the editor's bounds).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, Optional, Union

import numpy as np
import shapely

from seg2reg.data.errors import DatasetError
from seg2reg.data.horizonnet_folders import _record as horizonnet_record
from seg2reg.data.images import check_equirectangular, read_rgb
from seg2reg.data.records import LazySamples, SampleRecord
from seg2reg.data.sample import LayoutSample
from seg2reg.data.validation import as_float_polygon, check_floor_polygon, positive_number, require_key
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.equirect import CANONICAL_CAMERA_HEIGHT
from seg2reg.service.core.geometry.rectify import rectify_panorama, tilt_to_rotation
from seg2reg.service.core.json_text import parse_json
from seg2reg.service.core.options import CAMERA_HEIGHT_RANGE_M, MAX_LAYOUT_HEIGHT_M
from seg2reg.service.outputs import is_written_picture

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".webp")
EDITED_SUFFIX = ".edited.json"
LABEL_SUFFIXES = (EDITED_SUFFIX, ".json", ".txt")
"""Label files beside ``<stem>.<image suffix>``, in order of preference."""
SPLITS = ("all", "train", "holdout")


def label_path_for(image_path: Path) -> Optional[Path]:
    """The label of ``image_path`` (module docstring order), or None when it has none."""
    for suffix in LABEL_SUFFIXES:
        candidate = image_path.with_name(image_path.stem + suffix)
        if candidate.is_file():
            return candidate
    return None


def _read_json(path: Path) -> dict[str, Any]:
    try:
        document = parse_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise DatasetError(path, f"not a readable JSON file ({exc})") from None
    if not isinstance(document, dict):
        raise DatasetError(path, "expected a seg2reg layout JSON object")
    return document


def _alignment(document: dict[str, Any], path: Path) -> Optional[tuple[float, float]]:
    alignment = document.get("alignment")
    if not isinstance(alignment, dict) or not alignment.get("applied"):
        return None
    try:
        return float(alignment["pitch_deg"]), float(alignment["roll_deg"])
    except (KeyError, TypeError, ValueError):
        raise DatasetError(path, "alignment.applied is true but pitch_deg/roll_deg are missing") from None


def layout_json_record(image_path: Path, label_path: Path) -> SampleRecord:
    """Parse and validate one seg2reg layout JSON label of ``image_path`` (module docstring)."""
    check_equirectangular(image_path)
    document = _read_json(label_path)
    camera_height_m = positive_number(
        require_key(document, "camera_height", label_path, "layout"), label_path, "camera_height"
    )
    polygon_m = as_float_polygon(
        require_key(document, "floor_polygon", label_path, "layout"), label_path, "floor_polygon"
    )
    layout_height_m = positive_number(
        require_key(document, "layout_height", label_path, "layout"), label_path, "layout_height"
    )
    check_floor_polygon(polygon_m, label_path, "floor_polygon", require_camera_inside=True)
    if shapely.Polygon(polygon_m).exterior.is_ccw is False:
        raise DatasetError(
            label_path, "floor_polygon runs clockwise; seg2reg's layout JSON lists corners counter-clockwise"
        )
    low, high = CAMERA_HEIGHT_RANGE_M
    if not low <= camera_height_m <= high:
        raise DatasetError(label_path, f"camera_height {camera_height_m} m is outside {low}–{high} m")
    if layout_height_m > MAX_LAYOUT_HEIGHT_M:
        raise DatasetError(label_path, f"layout_height {layout_height_m} m is over {MAX_LAYOUT_HEIGHT_M:g} m")
    if not layout_height_m > camera_height_m:
        raise DatasetError(
            label_path, f"layout_height {layout_height_m} m puts the ceiling below the camera ({camera_height_m} m)"
        )
    scale = CANONICAL_CAMERA_HEIGHT / camera_height_m
    extra = {
        "source": str(document.get("source", "predicted")),
        "label_path": str(label_path),
        "n_corners": len(polygon_m),
        "alignment": _alignment(document, label_path),
    }
    return SampleRecord(
        image_path=image_path,
        floor_polygon=polygon_m * scale,
        layout_height=layout_height_m * scale,
        camera_height_m=camera_height_m,
        name=image_path.stem,
        extra=extra,
    )


class LabelledSamples(LazySamples):
    """``LazySamples`` that level an image whose label was made on the aligned panorama."""

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return LabelledSamples(self.records[index], self.image_height)
        record = self.records[index]
        sample = record.to_sample(self.image_height)
        angles = record.extra.get("alignment")
        if angles is None:
            return sample
        image = rectify_panorama(read_rgb(record.image_path, self.image_height), tilt_to_rotation(*angles))
        return LayoutSample(
            image=np.ascontiguousarray(image),
            floor_polygon=sample.floor_polygon,
            layout_height=sample.layout_height,
            camera_height_m=sample.camera_height_m,
            name=sample.name,
            extra=sample.extra,
        )


def _images(root: Path) -> list[Path]:
    if not root.is_dir():
        raise DatasetError(root, "folder of labelled panoramas not found")
    found = (p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    return sorted(p for p in found if not is_written_picture(p.name))  # not an earlier run's overlays


def _record(image_path: Path, label_path: Path) -> SampleRecord:
    if label_path.suffix == ".txt":
        return horizonnet_record(image_path, label_path, "mean", True)
    return layout_json_record(image_path, label_path)


def _orphan_labels(root: Path, images: list[Path]) -> list[Path]:
    """Label files whose image is missing."""
    stems = {image.with_suffix("") for image in images}
    labels = [p for p in root.rglob("*.json") if p.is_file()]
    return [
        p
        for p in labels
        if Path(str(p)[: -len(EDITED_SUFFIX)] if p.name.endswith(EDITED_SUFFIX) else p.with_suffix("")) not in stems
    ]


def room_group(image_path: Path, root: Path) -> str:
    """The group a panorama is held out with: its first subfolder under ``root``, else its stem.

    Panoramas of one room (or home) kept in one subfolder are never split between training and
    held-out sets."""
    parts = image_path.relative_to(root).parts
    return parts[0] if len(parts) > 1 else image_path.stem


def holdout_groups(groups: list[str], fraction: float, seed: int) -> set[str]:
    """The ⌈fraction · G⌉ groups (at least one when fraction > 0) drawn by ``seed`` to be held out."""
    unique = sorted(set(groups))
    if fraction <= 0.0:
        return set()
    keyed = sorted(unique, key=lambda g: hashlib.sha256(f"{seed}/{g}".encode()).hexdigest())
    held = math.ceil(round(fraction * len(unique), 9))  # 0.28 · 25 is 7.000000000000001 in floating point
    return set(keyed[: max(1, held)])


def _split(records: list[SampleRecord], root: Path, split: str, fraction: float, seed: int) -> list[SampleRecord]:
    if split not in SPLITS:
        raise InvalidParameterError(f"split must be one of {SPLITS}, got {split!r}")
    if not 0.0 <= fraction < 1.0:
        raise InvalidParameterError(f"holdout_fraction must be in [0, 1), got {fraction}")
    groups = [room_group(r.image_path, root) for r in records]
    held = holdout_groups(groups, fraction, seed)
    if split == "all":
        return records
    if fraction > 0 and len(held) == len(set(groups)):
        raise DatasetError(root, f"holding out {fraction} of {len(set(groups))} group(s) leaves nothing to train on")
    keep = split == "holdout"
    return [r for r, g in zip(records, groups) if (g in held) == keep]


def load_labelled_dir(
    root: Union[str, Path],
    *,
    image_height: Optional[int] = None,
    require_labels: bool = False,
    split: str = "all",
    holdout_fraction: float = 0.0,
    split_seed: int = 0,
) -> LabelledSamples:
    """Load a folder (searched recursively) of panoramas and their layout files.

    Args:
        root: the folder.
        image_height: resize images to ``image_height`` × 2·``image_height``.
        require_labels: a panorama without a label is an error (else it is left out).
        split: ``all``, or ``train`` / ``holdout``: the panoramas outside / inside the groups
            (``room_group``) that ``holdout_fraction`` and ``split_seed`` hold out.
        holdout_fraction: in [0, 1), the share of groups held out.
        split_seed: which groups are held out.

    Returns:
        Samples named by image stem, in path order; ``extra["source"]`` is the label's
        ``source`` (``edited``, ``predicted``, …; ``horizonnet`` for ``label_cor``).

    Raises:
        DatasetError: no labelled panorama, a label without its image, a panorama without a
            label (with ``require_labels``), or a bad label (module docstring).
    """
    root = Path(root)
    images = _images(root)
    orphans = _orphan_labels(root, images)
    if orphans:
        raise DatasetError(
            orphans[0], "layout file without its panorama (expected an image of the same stem beside it)"
        )
    records = []
    for image_path in images:
        label_path = label_path_for(image_path)
        if label_path is None:
            if require_labels:
                raise DatasetError(image_path, f"no label beside it (one of {', '.join(LABEL_SUFFIXES)})")
            continue
        records.append(_record(image_path, label_path))
    records = _split(records, root, split, float(holdout_fraction), int(split_seed))
    if not records:
        raise DatasetError(root, f"no labelled panorama (an image with one of {', '.join(LABEL_SUFFIXES)} beside it)")
    return LabelledSamples(records, image_height)


def labels_digest(samples: LazySamples) -> str:
    """SHA-256 over every sample's image bytes and label bytes, in order (a labelled set's identity)."""
    digest = hashlib.sha256()
    for record in samples.records:
        digest.update(record.image_path.read_bytes())
        label_path = record.extra.get("label_path")
        if label_path:
            digest.update(Path(label_path).read_bytes())
    return digest.hexdigest()
