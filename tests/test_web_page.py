"""The editor page in a real headless Chromium against a real ``seg2reg serve --review`` on 127.0.0.1.

The browser is the ``chromium`` fixture (``tests/conftest.py``), which skips with the reason without
Debian's ``chromium`` and ``chromium-driver`` or Selenium (the ``test`` extra), before the service starts.
Every expected number is computed here in Python (``seg2reg.service.core.geometry.equirect``, shapely)
from the layout the page was given and the pointer's known movement; no test reads the page's own
arithmetic. No page may log a console error. The screenshots the docs show are ``docs/figures.py``'s.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import cv2
import httpx
import numpy as np
import pytest
import shapely

from seg2reg.data.labelled import load_labelled_dir
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.rectify import tilt_to_rotation
from tests.bundled import EXAMPLE_IMAGE

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (the test extra has it)")
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.support import expected_conditions  # noqa: E402
from selenium.webdriver.support.wait import WebDriverWait  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.chromium]
PAGE_TIMEOUT_S = 60
START_TIMEOUT_S = 240  # a loaded CI machine takes minutes to start the service and its workers


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def review_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder ``serve --review`` serves (filled by the review test; rescanned on each request)."""
    return tmp_path_factory.mktemp("review")


@pytest.fixture(scope="module")
def service_url(review_dir: Path) -> Iterator[str]:
    """``seg2reg serve --review`` with the bundled model, ready."""
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    command = [sys.executable, "-m", "seg2reg.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
    command += ["--review", str(review_dir)]
    env = {key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")}
    env["SEG2REG_INFERENCE"] = "threads"  # the page does not depend on worker processes; a shared CI box starts faster
    server = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline and server.poll() is None:
            try:
                if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        else:
            pytest.fail(f"seg2reg serve was not ready within {START_TIMEOUT_S} s")
        yield url
    finally:
        server.terminate()
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


@pytest.fixture()
def page(chromium: "webdriver.Chrome") -> Iterator["webdriver.Chrome"]:
    """The browser; after the test, no console error was logged. It then leaves the page, whose
    unsaved edits ask before unloading (Chrome logs the blocked question: the next test's set-up
    drops that line)."""
    chromium.get_log("browser")
    yield chromium
    errors = [entry for entry in chromium.get_log("browser") if entry["level"] == "SEVERE"]
    chromium.get("about:blank")
    assert errors == [], errors


def upload(browser: "webdriver.Chrome", url: str) -> dict:
    """Open the page, upload the example, wait for the editor; the layout the page was given."""
    browser.get(url + "/")
    browser.find_element(By.ID, "file").send_keys(str(EXAMPLE_IMAGE))
    WebDriverWait(browser, PAGE_TIMEOUT_S).until(
        expected_conditions.text_to_be_present_in_element((By.ID, "status"), "done")
    )
    return browser.execute_script("return window.seg2reg.editor.source;")


def predict_example(url: str) -> dict:
    """The service's layout JSON of the example room, as the review queue's predictions are."""
    return httpx.post(f"{url}/layout", files={"image": ("room.jpg", EXAMPLE_IMAGE.read_bytes())}, timeout=60).json()


def set_snapping(browser: "webdriver.Chrome", on: bool) -> None:
    box = browser.find_element(By.ID, "snap")
    if box.is_selected() != on:
        box.click()


def rotation(layout: dict) -> np.ndarray:
    alignment = layout.get("alignment")
    if alignment and alignment["applied"]:
        return tilt_to_rotation(alignment["pitch_deg"], alignment["roll_deg"])
    return np.eye(3)


def floor_pixel(layout: dict, corner: np.ndarray, size: tuple[int, int]) -> tuple[float, float]:
    """Python's (row, column) of a floor corner on the input panorama."""
    point = rotation(layout).T @ np.array([corner[0], corner[1], layout["camera_height"]])
    rows, cols = equirect.xyz_to_pixel(point, *size)
    return float(rows), float(cols)


def pixel_to_floor(layout: dict, row: float, col: float, size: tuple[int, int]) -> np.ndarray:
    """Python's floor-plane point of pixel (row, col): the ray levelled, then met with z = camera height."""
    ray = rotation(layout) @ equirect.pixel_to_xyz(row, col, *size)
    return ray[:2] * layout["camera_height"] / ray[2]


def area_text(polygon: np.ndarray) -> str:
    return f"{shapely.Polygon(polygon).area:.2f} m²"


def lone_corner(pixels: np.ndarray, width: int) -> int:
    """The corner whose handle is farthest from the others and from the seam (an unambiguous target)."""
    gaps = np.linalg.norm(pixels[:, None] - pixels[None], axis=2) + np.eye(len(pixels)) * 1e9
    seam = np.minimum(pixels[:, 1], width - pixels[:, 1])
    return int(np.argmax(np.minimum(gaps.min(axis=1), seam)))


def drag(browser: "webdriver.Chrome", element: object, dx: int, dy: int) -> None:
    ActionChains(browser).click_and_hold(element).move_by_offset(dx // 2, dy // 2).move_by_offset(
        dx - dx // 2, dy - dy // 2
    ).release().perform()


def test_dragging_a_panorama_corner_moves_it_on_the_floor_and_undo_restores_it(
    page: "webdriver.Chrome", service_url: str
) -> None:
    layout = upload(page, service_url)
    set_snapping(page, False)
    width, height = page.execute_script("return [window.seg2reg.editor.width, window.seg2reg.editor.height];")
    size = (height, width)
    polygon = np.array(layout["floor_polygon"])
    assert page.find_element(By.ID, "area").text == area_text(polygon)
    pixels = np.array([floor_pixel(layout, corner, size) for corner in polygon])
    index = lone_corner(pixels, width)
    handle = page.find_element(By.CSS_SELECTOR, f'#pano circle[data-role="floor-corner"][data-index="{index}"]')
    css_width = page.execute_script("return parseFloat(getComputedStyle(document.getElementById('pano')).width);")
    scale = width / css_width  # image pixels per CSS pixel
    dx, dy = (40, 30) if pixels[index, 1] < width / 2 else (-40, 30)
    drag(page, handle, dx, dy)
    moved = polygon.copy()
    moved[index] = pixel_to_floor(layout, pixels[index, 0] + dy * scale, pixels[index, 1] + dx * scale, size)
    assert page.find_element(By.ID, "area").text == area_text(moved)
    walls = [item.text for item in page.find_elements(By.CSS_SELECTOR, "#walls li")]
    lengths = np.linalg.norm(np.roll(moved, -1, axis=0) - moved, axis=1)
    assert walls == [f"wall {i + 1}: {length:.2f} m" for i, length in enumerate(lengths)]
    page.find_element(By.ID, "undo").click()
    assert page.find_element(By.ID, "area").text == area_text(polygon)
    page.find_element(By.ID, "redo").click()
    assert page.find_element(By.ID, "area").text == area_text(moved)
    ActionChains(page).key_down(Keys.CONTROL).send_keys("z").key_up(Keys.CONTROL).perform()
    assert page.find_element(By.ID, "area").text == area_text(polygon)


def test_dragging_a_plan_corner_moves_it_by_the_plan_scale(page: "webdriver.Chrome", service_url: str) -> None:
    layout = upload(page, service_url)
    set_snapping(page, False)
    polygon = np.array(layout["floor_polygon"])
    box = [
        float(v) for v in page.execute_script("return document.getElementById('plan').getAttribute('viewBox');").split()
    ]
    rect = page.execute_script(
        "const s = getComputedStyle(document.getElementById('plan'));"
        "return [parseFloat(s.width), parseFloat(s.height)];"
    )
    metres_per_px = 1.0 / min(rect[0] / box[2], rect[1] / box[3])  # preserveAspectRatio meet
    index = int(np.argmax(np.hypot(polygon[:, 0], polygon[:, 1])))
    x, y = polygon[index]
    dx, dy = int(-np.sign(x) * 30), int(np.sign(y) * 20)  # toward the camera: the room stays simple
    drag(page, page.find_element(By.CSS_SELECTOR, f'#plan circle[data-index="{index}"]'), dx, dy)
    moved = polygon.copy()
    moved[index] += [dx * metres_per_px, -dy * metres_per_px]
    assert page.find_element(By.ID, "area").text == area_text(moved)


def test_a_click_on_a_wall_adds_a_corner_and_delete_removes_it(page: "webdriver.Chrome", service_url: str) -> None:
    layout = upload(page, service_url)
    polygon = np.array(layout["floor_polygon"])
    lengths = np.linalg.norm(np.roll(polygon, -1, axis=0) - polygon, axis=1)
    wall = int(np.argmax(lengths))
    ActionChains(page).move_to_element(
        page.find_element(By.CSS_SELECTOR, f'#plan line.hit[data-index="{wall}"]')
    ).click().perform()
    assert page.find_element(By.ID, "corners").text == str(len(polygon) + 1)
    added = np.array(page.execute_script("return window.seg2reg.editor.state.polygon;"))
    assert np.allclose(np.delete(added, wall + 1, axis=0), polygon)
    start, end = polygon[wall], polygon[(wall + 1) % len(polygon)]
    (dx, dy), (px, py) = end - start, added[wall + 1] - start
    offset = (dx * py - dy * px) / np.hypot(dx, dy)  # the new corner's distance from the wall's line
    assert abs(offset) < 0.05, "the new corner is not on the clicked wall"
    assert page.find_element(By.ID, "area").text == area_text(polygon)
    ActionChains(page).send_keys(Keys.DELETE).perform()
    assert page.find_element(By.ID, "corners").text == str(len(polygon))
    np.testing.assert_allclose(page.execute_script("return window.seg2reg.editor.state.polygon;"), polygon)


def test_dragging_the_ceiling_line_sets_the_height(page: "webdriver.Chrome", service_url: str) -> None:
    layout = upload(page, service_url)
    width, height = page.execute_script("return [window.seg2reg.editor.width, window.seg2reg.editor.height];")
    polygon = np.array(layout["floor_polygon"])
    assert np.allclose(rotation(layout), np.eye(3)), "the example is level; this test's ceiling formula assumes it"
    distance = float(_hits(np.array([[0.0, 1.0]]), polygon)[0])  # straight ahead, the centre column (u = 0)
    ceiling_z = layout["camera_height"] - layout["layout_height"]
    row = float(equirect.v_to_row(np.arctan2(ceiling_z, distance), height))
    box = page.execute_script(
        "const e = document.getElementById('pano'), r = e.getBoundingClientRect();"
        "return [r.left, r.top, r.width, r.height, e.clientLeft, e.clientTop, parseFloat(getComputedStyle(e).width)];"
    )
    left, top, box_width, box_height, border_x, border_y, content_width = box
    css = content_width / width  # CSS pixels per image pixel
    centre = (np.floor(left + box_width / 2), np.floor(top + box_height / 2))  # WebDriver's in-view centre point
    ox = round(left + border_x + (width / 2) * css - centre[0])
    oy = round(top + border_y + (row + 0.5) * css - centre[1])
    pano = page.find_element(By.ID, "pano")
    ActionChains(page).move_to_element_with_offset(pano, ox, oy).click_and_hold().move_by_offset(0, -15).move_by_offset(
        0, -15
    ).release().perform()
    pointer_col = (centre[0] + ox - left - border_x) / css - 0.5
    pointer_row = (centre[1] + oy - 30 - top - border_y) / css - 0.5
    u, v = equirect.col_to_u(pointer_col, width), equirect.row_to_v(pointer_row, height)
    reach = float(_hits(equirect.u_to_direction(np.array([u])), polygon)[0])
    expected = layout["camera_height"] - reach * np.tan(v)
    shown = float(page.find_element(By.ID, "ceiling-height").get_attribute("value"))
    assert shown == pytest.approx(expected, abs=0.006) and shown > layout["layout_height"] + 0.3


def _hits(directions: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    from seg2reg.service.core.geometry.polygon import ray_polygon_intersection

    return ray_polygon_intersection(directions, polygon)[0]


def test_the_edited_layout_exports_as_json_and_files(page: "webdriver.Chrome", service_url: str) -> None:
    layout = upload(page, service_url)
    page.execute_script("const e = window.seg2reg.editor; e.setCeiling(e.state.ceiling + 0.2);")
    script = """const done = arguments[arguments.length - 1];
        const read = async (f) => {
          const b = await window.seg2reg.exportAs(f);
          return [b.type, b.size, f === 'json' ? await b.text() : null];
        };
        const formats = ['json', 'plan', 'overlay', 'horizonnet', 'label_cor'];
        Promise.all(formats.map(read)).then(done, (e) => done(String(e)));"""
    answers = page.execute_async_script(script)
    assert isinstance(answers, list), answers
    kinds = [kind.split(";")[0] for kind, size, _ in answers if size > 0]
    assert kinds == ["application/json", "image/svg+xml", "image/png", "application/json", "text/plain"]
    exported = json.loads(answers[0][2])
    assert exported["source"] == "edited"
    assert exported["layout_height"] == pytest.approx(layout["layout_height"] + 0.2, abs=1e-4)
    np.testing.assert_allclose(exported["floor_polygon"], layout["floor_polygon"], atol=1e-4)
    assert f"{exported['area_m2']:.2f} m²" == page.find_element(By.ID, "area").text


def test_the_review_queue_is_in_confidence_order_and_saves_a_label(
    page: "webdriver.Chrome", service_url: str, review_dir: Path
) -> None:
    predicted = predict_example(service_url)
    confidences = {"kitchen": 0.82, "hall": 0.31, "bath": 0.55}
    for stem, confidence in confidences.items():
        shutil.copy(EXAMPLE_IMAGE, review_dir / f"{stem}.jpg")
        (review_dir / f"{stem}.json").write_text(json.dumps({**predicted, "confidence": confidence}))
    page.get(service_url + "/review")
    WebDriverWait(page, PAGE_TIMEOUT_S).until(expected_conditions.text_to_be_present_in_element((By.ID, "status"), "3"))
    rows = [row.get_attribute("data-name") for row in page.find_elements(By.CSS_SELECTOR, "#queue tbody tr")]
    assert rows == ["hall.jpg", "bath.jpg", "kitchen.jpg"]
    page.find_element(By.LINK_TEXT, "hall.jpg").click()
    WebDriverWait(page, PAGE_TIMEOUT_S).until(
        expected_conditions.text_to_be_present_in_element((By.ID, "status"), "opened")
    )
    assert page.find_element(By.ID, "confidence").text == "0.31"
    set_snapping(page, False)
    polygon = np.array(predicted["floor_polygon"])
    index = int(np.argmax(np.hypot(polygon[:, 0], polygon[:, 1])))
    drag(page, page.find_element(By.CSS_SELECTOR, f'#plan circle[data-index="{index}"]'), 12, 9)
    shown = page.find_element(By.ID, "area").text
    page.find_element(By.ID, "save").click()
    WebDriverWait(page, PAGE_TIMEOUT_S).until(
        expected_conditions.text_to_be_present_in_element((By.ID, "status"), "saved")
    )
    assert json.loads((review_dir / "hall.json").read_text())["confidence"] == 0.31, "the prediction was overwritten"
    saved = json.loads((review_dir / "hall.edited.json").read_text())
    assert saved["source"] == "edited" and area_text(np.array(saved["floor_polygon"])) == shown
    label = next(sample for sample in load_labelled_dir(review_dir) if sample.name == "hall")
    assert label.extra["source"] == "edited"
    scale = 1.6 / saved["camera_height"]
    assert shapely.Polygon(label.floor_polygon).area == pytest.approx(saved["area_m2"] * scale**2, rel=1e-4)


def test_a_ceiling_the_editor_cannot_take_is_named_beside_the_field_and_not_used(
    page: "webdriver.Chrome", service_url: str
) -> None:
    layout = upload(page, service_url)
    field, note = page.find_element(By.ID, "ceiling-height"), page.find_element(By.ID, "ceiling-note")
    before = field.get_attribute("value")
    assert before == f"{layout['layout_height']:.2f}" and not note.is_displayed()
    for typed in ("0", "60", "-2"):
        field.send_keys(Keys.CONTROL, "a")  # typed over, as a person does (clear() would fire a change first)
        field.send_keys(typed, Keys.TAB)
        assert note.is_displayed() and "at most 50 m" in note.text, typed
        assert field.get_attribute("value") == before  # back to the height the editor keeps
    field.send_keys(Keys.CONTROL, "a")
    field.send_keys("3.1", Keys.TAB)
    assert not note.is_displayed() and page.execute_script("return window.seg2reg.editor.state.ceiling;") == 3.1


def test_a_failed_upload_leaves_the_editor_and_an_empty_camera_height_is_the_default(
    page: "webdriver.Chrome", service_url: str, tmp_path: Path
) -> None:
    page.get(service_url + "/")
    page.find_element(By.ID, "camera-height").clear()  # empty: the service's 1.6 m, not an empty field
    page.find_element(By.ID, "file").send_keys(str(EXAMPLE_IMAGE))
    status = (By.ID, "status")
    WebDriverWait(page, PAGE_TIMEOUT_S).until(expected_conditions.text_to_be_present_in_element(status, "done"))
    assert page.execute_script("return window.seg2reg.editor.source;")["camera_height"] == 1.6
    photo = tmp_path / "photo.png"
    ok, encoded = cv2.imencode(".png", np.full((256, 256, 3), 128, np.uint8))
    photo.write_bytes(encoded.tobytes())
    page.find_element(By.ID, "file").send_keys(str(photo))
    WebDriverWait(page, PAGE_TIMEOUT_S).until(expected_conditions.text_to_be_present_in_element(status, "photo.png:"))
    shown = page.find_element(*status).text
    assert "not a 2:1" in shown and f"(the editor still shows {EXAMPLE_IMAGE.name})" in shown
    assert page.find_element(By.ID, "results").is_displayed()
    page.get_log("browser")  # the refused upload's 422 resource line: the status above is what a person reads


def test_a_layout_the_editor_cannot_open_is_named_on_the_page(
    page: "webdriver.Chrome", service_url: str, review_dir: Path
) -> None:
    shutil.copy(EXAMPLE_IMAGE, review_dir / "broken.jpg")
    (review_dir / "broken.json").write_text('{"floor_polygon": "x", "layout_height": "3"}')
    page.get(service_url + "/?review=broken.jpg")
    status = (By.ID, "status")
    WebDriverWait(page, PAGE_TIMEOUT_S).until(expected_conditions.text_to_be_present_in_element(status, "broken.json"))
    assert "invalid_layout: broken.json is no layout the editor can open" in page.find_element(*status).text
    assert not page.find_element(By.ID, "results").is_displayed()
    page.get_log("browser")  # the page's own 422 resource line: the message above is what a person reads
    for name in ("broken.jpg", "broken.json"):
        (review_dir / name).unlink()


def test_corner_handles_are_big_enough_for_a_finger_on_a_phone(page: "webdriver.Chrome", service_url: str) -> None:
    size = page.get_window_size()
    page.set_window_size(390, 844)
    try:
        upload(page, service_url)
        for view in ("pano", "plan"):
            handle = page.find_element(By.CSS_SELECTOR, f"#{view} circle.handle")
            assert handle.rect["width"] >= 17, (view, handle.rect)  # 9 px radius, less the stroke's rounding
    finally:
        page.set_window_size(size["width"], size["height"])


def test_a_room_in_a_subfolder_opens_from_the_queue_and_saves_beside_its_panorama(
    page: "webdriver.Chrome", service_url: str, review_dir: Path
) -> None:
    predicted = predict_example(service_url)
    room = review_dir / "kitchen"
    room.mkdir(exist_ok=True)
    shutil.copy(EXAMPLE_IMAGE, room / "pano.jpg")
    (room / "pano.json").write_text(json.dumps({**predicted, "confidence": 0.05}))
    page.get(service_url + "/review")
    WebDriverWait(page, PAGE_TIMEOUT_S).until(
        expected_conditions.presence_of_element_located((By.LINK_TEXT, "kitchen/pano.jpg"))
    )
    page.find_element(By.LINK_TEXT, "kitchen/pano.jpg").click()
    status = (By.ID, "status")
    WebDriverWait(page, PAGE_TIMEOUT_S).until(expected_conditions.text_to_be_present_in_element(status, "opened"))
    page.find_element(By.ID, "save").click()
    WebDriverWait(page, PAGE_TIMEOUT_S).until(expected_conditions.text_to_be_present_in_element(status, "saved"))
    assert json.loads((room / "pano.edited.json").read_text())["source"] == "edited"
    shutil.rmtree(room)
