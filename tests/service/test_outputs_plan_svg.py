"""The SVG floor plan: valid XML, the polygon in metres, +y drawn up (not mirrored), labels beside walls."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely

from seg2reg.service.core.geometry.polygon import orient_counterclockwise
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs.plan_svg import SVG_NAMESPACE, plan_svg

NS = {"svg": SVG_NAMESPACE}
L_ROOM = np.array([[-1.5, -1.2], [1.5, -1.2], [1.5, 1.0], [3.0, 1.0], [3.0, 2.5], [-1.5, 2.5]])


def make_layout(polygon: np.ndarray) -> Layout:
    polygon = orient_counterclockwise(polygon)
    return Layout(polygon, 2.75, 1.55, polygon, polygon, np.zeros((0, 2)), "floor", 0.97)


def parse(svg: str) -> ET.Element:
    assert svg.startswith('<?xml version="1.0" encoding="UTF-8"?>')
    return ET.fromstring(svg.encode("utf-8"))


def plan_transform(root: ET.Element) -> tuple[float, float, float, float]:
    """(tx, ty, sx, sy) of ``<g id="plan">``: screen = (tx + sx·x, ty + sy·y)."""
    group = root.find("svg:g[@id='plan']", NS)
    numbers = [float(n) for n in re.findall(r"-?[\d.]+", group.get("transform"))]
    return numbers[0], numbers[1], numbers[2], numbers[3]


def test_the_polygon_is_the_layout_in_metres_drawn_with_y_up() -> None:
    layout = make_layout(L_ROOM)
    root = parse(plan_svg(layout))
    assert root.tag == f"{{{SVG_NAMESPACE}}}svg"
    floor = root.find("svg:g[@id='plan']/svg:polygon[@id='floor']", NS)
    points = np.array([pair.split(",") for pair in floor.get("points").split()], dtype=float)
    np.testing.assert_allclose(points, layout.floor_polygon, atol=1e-4)
    tx, ty, sx, sy = plan_transform(root)
    # +x to the right and +y up on screen (SVG's y points down): the view from above, not mirrored.
    assert sx > 0 and sy == -sx
    # The whole plan lies inside the drawing.
    screen = np.stack([tx + sx * points[:, 0], ty + sy * points[:, 1]], axis=1)
    assert screen.min() > 0 and screen.max() < float(root.get("width"))


def test_the_centre_column_arrow_points_along_plus_y_from_the_camera() -> None:
    root = parse(plan_svg(make_layout(L_ROOM)))
    camera = root.find("svg:g[@id='plan']/svg:circle[@id='camera']", NS)
    assert (float(camera.get("cx")), float(camera.get("cy"))) == (0.0, 0.0)
    arrow = root.find("svg:g[@id='plan']/svg:path[@id='centre-direction']", NS).get("d")
    shaft_end = [float(n) for n in re.match(r"M 0,0 L ([-\d.]+),([-\d.]+)", arrow).groups()]
    assert shaft_end[0] == 0.0 and shaft_end[1] > 0  # u = 0 looks along +y


def test_each_wall_is_labelled_with_its_length_outside_the_room() -> None:
    layout = make_layout(L_ROOM)
    root = parse(plan_svg(layout))
    tx, ty, sx, sy = plan_transform(root)
    labels = root.findall("svg:g[@id='wall-lengths']/svg:text", NS)
    polygon = layout.floor_polygon
    lengths = np.hypot(*(np.roll(polygon, -1, axis=0) - polygon).T)
    assert [label.text for label in labels] == [f"{length:.2f} m" for length in lengths]
    room = shapely.Polygon(polygon)
    for label in labels:
        k = int(label.get("data-wall"))
        at = np.array([(float(label.get("x")) - tx) / sx, (float(label.get("y")) - ty) / sy])
        middle = (polygon[k] + polygon[(k + 1) % len(polygon)]) / 2
        assert np.hypot(*(at - middle)) < 0.2 and not room.contains(shapely.Point(at))


def test_legend_scale_bar_and_escaped_title() -> None:
    layout = make_layout(L_ROOM)
    root = parse(plan_svg(layout, title='room <1> & "hall"'))
    legend = [text.text for text in root.findall("svg:g[@id='legend']/svg:text", NS)]
    assert legend[0] == 'room <1> & "hall"'
    assert f"Area {layout.area_m2:.2f} m²" in legend[1] and "height 2.75 m" in legend[1]
    assert "camera 1.55 m" in legend[1]
    bar = root.find("svg:g[@id='scale-bar']", NS)
    metres = float(bar.get("data-metres"))
    assert metres / 10 ** np.floor(np.log10(metres)) in (1.0, 2.0, 5.0)
    xs = [float(n) for n in re.findall(r"([-\d.]+),", bar.find("svg:path", NS).get("d"))]
    assert max(xs) - min(xs) == pytest.approx(metres * plan_transform(root)[2], abs=1e-3)
    assert bar.find("svg:text", NS).text == f"{metres:g} m"


def test_a_polygon_with_many_vertices_labels_only_the_long_walls() -> None:
    angles = np.linspace(np.pi / 2, 3 * np.pi / 2, 240)
    half_disc = np.stack([1 + 2 * np.cos(angles), 2 * np.sin(angles)], axis=1)  # a 4 m wall closes it
    root = parse(plan_svg(make_layout(half_disc)))
    assert [label.text for label in root.findall("svg:g[@id='wall-lengths']/svg:text", NS)] == ["4.00 m"]
    assert len(root.find("svg:g[@id='plan']/svg:polygon", NS).get("points").split()) == 240
