"""The SVG floor plan's texts never overlap each other, the camera, the centre arrow or the scale bar.

The boxes are rebuilt here from the SVG alone (x, y, text-anchor, dominant-baseline, rotate, the
text's length at 0.65 em a character: DejaVu Sans's digits are 0.64 em), on synthetic rooms built
to crowd the labels and on the bundled model's plans of the demo panoramas.
"""

from __future__ import annotations

import itertools
import math
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
import shapely.affinity

from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs.plan_svg import SVG_NAMESPACE, plan_svg

NS = {"svg": SVG_NAMESPACE}
FONT_PX = 13.0
CHAR_PX = 0.65 * FONT_PX


def _layout(polygon: np.ndarray) -> Layout:
    polygon = orient_counterclockwise(np.asarray(polygon, dtype=np.float64))
    return Layout(polygon, 2.6, 1.6, polygon, polygon, np.zeros((0, 2)), "ceiling", 0.95)


def _text_box(element: ET.Element) -> shapely.Polygon:
    x, y = float(element.get("x")), float(element.get("y"))
    width = CHAR_PX * len(element.text)
    left = {"start": 0.0, "middle": -width / 2, "end": -width}[element.get("text-anchor", "start")]
    if element.get("dominant-baseline") == "middle":
        top, bottom = -0.6 * FONT_PX, 0.6 * FONT_PX
    else:
        top, bottom = -0.95 * FONT_PX, 0.25 * FONT_PX
    box = shapely.box(x + left, y + top, x + left + width, y + bottom)
    rotation = re.match(r"rotate\(([-\d.e]+) ([-\d.e]+) ([-\d.e]+)\)", element.get("transform", "rotate(0 0 0)"))
    angle, cx, cy = (float(value) for value in rotation.groups())
    turn = math.radians(angle)
    cos, sin = math.cos(turn), math.sin(turn)
    return shapely.affinity.affine_transform(
        box, [cos, -sin, sin, cos, cx - cos * cx + sin * cy, cy - sin * cx - cos * cy]
    )


def _marks(root: ET.Element) -> dict[str, shapely.Geometry]:
    """The camera dot, the centre arrow and the scale bar on screen."""
    group = root.find("svg:g[@id='plan']", NS)
    tx, ty, sx, sy = (float(n) for n in re.findall(r"-?[\d.]+", group.get("transform")))
    circle = group.find("svg:circle[@id='camera']", NS)
    camera = shapely.Point(tx, ty).buffer(float(circle.get("r")) * sx)
    numbers = [float(n) for n in re.findall(r"-?[\d.]+", group.find("svg:path[@id='centre-direction']", NS).get("d"))]
    points = np.array(numbers).reshape(-1, 2) * [sx, sy] + [tx, ty]
    arrow = shapely.MultiLineString([points[:2], points[2:]]).buffer(1.0)
    bar = root.find("svg:g[@id='scale-bar']/svg:path", NS).get("d")
    bar_points = np.array([float(n) for n in re.findall(r"-?[\d.]+", bar)]).reshape(-1, 2)
    return {"camera dot": camera, "centre arrow": arrow, "scale bar": shapely.LineString(bar_points).buffer(1.0)}


def _overlaps(svg: str) -> list[str]:
    root = ET.fromstring(svg.encode("utf-8"))
    legend = list(root.find("svg:g[@id='legend']", NS))  # below the drawing
    texts = [t for t in root.iter(f"{{{SVG_NAMESPACE}}}text") if t not in legend]
    items = {f"text {t.text!r} #{n}": _text_box(t) for n, t in enumerate(texts)}
    items.update(_marks(root))
    return [
        f"{a} / {b}"
        for (a, first), (b, second) in itertools.combinations(items.items(), 2)
        if first.intersects(second) and (a.startswith("text") or b.startswith("text"))
    ]


def _wall_label_count(svg: str) -> tuple[int, int]:
    group = ET.fromstring(svg.encode("utf-8")).find("svg:g[@id='wall-lengths']", NS)
    return len(group.findall("svg:text", NS)), int(group.get("data-omitted"))


def _rng_room(seed: int) -> np.ndarray:
    """A random star-shaped room around the camera: 5–24 corners, 0.4–6 m from it."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(5, 25))
    angles = np.sort(rng.uniform(0.0, 2 * np.pi, count))
    radii = rng.uniform(0.4, 6.0, count)
    return np.column_stack([np.cos(angles), np.sin(angles)]) * radii[:, None]


SYNTHETIC_ROOMS = {
    "L": np.array([[-1.5, -1.2], [1.5, -1.2], [1.5, 1.0], [3.0, 1.0], [3.0, 2.5], [-1.5, 2.5]]),
    # The arrow runs up the corridor (+y); its label sits where the top wall's label would.
    "corridor": np.array([[-0.4, -1.0], [0.4, -1.0], [0.4, 6.0], [-0.4, 6.0]]),
    # Many short walls close together: a zigzag wall of 0.5 m teeth.
    "zigzag": np.vstack(
        [[[-3.0, -2.0], [3.0, -2.0], [3.0, 2.0]], [[3.0 - 0.5 * k, 2.0 + 0.4 * (k % 2)] for k in range(13)]]
    ),
    # A small room: the camera label and the arrow fill most of it.
    "closet": np.array([[-0.5, -0.4], [0.6, -0.4], [0.6, 0.5], [-0.5, 0.5]]),
    **{f"random {seed}": _rng_room(seed) for seed in range(12)},
}


@pytest.mark.parametrize("name", sorted(SYNTHETIC_ROOMS))
def test_no_text_overlaps_on_synthetic_rooms(name: str) -> None:
    svg = plan_svg(_layout(SYNTHETIC_ROOMS[name]))
    assert _overlaps(svg) == []


def test_the_l_room_labels_every_wall() -> None:
    assert _wall_label_count(plan_svg(_layout(SYNTHETIC_ROOMS["L"]))) == (6, 0)


def test_a_crowded_room_labels_most_walls_and_counts_the_rest() -> None:
    polygon = orient_counterclockwise(SYNTHETIC_ROOMS["zigzag"])
    lengths = np.hypot(*(np.roll(polygon, -1, axis=0) - polygon).T)
    shown, omitted = _wall_label_count(plan_svg(_layout(polygon)))
    assert shown + omitted == np.count_nonzero(lengths >= max(0.25, 0.02 * lengths.sum()))
    assert shown >= 0.75 * (shown + omitted)


def test_the_checker_sees_an_overlap() -> None:
    svg = plan_svg(_layout(SYNTHETIC_ROOMS["L"]))
    root = ET.fromstring(svg.encode("utf-8"))
    first = root.find("svg:g[@id='wall-lengths']/svg:text", NS)
    centre = next(t for t in root.iter(f"{{{SVG_NAMESPACE}}}text") if t.text.startswith("panorama centre"))
    first.set("x", centre.get("x"))
    first.set("y", centre.get("y"))
    first.set("transform", f"rotate(0 {centre.get('x')} {centre.get('y')})")
    assert _overlaps(ET.tostring(root, encoding="unicode")) != []


def test_no_text_overlaps_on_the_demo_plans(demo_layouts: dict) -> None:
    for name, layout in demo_layouts.items():
        svg = plan_svg(layout, title=name)
        assert _overlaps(svg) == [], name
        shown, omitted = _wall_label_count(svg)
        assert shown >= 1, name
