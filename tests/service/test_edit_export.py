"""``POST /layout/export``: an edited layout validated and rendered by the writers ``predict`` uses."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np
import pytest
import shapely
from fastapi.testclient import TestClient

from seg2reg.data.labelled import layout_json_record
from seg2reg.service.outputs.edits import MAX_CORNERS
from tests.service.test_outputs_mesh import read_glb

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def predicted(client: TestClient, panorama_png: bytes) -> dict:
    response = client.post("/layout", files={"image": ("pano.png", panorama_png, "image/png")})
    assert response.status_code == 200
    return response.json()


def _export(client: TestClient, layout: object, fmt: str, image: bytes | None = None):  # type: ignore[no-untyped-def]
    text = layout if isinstance(layout, str) else json.dumps(layout)
    files = {"image": ("pano.png", image, "image/png")} if image is not None else None
    return client.post("/layout/export", data={"layout": text, "format": fmt}, files=files)


def _moved(document: dict, index: int, by: tuple[float, float]) -> dict:
    polygon = [list(point) for point in document["floor_polygon"]]
    polygon[index] = [polygon[index][0] + by[0], polygon[index][1] + by[1]]
    return {**document, "floor_polygon": polygon}


def test_an_edited_json_has_the_moved_corner_its_area_and_loads_as_a_label(
    client: TestClient, predicted: dict, panorama_png: bytes, tmp_path: Path
) -> None:
    edited = _moved(predicted, 0, (0.3, -0.2))
    edited["layout_height"] = predicted["layout_height"] + 0.25
    response = _export(client, edited, "json")
    assert response.status_code == 200 and response.headers["content-type"] == "application/json"
    document = response.json()
    expected = shapely.Polygon(edited["floor_polygon"])
    assert document["source"] == "edited"
    assert document["area_m2"] == pytest.approx(expected.area, abs=1e-3)
    assert document["layout_height"] == pytest.approx(predicted["layout_height"] + 0.25, abs=1e-4)
    assert document["plane_agreement"] is None and document["model"] == predicted["model"]
    assert shapely.Polygon(document["floor_polygon"]).exterior.is_ccw
    lengths = [
        shapely.LineString([a, b]).length for a, b in zip(expected.exterior.coords[:-1], expected.exterior.coords[1:])
    ]
    assert sorted(document["wall_lengths_m"]) == pytest.approx(sorted(lengths), abs=1e-3)
    (tmp_path / "room.png").write_bytes(panorama_png)
    (tmp_path / "room.edited.json").write_text(response.text)
    record = layout_json_record(tmp_path / "room.png", tmp_path / "room.edited.json")
    assert record.extra["source"] == "edited"
    scale = 1.6 / predicted["camera_height"]
    assert shapely.Polygon(record.floor_polygon).area == pytest.approx(expected.area * scale**2, rel=1e-6)


def test_a_clockwise_polygon_is_stored_counter_clockwise(client: TestClient, predicted: dict) -> None:
    reversed_document = {**predicted, "floor_polygon": predicted["floor_polygon"][::-1]}
    document = _export(client, reversed_document, "json").json()
    assert shapely.Polygon(document["floor_polygon"]).exterior.is_ccw
    assert document["area_m2"] == pytest.approx(predicted["area_m2"], abs=1e-3)


def test_the_unedited_prediction_exports_the_predicted_files(
    client: TestClient, predicted: dict, panorama_png: bytes
) -> None:
    """The same writers: exporting the predicted JSON gives /layout's own plan, overlay and HorizonNet files."""
    for fmt in ("plan", "horizonnet", "overlay"):
        exported = _export(client, predicted, fmt, panorama_png)
        direct = client.post("/layout", files={"image": ("pano.png", panorama_png, "image/png")}, data={"format": fmt})
        assert exported.status_code == 200 and direct.status_code == 200, (fmt, exported.text, direct.text)
        assert exported.headers["content-type"] == direct.headers["content-type"], fmt
        if fmt == "overlay":
            mine, theirs = (
                cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR) for r in (exported, direct)
            )
            assert mine.shape == theirs.shape
            assert np.mean(np.any(mine != theirs, axis=2)) < 1e-3  # coordinates rounded to 0.1 mm in the JSON
        elif fmt == "horizonnet":
            np.testing.assert_allclose(exported.json()["uv"], direct.json()["uv"], atol=1e-2)
        else:  # the same document up to the JSON's 0.1 mm rounding: same elements, same texts, same corners
            mine, theirs = ET.fromstring(exported.content), ET.fromstring(direct.content)
            # the prediction's plan may carry what an edit has none of (e.g. its confidence): a superset
            theirs_texts = [e.text for e in theirs.iter() if e.text]
            assert [e.text for e in mine.iter() if e.text and e.text not in theirs_texts] == []
            assert len([e for e in mine.iter() if e.tag.endswith("text")]) >= len(theirs_texts) - 2
            np.testing.assert_allclose(_plan_points(exported.content), _plan_points(direct.content), atol=2e-4)


def _plan_points(svg: bytes) -> np.ndarray:
    floor = ET.fromstring(svg).find(f".//{SVG}polygon[@id='floor']")
    return np.array([[float(c) for c in pair.split(",")] for pair in floor.get("points").split()])


def test_the_plan_and_mesh_follow_the_edit(client: TestClient, predicted: dict, panorama_png: bytes) -> None:
    x, y = predicted["floor_polygon"][1]
    edited = _moved(predicted, 1, (0.1 * x, 0.1 * y))  # 10 % farther from the camera
    plan = _export(client, edited, "plan")
    assert plan.status_code == 200, plan.text
    np.testing.assert_allclose(_plan_points(plan.content), np.array(edited["floor_polygon"]), atol=1e-3)
    pytest.importorskip("trimesh")
    mesh = _export(client, edited, "mesh", panorama_png)
    assert mesh.status_code == 200 and mesh.headers["content-type"] == "model/gltf-binary"
    tree, _ = read_glb(mesh.content)
    positions = [tree["accessors"][p["attributes"]["POSITION"]] for m in tree["meshes"] for p in m["primitives"]]
    polygon = np.array(edited["floor_polygon"])
    assert min(a["min"][0] for a in positions) == pytest.approx(polygon[:, 0].min(), abs=1e-3)
    assert max(a["max"][0] for a in positions) == pytest.approx(polygon[:, 0].max(), abs=1e-3)


def test_label_cor_has_two_rows_per_corner(client: TestClient, predicted: dict, panorama_png: bytes) -> None:
    response = _export(client, predicted, "label_cor", panorama_png)
    assert response.status_code == 200 and response.headers["content-type"].startswith("text/plain")
    rows = [line.split() for line in response.text.splitlines() if line.strip()]
    assert len(rows) == 2 * predicted["num_corners"]


BOW_TIE = [[-1.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0]]
SQUARE = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"floor_polygon": BOW_TIE}, "not a simple polygon"),
        ({"floor_polygon": [[x + 5.0, y] for x, y in SQUARE]}, "camera"),
        ({"floor_polygon": SQUARE[:2]}, "floor_polygon"),
        ({"floor_polygon": SQUARE + [[-1.0, -1.0]]}, "repeats a corner"),
        ({"floor_polygon": [[2 * np.cos(a), 2 * np.sin(a)] for a in np.linspace(0, 6.28, MAX_CORNERS + 1)]}, "at most"),
        ({"layout_height": 1.0}, "below the camera"),
        ({"camera_height": -1.0}, "camera_height"),
        ({"floor_polygon": [[0.0, "x"], [1.0, 0.0], [0.0, 1.0]]}, "floor_polygon"),
    ],
)
def test_a_layout_that_is_not_a_room_is_a_clear_422(
    client: TestClient, predicted: dict, change: dict, fragment: str
) -> None:
    document = {**predicted, "floor_polygon": SQUARE, **change}
    response = _export(client, document, "json")
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["code"] == "invalid_layout" and fragment in error["message"]


def test_not_json_missing_image_and_unknown_fields_are_422(client: TestClient, predicted: dict) -> None:
    response = _export(client, "{not json", "json")
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_layout"
    response = _export(client, "[" * 50_000 + "]" * 50_000, "json")
    assert response.status_code == 422 and "nested too deeply" in response.json()["error"]["message"]
    response = _export(client, predicted, "overlay")
    assert response.status_code == 422 and "needs the panorama" in response.json()["error"]["message"]
    response = client.post("/layout/export", data={"layout": json.dumps(predicted), "colour": "red"})
    assert response.status_code == 422 and "colour" in response.json()["error"]["message"]
    response = _export(client, predicted, "pdf")
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_request"


@pytest.mark.parametrize("fmt", ["label_cor", "horizonnet"])
def test_an_image_the_service_does_not_take_is_refused_for_every_export(
    client: TestClient, predicted: dict, fmt: str
) -> None:
    ok, bmp = cv2.imencode(".bmp", np.zeros((64, 128, 3), np.uint8))
    assert ok
    direct = client.post("/layout", files={"image": ("pano.bmp", bmp.tobytes(), "image/bmp")})
    exported = client.post(
        "/layout/export",
        data={"layout": json.dumps(predicted), "format": fmt},
        files={"image": ("pano.bmp", bmp.tobytes(), "image/bmp")},
    )
    assert direct.status_code == exported.status_code and direct.status_code in (415, 422)
    assert exported.json()["error"]["code"] == direct.json()["error"]["code"]
