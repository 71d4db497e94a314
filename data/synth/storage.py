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

from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth.config import GENERATOR_VERSION, SynthConfig
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import write_atomically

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
    """Parse and validate one label JSON; errors name the file and the problem."""
    path = Path(label_path)
    try:
        label = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise InvalidParameterError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(label, dict) or label.get("format") != LABEL_FORMAT:
        raise InvalidParameterError(f"{path}: not a seg2reg synthetic label (format must be {LABEL_FORMAT!r})")
    for key in ("image", "floor_polygon", "layout_height", "camera_height_m", "extra", "config"):
        if key not in label:
            raise InvalidParameterError(f"{path}: missing key {key!r}")
    polygon = np.asarray(label["floor_polygon"], dtype=np.float64)
    if polygon.ndim != 2 or polygon.shape[1] != 2 or len(polygon) < 3:
        raise InvalidParameterError(f"{path}: floor_polygon must be a list of ≥ 3 [x, y] pairs")
    return label


def load_sample(label_path: Union[str, Path]) -> LayoutSample:
    """Load one sample (image + label) given its JSON path."""
    path = Path(label_path)
    label = read_label(path)
    image_path = path.with_name(label["image"])
    image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
    if image is None:
        raise InvalidParameterError(f"{path}: image {image_path.name} is missing or unreadable")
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
