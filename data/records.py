"""Parsed labels waiting for their image: loaders validate every label up front and decode lazily."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union, overload

from seg2reg.data.images import read_rgb
from seg2reg.data.sample import LayoutLabel, LayoutSample


@dataclass(frozen=True)
class SampleRecord(LayoutLabel):
    """A fully parsed and validated label (its ``floor_polygon`` counter-clockwise) plus the path of
    its panorama, ``image_path`` (already checked to be 2:1; a keyword argument)."""

    image_path: Path = field(kw_only=True)

    def to_sample(self, image_height: Optional[int] = None) -> LayoutSample:
        """Decode the image (optionally resized to ``image_height`` × 2·``image_height``)."""
        return self.with_image(read_rgb(self.image_path, image_height))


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
