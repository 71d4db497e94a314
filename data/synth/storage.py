"""Synthetic samples on disk: ``<name>.jpg`` (or ``.png``) plus ``<name>.json`` with the exact label.

The JSON holds the polygon (canonical units), layout height, camera height (metres), seed,
generator version, image size and the full ``SynthConfig``, so ``rerender`` can reproduce
the image from the label alone.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Optional, Union

import cv2
import numpy as np

from seg2reg.data.errors import DatasetError
from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth.config import GENERATOR_VERSION, SynthConfig
from seg2reg.data.validation import as_float_polygon, check_floor_polygon, positive_number, require_key
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.json_text import parse_json

LABEL_FORMAT = "seg2reg-synth-label/1"
_IMAGE_SUFFIXES = (".jpg", ".png")


def write_sample(
    sample: LayoutSample, out_dir: Union[str, Path], config: SynthConfig | None = None, image_format: str = "jpg"
) -> Path:
    """Write the image and its JSON label; files appear atomically (temporary name, then rename).

    Returns:
        Path of the JSON label.
    """
    if image_format not in ("jpg", "png"):
        raise InvalidParameterError(f"image_format must be 'jpg' or 'png', got {image_format!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = sample.name or "sample"
    image_path = out / f"{name}.{image_format}"
    params = [cv2.IMWRITE_JPEG_QUALITY, 97] if image_format == "jpg" else []
    ok, encoded = cv2.imencode(f".{image_format}", sample.image[..., ::-1], params)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode {image_path}")
    write_atomically(image_path, encoded.tobytes())
    label = {
        "format": LABEL_FORMAT,
        "name": name,
        "image": image_path.name,
        "image_size": list(sample.image.shape[:2]),
        "floor_polygon": np.asarray(sample.floor_polygon, dtype=np.float64).tolist(),
        "layout_height": float(sample.layout_height),
        "camera_height_m": sample.camera_height_m,
        "extra": {k: v for k, v in sample.extra.items() if not isinstance(v, np.ndarray)},
        "config": (config or SynthConfig()).to_dict(),
    }
    label_path = out / f"{name}.json"
    write_atomically(label_path, json.dumps(label, indent=1).encode())
    return label_path


def read_label(label_path: Union[str, Path]) -> dict[str, Any]:
    """Parse and validate one label JSON.

    Raises:
        DatasetError: not JSON, not a synthetic label, a key missing, an image name that is not a
            plain file name, a polygon that is not a simple ring around the camera, or a height
            that is not a positive number; the message names the file and the problem.
    """
    path = Path(label_path)
    try:
        label = parse_json(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(path, f"not valid JSON ({exc})") from exc
    if not isinstance(label, dict) or label.get("format") != LABEL_FORMAT:
        raise DatasetError(path, f"not a seg2reg synthetic label (format must be {LABEL_FORMAT!r})")
    for key in ("image", "floor_polygon", "layout_height", "camera_height_m", "extra", "config"):
        require_key(label, key, path, "label")
    image = label["image"]
    if not isinstance(image, str) or not image or Path(image).name != image:
        raise DatasetError(path, f"image must be a file name beside the label, got {image!r}")
    polygon = as_float_polygon(label["floor_polygon"], path, "floor_polygon")
    check_floor_polygon(polygon, path, "floor_polygon", require_camera_inside=True)
    positive_number(label["layout_height"], path, "layout_height")
    if label["camera_height_m"] is not None:
        positive_number(label["camera_height_m"], path, "camera_height_m")
    if not isinstance(label["extra"], dict) or not isinstance(label["config"], dict):
        raise DatasetError(path, "extra and config must be objects")
    return label


def load_sample(label_path: Union[str, Path]) -> LayoutSample:
    """Load one sample (image + label) given its JSON path."""
    path = Path(label_path)
    label = read_label(path)
    image_path = path.with_name(label["image"])
    image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(path, f"image {image_path.name} is missing or unreadable")
    extra = dict(label["extra"])
    extra["config"] = label["config"]
    return LayoutSample(
        image=np.ascontiguousarray(image[..., ::-1]),
        floor_polygon=np.asarray(label["floor_polygon"], dtype=np.float64),
        layout_height=float(label["layout_height"]),
        camera_height_m=None if label["camera_height_m"] is None else float(label["camera_height_m"]),
        name=str(label.get("name", path.stem)),
        extra=extra,
    )


class StoredSyntheticRooms(Sequence[LayoutSample]):
    """The samples of a ``seg2reg synth`` folder in label-name order, each read when indexed.

    Args:
        root: the folder.
        image_height: resize to H × 2H on load; None keeps the stored size.

    Raises:
        InvalidParameterError: ``root`` is not a directory.
    """

    def __init__(self, root: Union[str, Path], image_height: Optional[int] = None) -> None:
        folder = Path(root)
        if not folder.is_dir():
            raise InvalidParameterError(f"{folder}: not a directory")
        self.labels = sorted(folder.glob("*.json"))
        self.image_height = image_height

    def __len__(self) -> int:
        return len(self.labels)

    def __getitem__(self, index: int) -> LayoutSample:  # type: ignore[override]
        sample = load_sample(self.labels[index])
        if self.image_height is None or sample.image.shape[0] == self.image_height:
            return sample
        size = (2 * self.image_height, self.image_height)
        return dataclasses.replace(sample, image=cv2.resize(sample.image, size, interpolation=cv2.INTER_AREA))


def load_synthetic_dir(root: Union[str, Path], image_height: Optional[int] = None) -> StoredSyntheticRooms:
    """Every sample under ``root`` in sorted label-name order (``StoredSyntheticRooms``)."""
    return StoredSyntheticRooms(root, image_height)


def rerender(label_path: Union[str, Path]) -> LayoutSample:
    """Re-generate the sample a label describes (same seed, size and config).

    Raises:
        InvalidParameterError: the label was written by another generator version, whose
            images this generator cannot reproduce.
    """
    from seg2reg.data.synth.generator import generate_sample

    label = read_label(label_path)
    version = label["extra"].get("generator_version")
    if version != GENERATOR_VERSION:
        raise InvalidParameterError(
            f"{label_path}: written by generator version {version!r}; this is version {GENERATOR_VERSION!r}, "
            "which renders another image for the same seed"
        )
    height, width = label["image_size"]
    return generate_sample(int(label["extra"]["seed"]), height, width, SynthConfig.from_dict(label["config"]))
