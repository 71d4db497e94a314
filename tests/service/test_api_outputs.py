"""``POST /layout`` in every output format, read back: the same layout as the JSON answer."""

from __future__ import annotations

import json
import sys
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest
from fastapi.testclient import TestClient

from tests.service.test_outputs_mesh import read_glb

SVG = "{http://www.w3.org/2000/svg}"


def _post(client: TestClient, image: bytes, accept: str | None = None, **form: str):  # type: ignore[no-untyped-def]
    headers = {"Accept": accept} if accept else {}
    return client.post("/layout", files={"image": ("pano.png", image, "image/png")}, data=form, headers=headers)


@pytest.fixture(scope="module")
def reference(client: TestClient, panorama_png: bytes) -> dict:
    """The JSON answer the other formats must agree with."""
    response = _post(client, panorama_png)
    assert response.status_code == 200 and response.headers["content-type"] == "application/json"
    return response.json()


def test_the_overlay_is_a_png_of_the_uploaded_size(client: TestClient, panorama_png: bytes) -> None:
    response = _post(client, panorama_png, "image/png")
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    overlay = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
    uploaded = cv2.imdecode(np.frombuffer(panorama_png, np.uint8), cv2.IMREAD_COLOR)
    assert overlay.shape == uploaded.shape
    assert np.count_nonzero(np.any(overlay != uploaded, axis=2)) > 0, "nothing was drawn"


def test_the_plan_is_an_svg_of_the_json_polygon(client: TestClient, panorama_png: bytes, reference: dict) -> None:
    response = _post(client, panorama_png, "image/svg+xml")
    assert response.status_code == 200 and response.headers["content-type"].startswith("image/svg+xml")
    floor = ET.fromstring(response.content).find(f".//{SVG}polygon[@id='floor']")
    points = np.array([[float(c) for c in pair.split(",")] for pair in floor.get("points").split()])
    np.testing.assert_allclose(points, np.array(reference["floor_polygon"]), atol=1e-3)
    texts = [text.text for text in ET.fromstring(response.content).iter(f"{SVG}text")]
    assert "pano.png" in texts  # titled with the upload's file name, as the CLI titles it with the image's


def test_the_mesh_is_a_glb_whose_floor_is_the_polygon(client: TestClient, panorama_png: bytes, reference: dict) -> None:
    pytest.importorskip("trimesh")
    response = _post(client, panorama_png, "model/gltf-binary")
    assert response.status_code == 200 and response.headers["content-type"] == "model/gltf-binary"
    tree, _ = read_glb(response.content)
    positions = [tree["accessors"][p["attributes"]["POSITION"]] for m in tree["meshes"] for p in m["primitives"]]
    low = np.min([a["min"] for a in positions], axis=0)
    high = np.max([a["max"] for a in positions], axis=0)
    polygon = np.array(reference["floor_polygon"])
    # glTF (X, Y, Z) = (x, −z, −y): the bounding box spans the plan and floor to ceiling
    np.testing.assert_allclose([low[0], high[0]], [polygon[:, 0].min(), polygon[:, 0].max()], atol=1e-3)
    np.testing.assert_allclose([low[2], high[2]], [-polygon[:, 1].max(), -polygon[:, 1].min()], atol=1e-3)
    height, camera = reference["layout_height"], reference["camera_height"]
    np.testing.assert_allclose([low[1], high[1]], [-camera, height - camera], atol=1e-3)


def test_the_format_field_gives_horizonnet_json(client: TestClient, panorama_png: bytes, reference: dict) -> None:
    response = _post(client, panorama_png, "image/png", format="horizonnet")
    assert response.status_code == 200 and response.headers["content-type"] == "application/json"
    document = json.loads(response.content)
    assert set(document) == {"z0", "z1", "uv"}
    assert len(document["uv"]) == 2 * reference["num_corners"]
    assert document["z0"] == 50 and document["z1"] < 0


def test_the_format_field_mirrors_accept(client: TestClient, panorama_png: bytes) -> None:
    by_header = _post(client, panorama_png, "image/svg+xml").content
    assert _post(client, panorama_png, format="plan").content == by_header


def test_unacceptable_or_unknown_formats_are_refused(client: TestClient, panorama_png: bytes) -> None:
    response = _post(client, panorama_png, "text/html")
    assert response.status_code == 406 and response.json()["error"]["code"] == "not_acceptable"
    assert "image/png" in response.json()["error"]["message"]
    response = _post(client, panorama_png, format="pdf")
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_request"


def test_a_mesh_without_its_extra_is_501_naming_it(
    client: TestClient, panorama_png: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "trimesh", None)
    response = _post(client, panorama_png, "model/gltf-binary")
    assert response.status_code == 501 and response.json()["error"]["code"] == "missing_dependency"
    assert 'pip install "seg2reg[mesh]"' in response.json()["error"]["message"]


def test_the_schema_offers_every_media_type(client: TestClient) -> None:
    content = client.get("/openapi.json").json()["paths"]["/layout"]["post"]["responses"]["200"]["content"]
    assert set(content) == {"application/json", "image/png", "image/svg+xml", "model/gltf-binary"}
