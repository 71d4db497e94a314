"""The editor's client-side projection (``service/rest/web/geometry.js``) against the Python geometry on the
same points, run in headless Chromium (the module served from the package folder by http.server)."""

from __future__ import annotations

import functools
import http.server
import threading
from typing import Iterator

import numpy as np
import pytest
import shapely

from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection
from seg2reg.service.core.geometry.rectify import tilt_to_rotation
from seg2reg.service.rest.pages import WEB_DIR

pytestmark = [pytest.mark.slow, pytest.mark.chromium]

HEIGHT, WIDTH = 512, 1024
ROOM = [[-1.8, -1.2], [2.4, -1.2], [2.4, 0.6], [1.1, 0.6], [1.1, 2.9], [-1.8, 2.9]]
ALIGNMENT = {"applied": True, "pitch_deg": 4.3, "roll_deg": -2.7, "yaw_deg": 10.0, "confidence": 0.9}


@pytest.fixture(scope="module")
def geometry(chromium: "object") -> Iterator[object]:
    """The browser with geometry.js imported as ``window.g``."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(WEB_DIR))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        chromium.get(f"http://127.0.0.1:{server.server_address[1]}/review.html")
        load = """const done = arguments[0];
            import('/geometry.js').then((m) => { window.g = m; done(null); }, (e) => done(String(e)));"""
        error = chromium.execute_async_script(load)
        assert error is None, error
        yield chromium
    finally:
        server.shutdown()
        server.server_close()


def js(page: object, expression: str, *arguments: object) -> object:
    return page.execute_script(f"const g = window.g; return {expression};", *arguments)


def test_pixels_and_rays_match_equirect(geometry: object) -> None:
    rng = np.random.default_rng(0)
    rows, cols = rng.uniform(-0.5, HEIGHT - 0.5, 50), rng.uniform(-0.5, WIDTH - 0.5, 50)
    rays = js(
        geometry, f"arguments[0].map(([r, c]) => g.pixelToXyz(r, c, {HEIGHT}, {WIDTH}))", np.c_[rows, cols].tolist()
    )
    np.testing.assert_allclose(rays, equirect.pixel_to_xyz(rows, cols, HEIGHT, WIDTH), atol=1e-12)
    points = rng.normal(size=(50, 3))
    pixels = js(geometry, f"arguments[0].map((p) => g.xyzToPixel(p, {HEIGHT}, {WIDTH}))", points.tolist())
    np.testing.assert_allclose(np.array(pixels), np.stack(equirect.xyz_to_pixel(points, HEIGHT, WIDTH), 1), atol=1e-9)


def test_the_alignment_rotation_and_projection_match_python(geometry: object) -> None:
    rotation = tilt_to_rotation(ALIGNMENT["pitch_deg"], ALIGNMENT["roll_deg"])
    np.testing.assert_allclose(js(geometry, "g.alignmentRotation(arguments[0])", ALIGNMENT), rotation, atol=1e-12)
    corners = np.c_[np.array(ROOM), np.full(len(ROOM), 1.6)]
    pixels = js(
        geometry,
        f"arguments[0].map((p) => g.worldToPixel(p, g.alignmentRotation(arguments[1]), {HEIGHT}, {WIDTH}))",
        corners.tolist(),
        ALIGNMENT,
    )
    expected = np.stack(equirect.xyz_to_pixel(corners @ rotation, HEIGHT, WIDTH), 1)  # rotation.T @ p, row-wise
    np.testing.assert_allclose(np.array(pixels), expected, atol=1e-9)
    back = js(
        geometry,
        "arguments[0].map(([r, c]) => g.pixelToPlane(r, c, 1.6, g.alignmentRotation(arguments[1]), "
        f"{HEIGHT}, {WIDTH}))",
        expected.tolist(),
        ALIGNMENT,
    )
    np.testing.assert_allclose(back, np.array(ROOM), atol=1e-9)


def test_the_drawn_boundary_is_the_nearest_wall_on_each_column(geometry: object) -> None:
    lines = js(geometry, f"g.boundaryPolylines(arguments[0], 1.6, null, {HEIGHT}, {WIDTH}, 256)", ROOM)
    points = np.array([point for line in lines for point in line])
    cols, rows, walls = points[:, 0], points[:, 1], points[:, 2].astype(int)
    u = equirect.col_to_u(cols, WIDTH)
    distance, edge = ray_polygon_intersection(equirect.u_to_direction(u), np.array(ROOM))
    np.testing.assert_allclose(rows, equirect.v_to_row(equirect.plane_distance_to_v(distance, 1.6), HEIGHT), atol=1e-6)
    assert (walls == edge).mean() > 0.99  # a ray through a corner may name either wall


def test_area_lengths_simplicity_and_snapping(geometry: object) -> None:
    room = shapely.Polygon(ROOM)
    assert js(geometry, "g.area(arguments[0])", ROOM) == pytest.approx(room.area, abs=1e-12)
    lengths = js(geometry, "g.wallLengths(arguments[0])", ROOM)
    np.testing.assert_allclose(lengths, np.linalg.norm(np.roll(ROOM, -1, 0) - np.array(ROOM), axis=1), atol=1e-12)
    bow_tie = [[-1, -1], [1, 1], [1, -1], [-1, 1]]
    assert js(geometry, "[g.isSimple(arguments[0]), g.isSimple(arguments[1])]", ROOM, bow_tie) == [True, False]
    assert js(geometry, "g.containsOrigin(arguments[0])", ROOM) is True
    snapped = js(geometry, "g.snapCorner(arguments[0], 2, [2.5, 0.7], g.dominantAngle(arguments[0]), 12)", ROOM)
    np.testing.assert_allclose(snapped, [2.4, 0.6], atol=1e-9)  # both walls back on the room's axes
