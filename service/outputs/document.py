"""The layout JSON document of seg2reg: one layout result (REST, ``seg2reg predict``, batch rows).

Layout JSON, ``schema_version`` 1 (lengths in metres, the paper's floor-plan axes with the
camera at the origin: x = r·sin u, y = r·cos u, see ``seg2reg.service.core.geometry.equirect``)::

    {
      "schema_version": "1",
      "units": "m",
      "floor_polygon": [[x, y], ...],     # K ≥ 3 corners, counter-clockwise, no closing repeat
      "layout_height": 2.8,               # floor-to-ceiling
      "camera_height": 1.6,               # camera-to-floor (the scale the caller gave)
      "area_m2": 17.5,
      "num_corners": 4,
      "wall_lengths_m": [4.2, 3.5, ...],  # wall i runs from corner i to corner i + 1
      "plan_source": "ceiling",           # the boundary the plan was traced from: "ceiling" or "floor"
      "plane_agreement": 0.93,            # IoU of the floor and ceiling reads of the room (low: unreliable);
                                          # null for a decoder that reads the room once (led2)
      "confidence": 0.88,                 # estimated 2D IoU with the true room, 0 to 1 (core/confidence.py);
                                          # null for a baseline decoder
      "wall_confidence": [0.97, 0.12, ...],  # per wall (corner i → i + 1): the share the camera sees and
                                          # both reads confirm; below 0.5 doubtful; null for a raw polygon
      "alignment": null | {"pitch_deg": 4.2, "roll_deg": -1.3, "yaw_deg": 12.5, "confidence": 0.81,
                           "applied": true},  # the upright alignment (null with align "off")
      "primary_polygon": null | [[x, y], ...],   # one vertex per image column, on request
      "model": {"name": ..., "input_height": 512, "input_width": 1024, "decoder": "seg2reg"},
      "timing_ms": {"decode": ..., "align": ..., "preprocess": ..., "network": ..., <layout stages>...},
      "warnings": [{"code": "low_plane_agreement", "message": ...}, ...]   # seg2reg.service.core.quality
    }

Coordinates are rounded to 0.1 mm, timings to 1 µs, alignment angles to 0.01°, the confidences
to 0.001. With ``alignment.applied`` the network saw the panorama levelled: the floor plan is in the
gravity-aligned frame (level, the input's azimuth origin; ``yaw_deg`` is only reported).
"""

from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from seg2reg.service.core.decoders import DECODERS
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.model_metadata import DEFAULT_DECODER, ModelMetadata
from seg2reg.service.core.options import PlanSource
from seg2reg.service.core.quality import layout_warnings

SCHEMA_VERSION = "1"
_COORDINATE_DECIMALS = 4
_TIMING_DECIMALS = 3
_ANGLE_DECIMALS = 2
_CONFIDENCE_DECIMALS = 3

Point = tuple[float, float]


class ModelInfo(BaseModel):
    """Which network produced the layout."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    input_height: int = Field(description="network input height, pixels")
    input_width: int = Field(description="network input width, pixels")
    decoder: str = Field(
        default=DEFAULT_DECODER,
        description=f"the network's decoder, one of {', '.join(DECODERS)} ({DEFAULT_DECODER}: density and volume "
        "rendering; the others are baselines)",
    )

    @classmethod
    def from_metadata(cls, metadata: ModelMetadata) -> "ModelInfo":
        """The public part of a model's metadata."""
        return cls(
            name=metadata.name,
            input_height=metadata.input_height,
            input_width=metadata.input_width,
            decoder=metadata.decoder,
        )


class WarningDetail(BaseModel):
    """One reason to doubt a layout (``seg2reg.service.core.quality``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    code: str = Field(description="stable identifier, e.g. low_plane_agreement")
    message: str


class AlignmentInfo(BaseModel):
    """The upright alignment of the panorama (``seg2reg.service.core.geometry.upright.Alignment``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    pitch_deg: float = Field(
        allow_inf_nan=False, description="elevation of the centre column's direction above the horizon, degrees"
    )
    roll_deg: float = Field(
        allow_inf_nan=False, description="elevation of the right-hand axis (column 3W/4) above the horizon, degrees"
    )
    yaw_deg: float = Field(
        allow_inf_nan=False,
        description="azimuth of the Manhattan wall direction nearest the centre column, degrees in [-45, 45) "
        "(reported only: the floor plan keeps the input's azimuth origin)",
    )
    confidence: float = Field(ge=0, le=1, allow_inf_nan=False, description="trust in the estimate, 0 to 1")
    applied: bool = Field(description="the panorama was levelled before the network")

    @classmethod
    def from_layout(cls, layout: Layout) -> Optional["AlignmentInfo"]:
        """The alignment of ``layout``; None when none was estimated."""
        found = layout.alignment
        if found is None:
            return None
        return cls(
            pitch_deg=round(float(found.pitch_deg), _ANGLE_DECIMALS),
            roll_deg=round(float(found.roll_deg), _ANGLE_DECIMALS),
            yaw_deg=round(float(found.yaw_deg), _ANGLE_DECIMALS),
            confidence=round(float(found.confidence), _CONFIDENCE_DECIMALS),
            applied=layout.alignment_applied,
        )


class LayoutResponse(BaseModel):
    """One room layout (see the module docstring for the document)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    schema_version: Literal["1"] = SCHEMA_VERSION
    units: Literal["m"] = "m"
    floor_polygon: list[Point] = Field(description="floor corners [x, y], metres, counter-clockwise")
    layout_height: float = Field(description="floor-to-ceiling height, metres")
    camera_height: float = Field(description="camera-to-floor height, metres")
    area_m2: float = Field(description="floor area, square metres")
    num_corners: int
    wall_lengths_m: list[float] = Field(
        description="length of wall i, from floor_polygon corner i to corner i + 1 (the last closes the room), metres"
    )
    plan_source: PlanSource = Field(description="the boundary the floor plan was traced from")
    plane_agreement: Optional[float] = Field(
        ge=0,
        le=1,
        description="IoU of the floor-line and ceiling-line reads of the room; low values flag an unreliable layout; "
        "null for a model that reads the room once (decoder led2)",
    )
    confidence: Optional[float] = Field(
        default=None,
        ge=0,
        le=1,
        allow_inf_nan=False,
        description="estimated 2D IoU of this layout with the true room (check layouts lowest first); "
        "null for a baseline decoder",
    )
    wall_confidence: Optional[list[float]] = Field(
        default=None,
        description="per wall (from floor_polygon corner i to corner i + 1): the share of it the camera sees and "
        "both the floor and ceiling reads confirm, 0 to 1 (below 0.5: doubtful); null for a raw polygon",
    )
    alignment: Optional[AlignmentInfo] = Field(
        default=None, description="the upright alignment of the panorama; null when not estimated (align off)"
    )
    primary_polygon: Optional[list[Point]] = Field(
        default=None, description="primary-camera polygon [x, y], metres (one vertex per image column)"
    )
    model: ModelInfo
    timing_ms: dict[str, float] = Field(description="wall time per pipeline stage, milliseconds")
    warnings: list[WarningDetail] = Field(
        default_factory=list, description="reasons to doubt this layout (the CLI prints the same on stderr)"
    )

    @classmethod
    def from_layout(cls, layout: Layout, model: ModelInfo, *, include_primary: bool = False) -> "LayoutResponse":
        """Build the document of ``layout`` produced by ``model``."""
        return cls(
            floor_polygon=_points(layout.floor_polygon),
            layout_height=round(float(layout.layout_height), _COORDINATE_DECIMALS),
            camera_height=float(layout.camera_height),
            area_m2=round(layout.area_m2, _COORDINATE_DECIMALS),
            num_corners=layout.n_vertices,
            wall_lengths_m=np.round(layout.wall_lengths_m, _COORDINATE_DECIMALS).tolist(),
            plan_source=layout.plan_source,
            plane_agreement=None
            if layout.plane_agreement is None
            else round(float(layout.plane_agreement), _COORDINATE_DECIMALS),
            confidence=None if layout.confidence is None else round(float(layout.confidence), _CONFIDENCE_DECIMALS),
            wall_confidence=None
            if layout.wall_confidence is None
            else np.round(layout.wall_confidence, _CONFIDENCE_DECIMALS).tolist(),
            alignment=AlignmentInfo.from_layout(layout),
            primary_polygon=_points(layout.primary_polygon) if include_primary else None,
            model=model,
            timing_ms={stage: round(float(ms), _TIMING_DECIMALS) for stage, ms in layout.timings_ms.items()},
            warnings=[WarningDetail(code=w.code, message=w.message) for w in layout_warnings(layout)],
        )


def _points(polygon: NDArray[np.float64]) -> list[Point]:
    """(K, 2) array → [(x, y), ...] rounded to ``_COORDINATE_DECIMALS``."""
    return [(x, y) for x, y in np.round(np.asarray(polygon, dtype=np.float64), _COORDINATE_DECIMALS).tolist()]
