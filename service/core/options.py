"""``LayoutOptions``: every option of the layout engine and the predictor, in one validated object.

The CLI, the REST form (``seg2reg.service.rest.api.layout_options``) and the Python API each build
one ``LayoutOptions`` and hand it down unchanged: ``LayoutPredictor.predict(image, options)``
→ ``density_to_layout(logits, options)``. It is validated once, when built; lengths a user
sets are metres (``camera_height_m``, ``simplify_m``). The engine's tuning lengths are in
canonical units (camera 1.6 above the floor, ``seg2reg.service.core.geometry.equirect``), so
that a layout scales exactly with the camera height when ``simplify_m`` scales with it too; their
names end in ``_canonical``. ``simplify_m`` itself is metric: a wall's 5 cm wobble is smoothed away at
any camera height, so a plan read at a very different camera height may keep or drop a vertex.

The paper's constants are named once: ``FAR_CANONICAL`` (the last sample of a ray) and
``PAPER_SECONDARY_SAMPLES`` in ``geometry.raymarch``, ``DEFAULT_N_SECONDARY`` here; training
renders with the same ``RenderingSettings`` (``seg2reg.model.losses``). The engine's tuning
defaults come from the geometry modules that use them (``secondary``, ``merge``).

Example:
    >>> options = LayoutOptions(camera_height_m=1.5, plan_source="floor")
    >>> options.replace(secondary=False).secondary
    False
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.equirect import CANONICAL_CAMERA_HEIGHT
from seg2reg.service.core.geometry.merge import DEFAULT_DEDUP_GRID as DEFAULT_DEDUP_GRID_CANONICAL
from seg2reg.service.core.geometry.secondary import DEFAULT_LOBE_RADIUS as DEFAULT_LOBE_RADIUS_CANONICAL
from seg2reg.service.core.geometry.secondary import DEFAULT_SHRINK as DEFAULT_CAMERA_SHRINK

DEFAULT_SECONDARY_SAMPLES = 512
"""Samples per secondary ray by default. A ray is marched until it meets a wall, so the cost
grows with the room: on real panoramas, larger than the synthetic test rooms, the paper's
1,024 took the end-to-end p90 over 100 ms. The step far/K = 3.1 canonical cm is still finer
than a 256-row map's radial pixel on the floor plane beyond 1.3 units, as in training; what
that does to the 2D IoU is measured in ``docs/performance.md``."""

DEFAULT_N_SECONDARY = 32
"""Secondary cameras N (paper supplementary E)."""

DEFAULT_SECONDARY_RAYS = 256
"""Rays per secondary camera M."""

DEFAULT_CAMERA_HEIGHT_M = CANONICAL_CAMERA_HEIGHT
"""The camera height assumed when the user gives none, metres (the usual tripod or hand height)."""

CAMERA_HEIGHT_RANGE_M = (0.2, 10.0)
"""Accepted camera heights, metres: from a camera on a low table to one on a tall pole."""

MAX_LAYOUT_HEIGHT_M = 50.0
"""Highest floor-to-ceiling height a layout label may give, metres (an atrium; not a unit mix-up)."""

DEFAULT_SIMPLIFY_M = 0.05
"""Douglas–Peucker tolerance of the floor polygon by default, metres: it removes the rendered
vertices that lie on straight walls (0 keeps all of them, as the paper evaluates)."""

MAX_SIMPLIFY_M = 1.0
"""Largest accepted simplification tolerance, metres: beyond it a room collapses to a triangle."""

DEFAULT_MIN_PLANE_AGREEMENT = 0.5
"""Below this IoU of the floor and scaled ceiling primary polygons the plan falls back to the floor.
It sits below the agreement of almost every synthetic test room, so the fallback acts mostly on
panoramas unlike any training room, where the ceiling line is least trusted (the measured
agreements: ``docs/model-card-details.md``, "Plan from the ceiling line")."""

PlanSource = Literal["ceiling", "floor"]
"""The boundary the floor plan is traced from: the ceiling line (default) or the floor line (the paper's)."""

PLAN_SOURCES: tuple[str, ...] = get_args(PlanSource)
DEFAULT_PLAN_SOURCE: PlanSource = "ceiling"

PolygonKind = Literal["walls", "raw"]
"""The floor polygon returned: straight walls and the room's corners (``geometry.walls``, default)
or the merged rendered boundary as the paper evaluates it (``raw``, after ``simplify_m``)."""

POLYGON_KINDS: tuple[str, ...] = get_args(PolygonKind)
DEFAULT_POLYGON: PolygonKind = "walls"

MergeMethod = Literal["mst", "union"]
MERGE_METHODS: tuple[str, ...] = get_args(MergeMethod)

AlignMode = Literal["auto", "on", "off"]
"""Upright alignment of the panorama before the network (``geometry.upright``): "auto" (default)
estimates the tilt and levels the panorama when it is trusted and beyond ``TILT_THRESHOLD_DEG``;
"on" levels it whenever the estimate is trusted (``MIN_CONFIDENCE``), small tilts too; "off"
estimates nothing (no cost). "auto" is the default: on the tilted demo panoramas levelling lifts
the plane agreement from 0.00 to 0.77 and leaves upright ones alone (``docs/measured-facts.md``,
"Upright alignment")."""

ALIGN_MODES: tuple[str, ...] = get_args(AlignMode)
DEFAULT_ALIGN: AlignMode = "auto"

TEST_TIME_VIEWS = (1, 2, 4)
"""Network runs averaged per panorama: the image, + its mirror, + both turned by π."""


@dataclass(frozen=True, kw_only=True)
class LayoutOptions:
    """How one panorama becomes a layout (see the module docstring for units).

    Attributes:
        camera_height_m: camera-to-floor distance, metres, in ``CAMERA_HEIGHT_RANGE_M``; it
            sets the scale of every output length.
        secondary: render secondary cameras and merge them (else the plan is the primary polygon).
        n_secondary: secondary cameras N (≥ 0).
        secondary_rays: rays per secondary camera M (≥ 3).
        secondary_samples: samples per secondary ray K (≥ 2).
        merge: "mst" (MST + tree diameter, supplementary E) or "union".
        seed: seed of the secondary-camera sampler (same seed → same layout).
        camera_shrink: secondary cameras lie inside the primary polygon scaled by this, in (0, 1].
        camera_lobe_radius_canonical: secondary cameras avoid lobes of the primary polygon
            narrower than twice this (floor seen through doorways) unless that leaves < 30 % of
            its area; ≥ 0, 0 samples the lobes too.
        dedup_grid_canonical: grid cell of the vertex de-duplication before the MST merge (> 0).
        simplify_m: Douglas–Peucker tolerance of the floor polygon, metres, in [0, ``MAX_SIMPLIFY_M``].
        plan_source: "ceiling" or "floor" (``PLAN_SOURCES``).
        polygon: "walls" (the simplified polygon fitted with straight walls, its corners) or
            "raw" (the simplified merged polygon) (``POLYGON_KINDS``).
        min_plane_agreement: in [0, 1]; a ceiling plan whose primary polygon agrees less with
            the floor's falls back to the floor (0: never).
        test_time_views: 1, 2 or 4 network runs averaged (``TEST_TIME_VIEWS``; predictor only).
        align: "auto", "on" or "off" (``ALIGN_MODES``; predictor only): level a tilted panorama
            before the network (``AlignMode``); the layout is then in the gravity-aligned frame.
        include_primary: also return the primary-camera polygon (JSON outputs only).

    Raises:
        InvalidParameterError: any value out of its range (the message names the field).
    """

    camera_height_m: float = DEFAULT_CAMERA_HEIGHT_M
    secondary: bool = True
    n_secondary: int = DEFAULT_N_SECONDARY
    secondary_rays: int = DEFAULT_SECONDARY_RAYS
    secondary_samples: int = DEFAULT_SECONDARY_SAMPLES
    merge: MergeMethod = "mst"
    seed: int = 0
    camera_shrink: float = DEFAULT_CAMERA_SHRINK
    camera_lobe_radius_canonical: float = DEFAULT_LOBE_RADIUS_CANONICAL
    dedup_grid_canonical: float = DEFAULT_DEDUP_GRID_CANONICAL
    simplify_m: float = DEFAULT_SIMPLIFY_M
    plan_source: PlanSource = DEFAULT_PLAN_SOURCE
    polygon: PolygonKind = DEFAULT_POLYGON
    min_plane_agreement: float = DEFAULT_MIN_PLANE_AGREEMENT
    test_time_views: int = 1
    align: AlignMode = DEFAULT_ALIGN
    include_primary: bool = False

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):  # NumPy scalars become Python numbers (JSON, hashing, repr)
            value = getattr(self, field.name)
            if isinstance(value, np.generic) and not isinstance(value, np.bool_):
                object.__setattr__(self, field.name, value.item())
        problems = [message for message, ok in self._checks().items() if not ok]
        if problems:
            raise InvalidParameterError("; ".join(problems))

    def _checks(self) -> dict[str, bool]:
        low, high = CAMERA_HEIGHT_RANGE_M
        return {
            f"camera_height must be {low}–{high} metres, got {self.camera_height_m!r}": _finite(self.camera_height_m)
            and low <= self.camera_height_m <= high,
            f"secondary must be true or false, got {self.secondary!r}": isinstance(self.secondary, bool),
            f"include_primary must be true or false, got {self.include_primary!r}": isinstance(
                self.include_primary, bool
            ),
            f"n_secondary must be ≥ 0, got {self.n_secondary!r}": _integer(self.n_secondary) and self.n_secondary >= 0,
            f"secondary_rays must be ≥ 3, got {self.secondary_rays!r}": _integer(self.secondary_rays)
            and self.secondary_rays >= 3,
            f"secondary_samples must be ≥ 2, got {self.secondary_samples!r}": _integer(self.secondary_samples)
            and self.secondary_samples >= 2,
            f"merge must be one of {MERGE_METHODS}, got {self.merge!r}": self.merge in MERGE_METHODS,
            f"seed must be an integer ≥ 0, got {self.seed!r}": _integer(self.seed) and self.seed >= 0,
            f"camera_shrink must be in (0, 1], got {self.camera_shrink!r}": _finite(self.camera_shrink)
            and 0 < self.camera_shrink <= 1,
            f"camera_lobe_radius_canonical must be ≥ 0, got {self.camera_lobe_radius_canonical!r}": _finite(
                self.camera_lobe_radius_canonical
            )
            and self.camera_lobe_radius_canonical >= 0,
            f"dedup_grid_canonical must be > 0, got {self.dedup_grid_canonical!r}": _finite(self.dedup_grid_canonical)
            and self.dedup_grid_canonical > 0,
            f"simplify must be 0–{MAX_SIMPLIFY_M} metres, got {self.simplify_m!r}": _finite(self.simplify_m)
            and 0 <= self.simplify_m <= MAX_SIMPLIFY_M,
            f"plan_source must be one of {PLAN_SOURCES}, got {self.plan_source!r}": self.plan_source in PLAN_SOURCES,
            f"polygon must be one of {POLYGON_KINDS}, got {self.polygon!r}": self.polygon in POLYGON_KINDS,
            f"min_plane_agreement must be in [0, 1], got {self.min_plane_agreement!r}": _finite(
                self.min_plane_agreement
            )
            and 0 <= self.min_plane_agreement <= 1,
            f"test_time_views must be one of {TEST_TIME_VIEWS}, got {self.test_time_views!r}": _integer(
                self.test_time_views
            )
            and self.test_time_views in TEST_TIME_VIEWS,
            f"align must be one of {ALIGN_MODES}, got {self.align!r}": self.align in ALIGN_MODES,
        }

    def replace(self, **changes: object) -> "LayoutOptions":
        """A copy with ``changes`` applied (validated again).

        Raises:
            InvalidParameterError: a name that is no field, or a value its field refuses.
        """
        names = [field.name for field in dataclasses.fields(self)]
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise InvalidParameterError(
                f"unknown option {', '.join(map(repr, unknown))}; the options are {', '.join(names)}"
            )
        return dataclasses.replace(self, **changes)

    @property
    def metres_per_canonical(self) -> float:
        """Metres per canonical unit: ``camera_height_m / 1.6``."""
        return self.camera_height_m / CANONICAL_CAMERA_HEIGHT

    @property
    def simplify_canonical(self) -> float:
        """``simplify_m`` in canonical units."""
        return self.simplify_m / self.metres_per_canonical


def checked_options(options: object) -> "LayoutOptions":
    """``options`` as given, or the defaults for None; ``InvalidParameterError`` for anything else
    (a dict of options is not read: build ``LayoutOptions(**it)``)."""
    if options is None:
        return LayoutOptions()
    if not isinstance(options, LayoutOptions):
        raise InvalidParameterError(
            f"options must be a LayoutOptions (LayoutOptions(**fields)), got {type(options).__name__}"
        )
    return options


def _finite(value: object) -> bool:
    """A finite real number: Python's or NumPy's (``np.float32(1.5)``), not a bool nor a string."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)


def _integer(value: object) -> bool:
    """An integer: Python's or NumPy's (``np.int64(16)``), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))
