"""Drawing a layout's floor and ceiling boundaries (and visible wall corners) onto its panorama.

Used to verify every loader by eye and by ``seg2reg evaluate --viz``. The drawing lives in the
runtime (``seg2reg.service.outputs.overlay``, which also writes the overlay PNG of
``seg2reg predict --overlay``); this module keeps its names for the data and evaluation code.
"""

from __future__ import annotations

from seg2reg.service.outputs.overlay import default_thickness, draw_layout

__all__ = ["default_thickness", "draw_layout"]
