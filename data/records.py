"""Parsed labels waiting for their image: loaders validate every label up front and decode lazily."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Union, overload

import numpy as np
from numpy.typing import NDArray

from seg2reg.data.images import read_rgb
from seg2reg.data.sample import LayoutSample


@dataclass(frozen=True)
class SampleRecord:
    """A fully parsed and validated label plus the path of its panorama.

    Attributes:
        image_path: the equirectangular image (already checked to be 2:1).
        floor_polygon: (K, 2) float64, paper frame, canonical units, counter-clockwise.
        layout_height: floor-to-ceiling distance, canonical units.
        camera_height_m: camera-to-floor distance in metres, when the dataset knows it.
        visible_polygon: (V, 2) float64 visible-only polygon, canonical units, when known.
        name: sample identifier.
        extra: dataset-specific flags and provenance.
    """

    image_path: Path
    floor_polygon: NDArray[np.float64]
    layout_height: float
    camera_height_m: Optional[float] = None
    visible_polygon: Optional[NDArray[np.float64]] = None
    name: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def to_sample(self, image_height: Optional[int] = None) -> LayoutSample:
        """Decode the image (optionally resized to ``image_height`` × 2·``image_height``)."""
        return LayoutSample(
            image=read_rgb(self.image_path, image_height),
            floor_polygon=self.floor_polygon,
            layout_height=self.layout_height,
            camera_height_m=self.camera_height_m,
            visible_polygon=self.visible_polygon,
            name=self.name,
            extra=self.extra,
        )


class LazySamples(Sequence[LayoutSample]):
    """A read-only sequence of ``LayoutSample`` that decodes each image when it is indexed.

    Labels are parsed and validated when the sequence is built, so a malformed label fails
    at load time; images are decoded on access (a full dataset does not fit in memory).

    Args:
        records: the parsed labels, in dataset order.
        image_height: resize every image to ``image_height`` × 2·``image_height`` pixels;
            ``None`` keeps the stored resolution.
    """

    def __init__(self, records: Sequence[SampleRecord], image_height: Optional[int] = None) -> None:
        self.records: tuple[SampleRecord, ...] = tuple(records)
        self.image_height = image_height

    def __len__(self) -> int:
        return len(self.records)

    @overload
    def __getitem__(self, index: int) -> LayoutSample: ...

    @overload
    def __getitem__(self, index: slice) -> "LazySamples": ...

    def __getitem__(self, index: Union[int, slice]) -> Union[LayoutSample, "LazySamples"]:
        if isinstance(index, slice):
            return LazySamples(self.records[index], self.image_height)
        return self.records[index].to_sample(self.image_height)

    @property
    def names(self) -> list[str]:
        """Sample names in order, without decoding any image."""
        return [record.name for record in self.records]
