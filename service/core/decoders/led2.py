"""The LED²-Net-style baseline's post-processing: horizon depth per column + one height → ``Layout``.

The network (``seg2reg.model.decoders.led2``) predicts, per image column, the horizontal distance
r from the camera to the wall, canonical units (camera 1.6 above the floor), and one
floor-to-ceiling height h; it is trained through LED²-Net's rendering of the layout depth
(Wang et al., CVPR 2021). The representation, depth per column plus a height, is the one the
Seg2Reg paper's supplementary attributes to LGT-Net.

Post-processing (``led2_to_layout``): the floor points r·(sin u, cos u) of the columns are the
primary polygon (star-shaped around the camera); the floor plan is that polygon through the
Seg2Reg engine's own simplification and wall fit, as ``LayoutOptions`` asks
(``columns.finish_polygon``); the height is h itself.

What the other decoders report and this one does not, honestly:

* ``plane_agreement`` is None: one depth serves the floor and the ceiling boundary alike, so
  there are not two reads of the room to compare (no ``low_plane_agreement`` warning either).
* ``ceiling_polygon`` is the same boundary on the temporary ceiling plane z = −1, r / (h − 1.6):
  derived, not read.
* ``plan_source`` is "floor" whatever ``LayoutOptions.plan_source`` asks: there is one plan.
* No secondary cameras (``columns``).
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from seg2reg.service.core.decoders import columns
from seg2reg.service.core.decoders.record import NetworkOutputs, OutputSpec, RuntimeDecoder
from seg2reg.service.core.errors import InvalidDensityError, NoValidLayoutError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions, checked_options

NAME = "led2"


def led2_to_layout(horizon_depth: ArrayLike, layout_height: float, options: Optional[LayoutOptions] = None) -> Layout:
    """The layout of a horizon-depth prediction (module docstring).

    Args:
        horizon_depth: (W,) horizontal camera-to-wall distance per column, canonical units, W ≥ 16.
        layout_height: floor-to-ceiling height, canonical units.
        options: camera height, simplification and polygon kind (``LayoutOptions``).

    Returns:
        The ``Layout`` in metres; ``timings_ms`` has "primary", "walls" and "total".

    Raises:
        InvalidDensityError: malformed outputs.
        NoValidLayoutError: the depths enclose no room around the camera, or the height puts the
            camera at or above the ceiling.
    """
    start = time.perf_counter()
    options = checked_options(options)
    depth = columns.checked_depths(columns.check_columns(horizon_depth, 0, "horizon_depth"))
    height = float(layout_height)
    if not np.isfinite(height):
        raise InvalidDensityError(f"layout_height must be finite, got {layout_height}")
    above = height - equirect.CANONICAL_CAMERA_HEIGHT
    if not above > 0:
        raise NoValidLayoutError(f"the predicted height {height:.3f} puts the camera at or above the ceiling")
    primary = columns.column_points(depth)
    timings = {"primary": columns.elapsed_ms(start)}
    mark = time.perf_counter()
    floor = columns.finish_polygon(primary, options)
    timings["walls"] = columns.elapsed_ms(mark)
    timings["total"] = columns.elapsed_ms(start)
    ceiling = primary * (abs(equirect.TEMPORARY_CEILING_Z) / above)
    return columns.build_layout(floor, height, primary, ceiling, None, options, timings, NAME)


def _decode(outputs: NetworkOutputs, options: Optional[LayoutOptions]) -> Layout:
    return led2_to_layout(outputs["horizon_depth"][0], float(outputs["layout_height"][0]), options)


DECODER = RuntimeDecoder(
    NAME, (OutputSpec("horizon_depth", "columns", 1), OutputSpec("layout_height", "scalar", 1)), _decode
)
"""Graph outputs: ``horizon_depth`` float32 (1, 1, W), per column the horizontal distance from the
camera to the wall, canonical units (camera 1.6 above the floor); ``layout_height`` float32
(1, 1), the floor-to-ceiling height, canonical units."""
