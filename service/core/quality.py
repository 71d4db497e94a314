"""Checks of a layout's reliability, reported as warnings beside the layout, never instead of it.

``layout_warnings(layout)`` is what the CLI prints on stderr (``warning: <image>: <message>``)
and what ``POST /layout`` returns in its ``warnings`` list, so both say the same thing:

* ``low_plane_agreement``: the floor and ceiling lines give two independent reads of the room;
  when their IoU (``Layout.plane_agreement``) is below ``DEFAULT_MIN_PLANE_AGREEMENT`` the layout
  is usually wrong: a tilted panorama (not level), several rooms, or a view the model cannot read.
  A decoder with a single read (``Layout.plane_agreement`` None, ``"led2"``) is never so warned.
* ``alignment_uncertain``: the upright alignment was asked for (``LayoutOptions.align`` "auto" or
  "on") but found no reliable vertical lines (``Layout.alignment.confidence`` below
  ``MIN_CONFIDENCE``), so the panorama could be neither checked for tilt nor levelled.
* ``beyond_reach``: a corner of the floor plan lies farther from the camera than the secondary rays
  reach (``FAR_CANONICAL`` canonical units: 16 m at a 1.6 m camera). Only the camera's own rays
  place it, and a wall that far is within a few pixel rows of the horizon, where one row spans
  metres ((r² + z²) / z · π / H): a featureless or tilted panorama, a view through an opening onto
  far space, or a hall that large. The room's size is not to be trusted (a line-free gradient
  image gave 27,743 m² with no other warning).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seg2reg.service.core.geometry.equirect import CANONICAL_CAMERA_HEIGHT
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL
from seg2reg.service.core.geometry.upright import MIN_CONFIDENCE
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import DEFAULT_MIN_PLANE_AGREEMENT


@dataclass(frozen=True)
class LayoutWarning:
    """One warning: a stable ``code`` for programs and a ``message`` for people."""

    code: str
    message: str


def layout_warnings(layout: Layout) -> tuple[LayoutWarning, ...]:
    """The warnings ``layout`` deserves, in a fixed order; empty when nothing is suspect."""
    found: list[LayoutWarning] = []
    if layout.plane_agreement is not None and layout.plane_agreement < DEFAULT_MIN_PLANE_AGREEMENT:
        found.append(
            LayoutWarning(
                "low_plane_agreement",
                f"the floor and ceiling lines disagree (plane agreement {layout.plane_agreement:.2f} < "
                f"{DEFAULT_MIN_PLANE_AGREEMENT}), so this layout is unreliable; is the panorama upright "
                "(level horizon) and of one room?",
            )
        )
    if layout.alignment is not None and layout.alignment.confidence < MIN_CONFIDENCE:
        found.append(
            LayoutWarning(
                "alignment_uncertain",
                f"no reliable vertical lines (alignment confidence {layout.alignment.confidence:.2f} < "
                f"{MIN_CONFIDENCE}): the panorama could not be checked for tilt nor levelled; if it is "
                "not upright, the layout may be wrong",
            )
        )
    reach_m = FAR_CANONICAL * layout.camera_height / CANONICAL_CAMERA_HEIGHT
    farthest_m = float(np.hypot(layout.floor_polygon[:, 0], layout.floor_polygon[:, 1]).max())
    if farthest_m > reach_m:
        row_m = (
            (farthest_m**2 + layout.camera_height**2) / layout.camera_height * np.pi / (len(layout.primary_polygon) / 2)
        )
        found.append(
            LayoutWarning(
                "beyond_reach",
                f"a corner lies {farthest_m:.1f} m from the camera, beyond the {reach_m:.1f} m the secondary "
                f"cameras' rays reach: only the camera's view near the horizon places it, where one pixel row "
                f"spans {row_m:.1f} m, so the room's size is not to be trusted (a featureless or tilted "
                "panorama, or a view onto far space?)",
            )
        )
    return tuple(found)
