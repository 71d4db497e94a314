"""``Layout.confidence``: an estimate of the layout's 2D IoU with the true room, in [0, 1].

The layout engine (``seg2reg.service.core.layout.density_to_layout``) measures five signals of one
density map on what it computed anyway (``ConfidenceSignals``, canonical units) and maps them
with a logistic function whose coefficients were fitted on rendered rooms whose seeds no model
was trained on (``bench/fit_confidence.py``; the command is in ``CONFIDENCE_FIT_COMMAND``):

* ``plane_agreement``: IoU of the floor-line and the scaled ceiling-line primary polygons, two
  independent reads of the room (``Layout.plane_agreement``).
* ``wall_support``: the share of the plan's perimeter (the merged polygon simplified at
  ``_SIMPLIFY_CANONICAL``) on which both primary reads land within ``WALL_TOLERANCE`` (relative
  depth) of the wall the camera's ray meets; walls hidden from the camera are unsupported.
* ``secondary_consistency``: IoU of the primary polygon and the merged polygon: low when the
  secondary cameras had to add much floor the camera does not see.
* ``corners``: the corner count of that simplified polygon (complex rooms are harder), used as
  its logarithm.
* ``boundary_sharpness``: median over the image columns of the largest stopping weight
  T_k·α_k of the primary floor ray (1: the wall sits in one row; low: a blurred boundary).

The fit keeps each coefficient on the side its signal moves the IoU (``bench/fit_confidence.py:
SIGNS``); on the rendered rooms the plane agreement adds nothing to ``wall_support`` (which
holds it column by column) and its coefficient is 0.

``wall_confidence`` gives each wall of the returned polygon its own ``wall_support``: the share
of its length that the camera sees and both reads confirm; the editor marks the walls below
``DOUBTFUL_WALL`` as doubtful. The test-time views of ``--views 2`` are averaged into one map
before the engine, so no mirrored-view signal is used.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

import numpy as np
import shapely
from numpy.typing import NDArray

from seg2reg.service.core.geometry import raymarch, vector_math
from seg2reg.service.core.geometry.polygon import edge_lengths, polygon_edges, ray_polygon_intersection

WALL_TOLERANCE = 0.1
"""A primary read confirms a wall where |log(read depth / wall distance)| is below this (10 %)."""

DOUBTFUL_WALL = 0.5
"""Walls whose ``wall_confidence`` is below this are doubtful (shown so by the web editor)."""

_SIMPLIFY_CANONICAL = 0.05
"""Douglas–Peucker tolerance of the polygon the signals read (canonical units, the default
``simplify_m`` at a 1.6 m camera), so they do not depend on ``LayoutOptions.polygon``."""

_MIN_SINE = 0.05
"""Grazing rays: the wall length one column covers is taken at most 1 / this × its arc."""

CONFIDENCE_FIT_COMMAND = "python bench/fit_confidence.py --n 200 --out bench/confidence_fit.json"
"""The command that fitted ``CONFIDENCE_COEFFICIENTS`` (400 rooms: seeds 6,000,000–6,000,199 of the
default generator, 6,100,000–6,100,199 with neighbouring rooms, closets and hallways; the bundled
model). Its report, with the in-sample Spearman ρ and AUROC(IoU < 0.7), is ``bench/confidence_fit.json``;
``seg2reg evaluate`` measures both on a real set (``evaluation/reliability.py``)."""

CONFIDENCE_INTERCEPT = -7.9072
CONFIDENCE_COEFFICIENTS: dict[str, float] = {
    "plane_agreement": 0.0000,
    "wall_support": 2.5152,
    "secondary_consistency": 9.0565,
    "log_corners": -0.1873,
    "boundary_sharpness": 0.3109,
}
"""confidence = sigmoid(intercept + Σ coefficient · feature) (``ConfidenceSignals.features``)."""


@dataclass(frozen=True)
class ConfidenceSignals:
    """What ``Layout.confidence`` is made from (module docstring); all in [0, 1] but ``corners``."""

    plane_agreement: float
    wall_support: float
    secondary_consistency: float
    corners: int
    boundary_sharpness: float

    def features(self) -> dict[str, float]:
        """The regression's inputs, named as ``CONFIDENCE_COEFFICIENTS``."""
        values = dict(zip([f.name for f in fields(self)], astuple(self)))
        values["log_corners"] = math.log(max(self.corners, 3))
        del values["corners"]
        return values


def estimate_confidence(signals: ConfidenceSignals) -> float:
    """The estimated 2D IoU in [0, 1] of the layout whose signals these are."""
    features = signals.features()
    z = CONFIDENCE_INTERCEPT + sum(weight * features[name] for name, weight in CONFIDENCE_COEFFICIENTS.items())
    return float(1.0 / (1.0 + math.exp(-z)))


def floor_boundary(logits: NDArray[np.floating]) -> float:
    """``boundary_sharpness`` of the primary floor rays of (H, W) ``logits``."""
    half = np.ascontiguousarray(logits[::-1][: logits.shape[0] // 2])  # floor rows, nearest first
    after = np.exp(-vector_math.prefix_sum_rows(raymarch.softplus(half)))  # row k: T_{k+1}
    peak = np.maximum((after[:-1] - after[1:]).max(axis=0), 1.0 - after[0])  # max_k T_k α_k = T_k − T_{k+1}
    return float(np.median(peak))


def wall_support(
    polygon: NDArray[np.float64], floor_depth: NDArray[np.float64], ceiling_depth: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(K,) share of each wall (vertex i → i + 1 of ``polygon``) that the camera's rays meet
    first and where both reads (floor depths, ceiling depths scaled to the floor plan, one per
    column in ``raymarch.ray_directions`` order) lie within ``WALL_TOLERANCE`` of it."""
    directions = raymarch.ray_directions(len(floor_depth))
    distance, edge = ray_polygon_intersection(directions, polygon)
    hit = edge >= 0
    reach = np.where(hit, distance, 1.0)
    confirmed = hit & (np.abs(np.log(floor_depth / reach)) < WALL_TOLERANCE)
    confirmed &= np.abs(np.log(ceiling_depth / reach)) < WALL_TOLERANCE
    _, vectors = polygon_edges(polygon)
    lengths = edge_lengths(polygon)
    wall = np.where(hit, edge, 0)
    along = vectors[wall] / np.maximum(lengths[wall], 1e-12)[:, None]
    sine = np.abs(directions[:, 0] * along[:, 1] - directions[:, 1] * along[:, 0])
    covered = reach * (2.0 * np.pi / len(floor_depth)) / np.maximum(sine, _MIN_SINE)  # wall length per column
    supported = np.bincount(wall[confirmed], weights=covered[confirmed], minlength=len(polygon))
    return np.minimum(supported, lengths) / np.maximum(lengths, 1e-12)


def confidence_signals(
    logits: NDArray[np.floating],
    floor_depth: NDArray[np.float64],
    ceiling_depth: NDArray[np.float64],
    plane_agreement: float,
    primary: NDArray[np.float64],
    merged: NDArray[np.float64],
) -> ConfidenceSignals:
    """The signals of one map (module docstring); lengths canonical.

    Args:
        logits: (H, 2H) density logits.
        floor_depth, ceiling_depth: (W,) primary depths on the floor and on z = −1.
        plane_agreement: the engine's IoU of the two reads.
        primary: (W, 2) the plan's primary polygon; merged: (K, 2) the merged floor polygon.
    """
    # Without the merge's topology check (5x its cost): the signals need no simple polygon.
    plan = np.asarray(shapely.simplify(shapely.Polygon(merged), _SIMPLIFY_CANONICAL).exterior.coords)[:-1]
    scaled_ceiling = raymarch.median_ceiling_scale(floor_depth, ceiling_depth) * ceiling_depth
    support = wall_support(plan, floor_depth, scaled_ceiling)
    lengths = edge_lengths(plan)
    return ConfidenceSignals(
        plane_agreement=float(plane_agreement),
        wall_support=float(np.dot(support, lengths) / max(lengths.sum(), 1e-12)),
        secondary_consistency=_iou(primary, plan),
        corners=len(plan),
        boundary_sharpness=floor_boundary(logits),
    )


def _iou(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """IoU of two polygons (made valid first when they are not); 0 when either has no area."""
    shapes = [shapely.Polygon(p) for p in (a, b)]
    first, second = (shape if shape.is_valid else shapely.make_valid(shape) for shape in shapes)
    common = shapely.intersection(first, second).area
    union = first.area + second.area - common
    return float(common / union) if union > 0 else 0.0
