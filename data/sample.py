"""``LayoutSample``: the one sample type every loader yields and every augmentation maps."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Mapping, Optional

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.geometry.equirect import CANONICAL_CAMERA_HEIGHT


@dataclass(frozen=True)
class LayoutLabel:
    """The room layout of one panorama without its pixels: what a ``LayoutSample`` holds beside its
    image, and a loader's ``records.SampleRecord`` beside the image's path.

    Attributes:
        floor_polygon: (K, 2) float64 floor-plan corners in the paper's frame
            (``seg2reg.service.core.geometry.equirect``), canonical units: the camera is at the
            origin, 1.6 above the floor.
        layout_height: floor-to-ceiling distance, canonical units.
        camera_height_m: true camera-to-floor distance in metres, when known.
        visible_polygon: (V, 2) float64 visible-only polygon (canonical units), when known.
        name: identifier (file stem, ``tour/pano``, or ``synth-<seed>``).
        extra: loader-specific provenance (seed, generator version, flags).
    """

    floor_polygon: NDArray[np.float64]
    layout_height: float
    camera_height_m: Optional[float] = None
    visible_polygon: Optional[NDArray[np.float64]] = None
    name: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def with_image(self, image: NDArray[np.uint8]) -> LayoutSample:
        """The sample of this label and its decoded panorama ``image``."""
        return LayoutSample(image, **{f.name: getattr(self, f.name) for f in fields(LayoutLabel)})


@dataclass(frozen=True)
class _Panorama:
    """The pixels of a ``LayoutSample``, its first field."""

    image: NDArray[np.uint8]


@dataclass(frozen=True)
class LayoutSample(LayoutLabel, _Panorama):
    """One equirectangular panorama with its room layout: ``LayoutSample(image, floor_polygon,
    layout_height, ...)``, the image first and then the ``LayoutLabel`` fields (a dataclass takes
    the fields of its last base first).

    Attributes:
        image: (H, W, 3) uint8 RGB, W = 2H, upright equirectangular.
    """

    def __post_init__(self) -> None:
        image, polygon = self.image, self.floor_polygon
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"{self.name}: image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
        if image.shape[1] != 2 * image.shape[0]:
            raise ValueError(f"{self.name}: image must be H×2H, got {image.shape[:2]}")
        if polygon.ndim != 2 or polygon.shape[1] != 2 or polygon.shape[0] < 3:
            raise ValueError(f"{self.name}: floor_polygon must be (K≥3, 2), got {polygon.shape}")
        if not self.layout_height > 0:
            raise ValueError(f"{self.name}: layout_height must be > 0, got {self.layout_height}")

    @property
    def camera_height(self) -> float:
        """Canonical camera height (always 1.6); metres are in ``camera_height_m``."""
        return CANONICAL_CAMERA_HEIGHT
