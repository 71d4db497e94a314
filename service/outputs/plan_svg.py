"""The SVG floor plan: a top view of the room in metres.

It shows the floor polygon, each wall's length (m) beside it, the area (m²), the layout and
camera heights, the camera, a scale bar and an arrow along the panorama's centre column
(u = 0, the paper frame's +y).

Orientation (not mirrored): the paper frame has x to the right and y forward of the
camera, with z pointing **down** (``seg2reg.service.core.geometry.equirect``), so with up = −z
it is the left-handed frame (x, y, z) = (right, forward, down), i.e. right × forward = up.
Seen from above (looking down, along +z), a map with x to the right shows +y **up**,
exactly like a map with east right and north up; drawing +y down would mirror the room.
So the plan is drawn with x right and y up on screen: column 3W/4 (u = +π/2, +x) of the
panorama is to the right of its centre column, as it is for a person standing at the
camera facing the centre column. SVG's own y axis points down, so the plan lives in the
group ``<g id="plan" transform="translate(tx ty) scale(s -s)">``: the polygon's points are
the layout's metres, unchanged, and screen = (tx + s·x, ty − s·y) in SVG px. Text is
placed outside that group, at the screen positions, so that it is not flipped.

Walls are labelled when at least ``min_label_m`` long (default: the larger of 0.25 m and
2 % of the perimeter), so a polygon with many short edges stays readable. No text overlaps
another, the camera, the centre arrow or the scale bar: each wall's label takes the first free
place beside the wall (its middle, then further along it, then further out, then inside),
preferring places that cross no wall, longest wall first; a label with no free place is left
out (``<g id="wall-lengths" data-omitted="n">``). A text's box is estimated from its characters
(``text_box``: at most ``CHAR_EM`` em each, an upper bound for common sans-serif fonts).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Optional

import numpy as np
import shapely
from numpy.typing import NDArray

from seg2reg.service.core.geometry.polygon import edge_lengths
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs.record import OutputFormat, OutputSource

SVG_NAMESPACE = "http://www.w3.org/2000/svg"
DEFAULT_PLAN_WIDTH_PX = 800
"""Width and height of the square drawing area, SVG px (the legend is added below)."""

CENTRE_LABEL = "panorama centre (u = 0)"

_MARGIN_PX = 56
_LEGEND_PX = 64
FONT_PX = 13
_FONT = f"font-family:sans-serif;font-size:{FONT_PX}px"

CHAR_EM = 0.65
"""Estimated advance of one character, em: DejaVu Sans's digits are 0.64 em, Helvetica's 0.56."""

_ASCENT_EM, _DESCENT_EM = 0.93, 0.24
"""Extent of a line of text above and below its baseline, em (DejaVu Sans: 0.93 and 0.24)."""

_GAP_PX = 2.0
"""Clear space kept around every text and mark."""

_LABEL_ALONG = (0.5, 0.35, 0.65, 0.2, 0.8)
"""Where along its wall a length label may go, in that order (0.5: the middle)."""

_LABEL_OUT_PX = (14.0, 28.0, 44.0, -14.0, -28.0)
"""How far from its wall (outward positive, then inside the room), in that order after the places along it."""


def _fmt(value: float) -> str:
    return f"{value:.4f}".rstrip("0").rstrip(".") if value != 0 else "0"


def _nice_length(target: float) -> float:
    """The largest 1, 2 or 5 × 10^k not above ``target`` (> 0), for the scale bar."""
    exponent = 10.0 ** math.floor(math.log10(target))
    return max(step * exponent for step in (1.0, 2.0, 5.0) if step * exponent <= target)


class _Frame:
    """Paper-frame metres → SVG px: screen = (tx + s·x, ty − s·y)."""

    def __init__(self, points: NDArray[np.float64], size_px: float) -> None:
        low, high = points.min(axis=0), points.max(axis=0)
        extent = float(max(high - low)) or 1.0
        self.scale = (size_px - 2 * _MARGIN_PX) / extent
        centre = (low + high) / 2
        self.tx = size_px / 2 - self.scale * centre[0]
        self.ty = size_px / 2 + self.scale * centre[1]

    def __call__(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([self.tx + self.scale * xy[..., 0], self.ty - self.scale * xy[..., 1]], axis=-1)

    @property
    def transform(self) -> str:
        return f"translate({_fmt(self.tx)} {_fmt(self.ty)}) scale({_fmt(self.scale)} {_fmt(-self.scale)})"


def text_box(
    xy: NDArray[np.float64], content: str, anchor: str = "start", centred: bool = False, angle_deg: float = 0.0
) -> shapely.Polygon:
    """The screen box (SVG px) of a text at ``xy``: ``anchor`` its text-anchor (start, middle, end),
    ``centred`` for dominant-baseline middle (else the alphabetic baseline), turned ``angle_deg``
    about ``xy`` as SVG's ``rotate`` does (clockwise on screen)."""
    width = CHAR_EM * FONT_PX * len(content)
    left = {"start": 0.0, "middle": -width / 2, "end": -width}[anchor]
    if centred:
        top, bottom = -(_ASCENT_EM + _DESCENT_EM) * FONT_PX / 2, (_ASCENT_EM + _DESCENT_EM) * FONT_PX / 2
    else:
        top, bottom = -_ASCENT_EM * FONT_PX, _DESCENT_EM * FONT_PX
    corners = np.array([[left, top], [left + width, top], [left + width, bottom], [left, bottom]])
    turn = math.radians(angle_deg)
    rotation = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    return shapely.Polygon(corners @ rotation.T + np.asarray(xy, dtype=np.float64))


def _text(parent: ET.Element, xy: NDArray[np.float64], content: str, **attributes: str) -> ET.Element:
    element = ET.SubElement(parent, "text", x=_fmt(xy[0]), y=_fmt(xy[1]), style=_FONT, **attributes)
    element.text = content  # ElementTree escapes &, < and > on output
    return element


def _plan_group(root: ET.Element, polygon: NDArray[np.float64], frame: _Frame) -> list[shapely.Geometry]:
    """The flipped group in metres: floor polygon, camera dot and the centre-column arrow, and their
    two texts; returns the screen areas they cover (the marks and texts, ``_GAP_PX`` wider)."""
    group = ET.SubElement(root, "g", id="plan", transform=frame.transform)
    stroke = _fmt(2.0 / frame.scale)
    points = " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in polygon)
    ET.SubElement(
        group, "polygon", id="floor", points=points, fill="#e8eef7", stroke="#1f3b73", **{"stroke-width": stroke}
    )
    radius = float(np.max(np.abs(polygon))) * 0.02 + 1e-9
    ET.SubElement(group, "circle", id="camera", cx="0", cy="0", r=_fmt(radius), fill="#d62728")
    length = 0.25 * float(np.ptp(polygon, axis=0).max())
    head = 0.3 * length
    tip, back = _fmt(length), _fmt(length - head)
    arrow = f"M 0,0 L 0,{tip} M {_fmt(-head / 2)},{back} L 0,{tip} L {_fmt(head / 2)},{back}"
    ET.SubElement(
        group, "path", id="centre-direction", d=arrow, fill="none", stroke="#d62728", **{"stroke-width": stroke}
    )
    label, camera = frame(np.array([0.0, length * 1.08])) + [0, -4], frame(np.zeros(2))
    dot_px = radius * frame.scale
    camera_label = camera + [dot_px + 4, dot_px + 4 + _ASCENT_EM * FONT_PX]  # below right of the dot, clear of it
    _text(root, label, CENTRE_LABEL, fill="#d62728", **{"text-anchor": "middle"})
    _text(root, camera_label, "camera", fill="#d62728")
    marks = frame(np.array([[0.0, 0.0], [0.0, length], [-head / 2, length - head], [head / 2, length - head]]))
    covered = [
        shapely.Point(camera).buffer(dot_px + _GAP_PX),
        shapely.LineString(marks[[0, 1]]).buffer(1.0 + _GAP_PX),
        shapely.LineString(marks[[2, 1, 3]]).buffer(1.0 + _GAP_PX),
        text_box(label, CENTRE_LABEL, anchor="middle").buffer(_GAP_PX),
        text_box(camera_label, "camera").buffer(_GAP_PX),
    ]
    return covered


def _label_places(
    start: NDArray[np.float64], end: NDArray[np.float64], frame: _Frame
) -> tuple[list[NDArray[np.float64]], float]:
    """Screen places, best first, for the label of the wall ``start`` → ``end`` (metres), and its angle."""
    direction = (end - start) / np.hypot(*(end - start))
    outward = np.array([direction[1], -direction[0]]) * [1, -1]  # right of a counter-clockwise edge, on screen
    angle = -math.degrees(math.atan2(direction[1], direction[0]))
    angle = (angle + 90) % 180 - 90  # in [−90, 90): never upside down
    places = [frame(start + t * (end - start)) + offset * outward for offset in _LABEL_OUT_PX for t in _LABEL_ALONG]
    return places, angle


def _free_place(
    places: list[NDArray[np.float64]],
    text: str,
    angle: float,
    taken: list,
    walls: shapely.Geometry,
    canvas: shapely.Polygon,
) -> Optional[NDArray[np.float64]]:
    """The first place whose box overlaps nothing taken and stays on the canvas: crossing no wall if one does."""
    boxes = [text_box(place, text, anchor="middle", centred=True, angle_deg=angle) for place in places]
    free = [canvas.contains(box) and not any(box.intersects(other) for other in taken) for box in boxes]
    for avoid_walls in (True, False):
        for place, box, ok in zip(places, boxes, free):
            if ok and not (avoid_walls and box.intersects(walls)):
                return place
    return None


def _wall_labels(
    root: ET.Element, polygon: NDArray[np.float64], frame: _Frame, min_label_m: float, taken: list, size_px: float
) -> None:
    """Each wall's length in metres beside the wall, outside the (counter-clockwise) polygon where
    there is room, never over another text or mark (module docstring); longest wall first."""
    group = ET.SubElement(root, "g", id="wall-lengths")
    lengths = edge_lengths(polygon)
    ends = np.roll(polygon, -1, axis=0)
    walls = shapely.LinearRing(frame(polygon))
    canvas = shapely.box(0.0, 0.0, size_px, size_px)
    omitted = 0
    for index in sorted(np.flatnonzero(lengths >= min_label_m), key=lambda k: (-lengths[k], k)):
        text = f"{lengths[index]:.2f} m"
        places, angle = _label_places(polygon[index], ends[index], frame)
        place = _free_place(places, text, angle, taken, walls, canvas)
        if place is None:
            omitted += 1
            continue
        taken.append(text_box(place, text, anchor="middle", centred=True, angle_deg=angle).buffer(_GAP_PX))
        attributes = {"text-anchor": "middle", "dominant-baseline": "middle", "data-wall": str(index)}
        transform = f"rotate({_fmt(angle)} {_fmt(place[0])} {_fmt(place[1])})"
        _text(group, place, text, transform=transform, **attributes)
    group[:] = sorted(group, key=lambda element: int(element.get("data-wall")))
    group.set("data-omitted", str(omitted))


def _scale_bar(root: ET.Element, frame: _Frame, size_px: float) -> shapely.Geometry:
    """A bar of a round length (1, 2 or 5 × 10^k m) about a quarter of the drawing wide, bottom left."""
    metres = _nice_length(0.25 * (size_px - 2 * _MARGIN_PX) / frame.scale)
    x0, y0, x1 = _MARGIN_PX / 2, size_px - _MARGIN_PX / 3, _MARGIN_PX / 2 + metres * frame.scale
    group = ET.SubElement(root, "g", id="scale-bar", **{"data-metres": _fmt(metres)})
    bar = f"M {_fmt(x0)},{_fmt(y0 - 6)} L {_fmt(x0)},{_fmt(y0)} L {_fmt(x1)},{_fmt(y0)} L {_fmt(x1)},{_fmt(y0 - 6)}"
    ET.SubElement(group, "path", d=bar, fill="none", stroke="black", **{"stroke-width": "2"})
    _text(group, np.array([(x0 + x1) / 2, y0 - 9]), f"{_fmt(metres)} m", **{"text-anchor": "middle"})
    text = text_box(np.array([(x0 + x1) / 2, y0 - 9]), f"{_fmt(metres)} m", anchor="middle")
    return shapely.box(x0 - 1, y0 - 7, x1 + 1, y0 + 1).union(text).buffer(_GAP_PX)


def plan_svg(
    layout: Layout,
    *,
    size_px: int = DEFAULT_PLAN_WIDTH_PX,
    title: Optional[str] = None,
    min_label_m: Optional[float] = None,
) -> str:
    """The floor plan of ``layout`` as SVG text (UTF-8, with an XML declaration).

    Args:
        layout: the room, metres, counter-clockwise floor polygon around the camera at (0, 0).
        size_px: side of the square drawing area, SVG px; a legend line is added below it.
        title: first legend line (e.g. the image name); none by default.
        min_label_m: shortest wall that gets a length label, metres (module docstring).

    Returns:
        The SVG document; the ``polygon#floor`` points are ``layout.floor_polygon`` in metres.
    """
    polygon = np.asarray(layout.floor_polygon, dtype=np.float64)
    perimeter = float(edge_lengths(polygon).sum())
    min_label_m = max(0.25, 0.02 * perimeter) if min_label_m is None else min_label_m
    frame = _Frame(np.vstack([polygon, np.zeros((1, 2))]), size_px)
    height = size_px + _LEGEND_PX
    root = ET.Element(
        "svg", xmlns=SVG_NAMESPACE, width=str(size_px), height=str(height), viewBox=f"0 0 {size_px} {height}"
    )
    ET.SubElement(root, "rect", width="100%", height="100%", fill="white")
    taken = _plan_group(root, polygon, frame)
    taken.append(_scale_bar(root, frame, size_px))
    _wall_labels(root, polygon, frame, min_label_m, taken, size_px)
    legend = ET.SubElement(root, "g", id="legend")
    lines = [title] if title else []
    lines.append(
        f"Area {layout.area_m2:.2f} m² · height {layout.layout_height:.2f} m · camera {layout.camera_height:.2f} m "
        f"above the floor · {layout.n_vertices} corners"
    )
    for number, line in enumerate(lines):
        _text(legend, np.array([_MARGIN_PX / 2, size_px + 22 + 20 * number]), line)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _plan(layout: Layout, source: OutputSource) -> str:
    return plan_svg(layout, title=source.title)


FORMAT = OutputFormat("plan", "image/svg+xml", ".plan.svg", _plan, "SVG floor plan with wall lengths")
