"""The review queue (``seg2reg serve --review DIR``): order, files served, atomic saves, no traversal."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Iterator

import pytest
import shapely
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from seg2reg.cli.main import app as cli
from seg2reg.data.labelled import load_labelled_dir
from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.review import add_review
from seg2reg.service.rest.settings import ServiceSettings

CONFIDENCES = {"kitchen": 0.9, "hall": 0.3, "bath": 0.6}


@pytest.fixture(scope="module")
def predicted(oracle_model_path: Path, panorama_png: bytes) -> dict:
    settings = ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads")
    with TestClient(create_app(settings)) as client:
        return client.post("/layout", files={"image": ("pano.png", panorama_png, "image/png")}).json()


@pytest.fixture()
def folder(tmp_path: Path, predicted: dict, panorama_png: bytes) -> Path:
    """Three reviewable rooms, a panorama without a layout, one in a subfolder, links out of the folder."""
    root = tmp_path / "queue"
    (root / "sub").mkdir(parents=True)
    for stem, confidence in CONFIDENCES.items():
        (root / f"{stem}.png").write_bytes(panorama_png)
        (root / f"{stem}.json").write_text(json.dumps({**predicted, "confidence": confidence}))
    (root / "orphan.png").write_bytes(panorama_png)
    (root / "sub" / "inner.png").write_bytes(panorama_png)
    (root / "sub" / "inner.json").write_text(json.dumps({**predicted, "confidence": 0.5}))
    (root / "sub" / "inner.overlay.png").write_bytes(panorama_png)  # an overlay predict drew: no panorama
    outside = tmp_path / "secret.png"
    outside.write_bytes(b"not for the reviewer")
    (tmp_path / "secret.json").write_text(json.dumps(predicted))
    os.symlink(outside, root / "link.png")
    os.symlink(tmp_path / "secret.json", root / "link.json")
    (tmp_path / "elsewhere").mkdir()
    shutil.copy(outside, tmp_path / "elsewhere" / "far.png")
    (tmp_path / "elsewhere" / "far.json").write_text(json.dumps(predicted))
    os.symlink(tmp_path / "elsewhere", root / "linked")  # a folder link leading out: nothing in it listed
    return root


@pytest.fixture()
def client(folder: Path, oracle_model_path: Path) -> Iterator[TestClient]:
    service = create_app(ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads"))
    add_review(service, folder)
    with TestClient(service) as test_client:
        yield test_client


def test_the_queue_lists_the_rooms_lowest_confidence_first(client: TestClient) -> None:
    items = client.get("/review/api/items").json()["items"]
    assert [item["name"] for item in items] == ["hall.png", "sub/inner.png", "bath.png", "kitchen.png"]
    assert [item["confidence"] for item in items] == [0.3, 0.5, 0.6, 0.9]
    assert not any(item["edited"] for item in items)
    page = client.get("/review")
    assert page.status_code == 200 and "review.js" in page.text


def test_an_item_serves_its_image_and_layout(client: TestClient, folder: Path) -> None:
    assert client.get("/review/api/items/hall.png/image").content == (folder / "hall.png").read_bytes()
    assert client.get("/review/api/items/hall.png/layout").json()["confidence"] == 0.3


@pytest.mark.parametrize(
    "name",
    ["..%2Fsecret.png", "%2E%2E%2Fsecret.png", "..", "hall.json", "orphan.png", "link.png", "linked%2Ffar.png", "nope"],
)
def test_no_name_reaches_outside_the_listed_panoramas(client: TestClient, name: str) -> None:
    for suffix in ("image", "layout"):
        response = client.get(f"/review/api/items/{name}/{suffix}")
        assert response.status_code == 404 and response.json()["error"]["code"] == "not_found", (name, suffix)
    response = client.post(f"/review/api/items/{name}/edited", content=b"{}")
    assert response.status_code == 404, name


def test_traversal_in_the_raw_path_is_not_served(client: TestClient) -> None:
    for path in ("/review/api/items/../../secret.png/image", "/review/api/items/sub/../../secret.png/image"):
        assert client.get(path).status_code == 404, path


def test_a_room_in_a_subfolder_is_served_and_saved_beside_its_panorama(
    client: TestClient, folder: Path, predicted: dict
) -> None:
    base = "/review/api/items/sub%2Finner.png"  # as the queue page asks: the name URL-encoded
    assert client.get(f"{base}/image").content == (folder / "sub" / "inner.png").read_bytes()
    assert client.get(f"{base}/layout").json()["confidence"] == 0.5
    response = client.post(f"{base}/edited", content=json.dumps(predicted).encode())
    assert response.status_code == 200 and response.json()["saved"] == "inner.edited.json"
    assert (folder / "sub" / "inner.edited.json").is_file() and not (folder / "inner.edited.json").exists()


def test_a_saved_edit_is_beside_the_image_and_loads_as_the_label(
    client: TestClient, folder: Path, predicted: dict
) -> None:
    source = (folder / "hall.json").read_bytes()
    x, y = predicted["floor_polygon"][0]
    edited = {**predicted, "floor_polygon": [[1.1 * x, 1.1 * y], *predicted["floor_polygon"][1:]]}
    response = client.post("/review/api/items/hall.png/edited", content=json.dumps(edited).encode())
    assert response.status_code == 200 and response.json()["saved"] == "hall.edited.json"
    assert (folder / "hall.json").read_bytes() == source, "the prediction was overwritten"
    on_disk = json.loads((folder / "hall.edited.json").read_text())
    assert on_disk["source"] == "edited"
    assert on_disk["area_m2"] == pytest.approx(shapely.Polygon(edited["floor_polygon"]).area, abs=1e-3)
    assert not [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
    assert client.get("/review/api/items/hall.png/layout").json()["source"] == "edited"
    assert [item["edited"] for item in client.get("/review/api/items").json()["items"]] == [True, False, False, False]
    (folder / "link.png").unlink()
    (folder / "link.json").unlink()
    samples = load_labelled_dir(folder)
    hall = next(sample for sample in samples if sample.name == "hall")
    assert hall.extra["source"] == "edited"
    scale = 1.6 / predicted["camera_height"]
    assert shapely.Polygon(hall.floor_polygon).area == pytest.approx(on_disk["area_m2"] * scale**2, rel=1e-4)


def test_an_invalid_edit_is_422_and_writes_nothing(client: TestClient, folder: Path, predicted: dict) -> None:
    bow_tie = {**predicted, "floor_polygon": [[-1, -1], [1, 1], [1, -1], [-1, 1]]}
    response = client.post("/review/api/items/bath.png/edited", content=json.dumps(bow_tie).encode())
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_layout"
    assert not (folder / "bath.edited.json").exists()


def test_a_layout_nested_too_deeply_is_422(client: TestClient, folder: Path) -> None:
    deep = ("[" * 50_000 + "]" * 50_000).encode()
    response = client.post("/review/api/items/bath.png/edited", content=deep)
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_layout"
    assert "nested too deeply" in response.json()["error"]["message"]
    assert not (folder / "bath.edited.json").exists()


@pytest.mark.parametrize(
    ("changes", "problem"),
    [
        ({"warnings": ["x"]}, "a warning of the layout JSON has no code"),
        ({"warnings": "x"}, "the layout JSON's warnings are not a list"),
        ({"confidence": "high", "plane_agreement": True, "area_m2": {"a": 1}, "num_corners": float("nan")}, None),
    ],
)
def test_a_hand_edited_layout_is_listed_with_its_problem(
    client: TestClient, folder: Path, predicted: dict, changes: dict, problem: object
) -> None:
    (folder / "hall.json").write_text(json.dumps({**predicted, **changes}))
    response = client.get("/review/api/items")
    assert response.status_code == 200
    rows = {item["name"]: item for item in response.json()["items"]}
    hall = rows["hall.png"]
    codes = [] if "warnings" in changes else [warning["code"] for warning in predicted["warnings"]]
    assert hall["problem"] == problem and hall["warnings"] == codes
    if "confidence" in changes:  # values that are not finite numbers are shown as unknown, and sort first
        assert (hall["confidence"], hall["area_m2"], hall["num_corners"]) == (None, None, None)
        assert next(iter(rows)) == "hall.png"
    assert set(rows) == {"hall.png", "sub/inner.png", "bath.png", "kitchen.png"}


def test_no_answer_of_the_queue_may_be_cached(client: TestClient) -> None:
    base = "/review/api/items"
    for path in (base, f"{base}/hall.png/image", f"{base}/hall.png/layout"):
        response = client.get(path)
        assert response.status_code == 200 and response.headers["cache-control"] == "no-store", path


@pytest.mark.parametrize("content", ['{"floor_polygon": [[1, 2],', "{}", '{"floor_polygon": "x", "layout_height": 3}'])
def test_a_layout_the_editor_cannot_open_is_a_422_naming_the_file(
    client: TestClient, folder: Path, predicted: dict, content: str
) -> None:
    (folder / "hall.json").write_text(content)
    response = client.get("/review/api/items/hall.png/layout")
    assert response.status_code == 422 and response.json()["error"]["code"] == "invalid_layout"
    assert response.json()["error"]["message"].startswith("hall.json is no layout the editor can open: ")
    (folder / "hall.json").write_text(json.dumps(predicted))
    (folder / "hall.edited.json").write_text(content)  # a saved edit broken by hand: listed, and refused
    rows = {item["name"]: item for item in client.get("/review/api/items").json()["items"]}
    assert rows["hall.png"]["edited"] and rows["hall.png"]["problem"].startswith("hall.edited.json is no layout")
    assert client.get("/review/api/items/hall.png/layout").status_code == 422


def test_the_review_routes_are_off_unless_asked_for(oracle_model_path: Path) -> None:
    service = create_app(ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads"))
    with TestClient(service) as test_client:
        for path in ("/review", "/review/api/items", "/review/api/items/hall.png/image"):
            assert test_client.get(path).status_code == 404, path


def test_serve_refuses_a_missing_review_folder_or_several_workers(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["serve", "--review", str(tmp_path / "missing")])
    assert result.exit_code != 0 and "review folder not found" in result.output
    result = CliRunner().invoke(cli, ["serve", "--review", str(tmp_path), "--workers", "2"])
    assert result.exit_code != 0 and "--workers 1" in result.output
