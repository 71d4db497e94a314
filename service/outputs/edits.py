"""A layout a person corrected (the web editor's): validated, turned back into a ``Layout``, and its
JSON document, so that an edit exports through the same writers as a prediction.

The posted document is seg2reg's layout JSON (``seg2reg.service.outputs.document``, what ``POST /layout``
and ``seg2reg predict --out`` give) with the corners, the height or both changed; its other keys
(area, wall lengths, warnings, timings…) are recomputed or dropped, never trusted. It must be:

* a ``floor_polygon`` of 3 to ``MAX_CORNERS`` finite corners, metres, forming a simple polygon
  (no edge crossing another, no repeated corner) of positive area with the camera (the origin)
  inside, either orientation (it is stored counter-clockwise);
* a ``camera_height`` within ``CAMERA_HEIGHT_RANGE_M`` and a ``layout_height`` above it, at most
  ``MAX_LAYOUT_HEIGHT_M``;
* optionally the prediction's ``alignment`` (kept: with ``applied`` the polygon is in the levelled
  frame, whose rotation is rebuilt from ``pitch_deg`` and ``roll_deg``), ``plan_source`` and ``model``.

Anything else is ``InvalidLayoutError`` (HTTP 422 ``invalid_layout``) with the reason.

``edited_document`` is ``LayoutResponse`` of the edited layout plus ``"source": "edited"``: the label
``seg2reg.data.labelled`` reads as ``<stem>.edited.json``. It has no ``plane_agreement`` (null: no
network read this polygon) and no timings.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
import shapely
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.geometry.rectify import tilt_to_rotation
from seg2reg.service.core.geometry.upright import Alignment
from seg2reg.service.core.json_text import parse_json
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import CAMERA_HEIGHT_RANGE_M, MAX_LAYOUT_HEIGHT_M, PlanSource
from seg2reg.service.outputs.document import AlignmentInfo, LayoutResponse, ModelInfo

MAX_CORNERS = 256
"""Most corners an edited floor polygon may have (the editor's rooms have tens)."""

MAX_DOCUMENT_BYTES = 1 << 20
"""Largest accepted layout document, bytes (256 corners take about 10 KB)."""

EDITED_SOURCE = "edited"


class InvalidLayoutError(InvalidParameterError, code="invalid_layout"):
    """A posted layout that is not a room (see the module docstring); HTTP 422."""


class EditedLayout(BaseModel):
    """The keys of a posted layout document that an edit keeps; the others are ignored."""

    model_config = ConfigDict(frozen=True, extra="ignore")

    floor_polygon: list[tuple[float, float]] = Field(min_length=3, max_length=MAX_CORNERS)
    layout_height: float = Field(gt=0, le=MAX_LAYOUT_HEIGHT_M, allow_inf_nan=False)
    camera_height: float = Field(ge=CAMERA_HEIGHT_RANGE_M[0], le=CAMERA_HEIGHT_RANGE_M[1], allow_inf_nan=False)
    plan_source: PlanSource = "ceiling"
    alignment: Optional[AlignmentInfo] = None
    model: Optional[ModelInfo] = None


def parse_edited_layout(text: str) -> EditedLayout:
    """The posted document ``text`` (JSON) checked for types and ranges; ``InvalidLayoutError`` else."""
    if len(text.encode("utf-8")) > MAX_DOCUMENT_BYTES:
        raise InvalidLayoutError(f"the layout document exceeds {MAX_DOCUMENT_BYTES} bytes")
    try:
        document = parse_json(text)
    except ValueError as exc:
        raise InvalidLayoutError(f"the layout is not JSON: {exc}") from None
    if not isinstance(document, dict):
        raise InvalidLayoutError("the layout must be a JSON object (seg2reg's layout document)")
    try:
        return EditedLayout.model_validate(document)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(part) for part in error['loc']) or 'layout'}: {error['msg']}" for error in exc.errors()
        )
        raise InvalidLayoutError(f"invalid layout: {problems}") from None


def _checked_polygon(points: list[tuple[float, float]]) -> NDArray[np.float64]:
    """The corners as (K, 2) counter-clockwise after the simple-polygon and camera checks."""
    polygon = np.asarray(points, dtype=np.float64)
    if not np.isfinite(polygon).all():
        raise InvalidLayoutError("floor_polygon has a non-finite coordinate")
    if len(np.unique(np.round(polygon, 6), axis=0)) < len(polygon):
        raise InvalidLayoutError("floor_polygon repeats a corner")
    ring = shapely.LinearRing(polygon)
    if not ring.is_simple:
        raise InvalidLayoutError("floor_polygon is not a simple polygon: two of its walls cross or touch")
    shape = shapely.Polygon(ring)
    if not shape.area > 1e-6:
        raise InvalidLayoutError("floor_polygon has no area")
    if not shape.contains(shapely.Point(0.0, 0.0)):
        raise InvalidLayoutError("the camera (the origin) is outside floor_polygon")
    return orient_counterclockwise(polygon)


def _alignment(info: Optional[AlignmentInfo]) -> Optional[Alignment]:
    """The ``Alignment`` of the reported angles; its rotation as ``upright`` built it from gravity."""
    if info is None:
        return None
    try:
        rotation = tilt_to_rotation(info.pitch_deg, info.roll_deg)
    except InvalidParameterError as exc:
        raise InvalidLayoutError(f"alignment: {exc.message}") from exc
    rotation.setflags(write=False)
    return Alignment(
        rotation=rotation,
        pitch_deg=info.pitch_deg,
        roll_deg=info.roll_deg,
        yaw_deg=info.yaw_deg,
        confidence=info.confidence,
        n_segments=0,
    )


def edited_layout(edit: EditedLayout) -> Layout:
    """The ``Layout`` of an edit (``InvalidLayoutError`` when it is not a room around the camera)."""
    if not edit.layout_height > edit.camera_height:
        raise InvalidLayoutError(
            f"layout_height {edit.layout_height} m puts the ceiling below the camera ({edit.camera_height} m)"
        )
    alignment = _alignment(edit.alignment)
    empty = np.empty((0, 2))
    return Layout(
        floor_polygon=_checked_polygon(edit.floor_polygon),
        layout_height=edit.layout_height,
        camera_height=edit.camera_height,
        primary_polygon=empty,
        ceiling_polygon=empty,
        secondary_cameras=empty,
        plan_source=edit.plan_source,
        plane_agreement=None,
        alignment=alignment,
        alignment_applied=bool(edit.alignment is not None and edit.alignment.applied),
        decoder=edit.model.decoder if edit.model is not None else "seg2reg",
    )


def edited_document(layout: Layout, model: ModelInfo) -> dict[str, Any]:
    """seg2reg's layout JSON of an edited ``layout``, marked ``"source": "edited"``."""
    document = LayoutResponse.from_layout(layout, model).model_dump(mode="json")
    document["source"] = EDITED_SOURCE
    return document
