"""The pictures among the figures (``docs/figures.py``): saving them, and comparing them as a person would.

A screenshot's pixels depend on the machine's fonts, so a committed picture is compared with a
fresh one by its size (the width exactly, the height within ``HEIGHT_TOLERANCE``) and by the mean
grey-level difference of the two shrunk to ``THUMBNAIL_WIDTH`` columns (``MAX_DIFFERENCE``); what
the page says (area, corners, walls) is read from its DOM into ``docs/images/screenshots.json``
and compared exactly. An SVG is compared element by element: the same tags and texts, numbers
within ``SVG_TOLERANCE``.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ElementTree
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
THUMBNAIL_WIDTH = 96
MAX_DIFFERENCE = 0.02
"""Mean absolute grey-level difference of the thumbnails, 0–1, above which a picture is stale."""
HEIGHT_TOLERANCE = 0.05
SVG_TOLERANCE = 1e-3
"""Relative (and absolute) difference allowed between two numbers of an SVG."""
JPEG_QUALITY = 85
SCREENSHOT_PATHS = (
    "docs/images/web-page.png",
    "docs/images/editor-before.jpg",
    "docs/images/editor-after.jpg",
    "docs/images/screenshots.json",
)
WINDOW_WIDTH = 1280
DRAG_PX = (40, 30)
"""How far the ``editor-after`` screenshot's corner is dragged on the panorama, CSS pixels (x, y)."""
PAGE_TEXTS = ("status", "confidence", "area", "corners", "agreement")
START_TIMEOUT_S = 240
PAGE_TIMEOUT_S = 60


def save_jpeg(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    Image.open(source).convert("RGB").save(target, quality=JPEG_QUALITY)


def differences(committed: Path, fresh: Path) -> list[str]:
    """How ``committed`` differs from ``fresh`` to a reader: an empty list when it is up to date."""
    if committed.suffix == ".svg":
        return _svg_differences(committed.read_text(encoding="utf-8"), fresh.read_text(encoding="utf-8"))
    if committed.suffix == ".json":
        old, new = json.loads(committed.read_text(encoding="utf-8")), json.loads(fresh.read_text(encoding="utf-8"))
        return [f"{key}: committed {old.get(key)!r}, the code gives {new.get(key)!r}"
                for key in sorted(set(old) | set(new)) if old.get(key) != new.get(key)]  # fmt: skip
    return image_differences(Image.open(committed), Image.open(fresh))


def image_differences(committed: Image.Image, fresh: Image.Image) -> list[str]:
    (width, height), (fresh_width, fresh_height) = committed.size, fresh.size
    if width != fresh_width or abs(height - fresh_height) > HEIGHT_TOLERANCE * fresh_height:
        return [f"{width}×{height} pixels, the code gives {fresh_width}×{fresh_height}"]
    size = (THUMBNAIL_WIDTH, max(1, round(THUMBNAIL_WIDTH * height / width)))
    old, new = (
        np.asarray(image.convert("L").resize(size, Image.BILINEAR), float) / 255 for image in (committed, fresh)
    )
    difference = float(np.abs(old - new).mean())
    if difference > MAX_DIFFERENCE:
        return [f"looks different: mean grey-level difference {difference:.3f} > {MAX_DIFFERENCE}"]
    return []


_NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:e-?\d+)?")


def _numbers_close(old: str, new: str) -> bool:
    if _NUMBER.sub("#", old) != _NUMBER.sub("#", new):
        return False
    pairs = zip(map(float, _NUMBER.findall(old)), map(float, _NUMBER.findall(new)))
    return all(abs(a - b) <= SVG_TOLERANCE * max(1.0, abs(a)) for a, b in pairs)


def _svg_differences(committed: str, fresh: str) -> list[str]:
    old, new = list(ElementTree.fromstring(committed).iter()), list(ElementTree.fromstring(fresh).iter())
    if [e.tag for e in old] != [e.tag for e in new]:
        return [f"other elements: {len(old)} committed, {len(new)} from the code"]
    for a, b in zip(old, new):
        if (a.text or "").strip() != (b.text or "").strip():
            return [f"text {a.text!r}, the code gives {b.text!r}"]
        for name in sorted(set(a.attrib) | set(b.attrib)):
            if not _numbers_close(a.attrib.get(name, ""), b.attrib.get(name, "")):
                return [
                    f"<{a.tag.split('}')[-1]} {name}> is {a.attrib.get(name)!r}, the code gives {b.attrib.get(name)!r}"
                ]
    return []


# -- the screenshots ----------------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@contextmanager
def _service() -> Iterator[str]:
    """``seg2reg serve`` with the bundled model and no ``SEG2REG_*`` setting of this process, ready."""
    import httpx

    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    env = {key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")}
    env["SEG2REG_INFERENCE"] = "threads"  # the page does not depend on worker processes
    command = [sys.executable, "-m", "seg2reg.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
    server = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while server.poll() is None:
            try:
                if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
            if time.monotonic() > deadline:
                raise RuntimeError(f"seg2reg serve was not ready within {START_TIMEOUT_S} s")
        else:
            raise RuntimeError(f"seg2reg serve exited with {server.returncode}")
        yield url
    finally:
        server.terminate()
        server.wait(timeout=30)


def chromium() -> tuple[str, str] | None:
    """Chromium and its driver, or None when either is absent."""
    browser, driver = shutil.which("chromium") or shutil.which("chromium-browser"), shutil.which("chromedriver")
    return (browser, driver) if browser and driver else None


@contextmanager
def _browser() -> Iterator[Any]:
    from selenium import webdriver

    found = chromium()
    if found is None:
        raise RuntimeError("Chromium and its driver are absent: apt-get install chromium chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = found[0]
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", f"--window-size={WINDOW_WIDTH},1400"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=webdriver.ChromeService(executable_path=found[1]), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def _page_texts(browser: Any) -> dict[str, Any]:
    """What the page says: its numbers, the height field and each wall's line."""
    from selenium.webdriver.common.by import By

    texts: dict[str, Any] = {name: browser.find_element(By.ID, name).text for name in PAGE_TEXTS}
    texts["ceiling-height"] = browser.find_element(By.ID, "ceiling-height").get_attribute("value")
    texts["walls"] = [item.text for item in browser.find_elements(By.CSS_SELECTOR, "#walls li")]
    return texts


def _full_page(browser: Any, path: Path) -> None:
    """A screenshot of the whole page: the viewport made as tall as the document (no CSS height depends on it)."""
    height = browser.execute_script("return Math.ceil(document.documentElement.getBoundingClientRect().height);")
    metrics = {"width": WINDOW_WIDTH, "height": int(height), "deviceScaleFactor": 1, "mobile": False}
    browser.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", metrics)
    png = path.with_suffix(".png")
    browser.save_screenshot(str(png))
    if path.suffix != ".png":
        save_jpeg(png, path)
        png.unlink()


def _lone_handle(browser: Any) -> Any:
    """The panorama's floor-corner handle farthest from the others and from the image's sides."""
    from selenium.webdriver.common.by import By

    handles = browser.find_elements(By.CSS_SELECTOR, '#pano circle[data-role="floor-corner"]')
    centres = np.array([[h.rect["x"] + h.rect["width"] / 2, h.rect["y"] + h.rect["height"] / 2] for h in handles])
    pano = browser.find_element(By.ID, "pano").rect
    gaps = np.linalg.norm(centres[:, None] - centres[None], axis=2) + np.eye(len(centres)) * 1e9
    sides = np.minimum(centres[:, 0] - pano["x"], pano["x"] + pano["width"] - centres[:, 0])
    return handles[int(np.argmax(np.minimum(gaps.min(axis=1), sides)))]


def make_screenshots(context: Any, out: Path) -> None:
    """The page after the example's upload, the editor before and after a corner drag, and their texts."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions
    from selenium.webdriver.support.wait import WebDriverWait

    folder = out / "docs/images"
    folder.mkdir(parents=True, exist_ok=True)
    texts = {}
    with _service() as url, _browser() as browser:
        browser.get(url + "/")
        browser.find_element(By.ID, "file").send_keys(str(ROOT / "examples/synthetic_room.jpg"))
        done = expected_conditions.text_to_be_present_in_element((By.ID, "status"), "done")
        WebDriverWait(browser, PAGE_TIMEOUT_S).until(done)
        _full_page(browser, folder / "web-page.png")
        texts["web-page.png"] = _page_texts(browser)
        if browser.find_element(By.ID, "snap").is_selected():
            browser.find_element(By.ID, "snap").click()
        _full_page(browser, folder / "editor-before.jpg")
        texts["editor-before.jpg"] = _page_texts(browser)
        (dx, dy), handle, pano = DRAG_PX, _lone_handle(browser), browser.find_element(By.ID, "pano").rect
        if handle.rect["x"] > pano["x"] + pano["width"] / 2:  # towards the middle: away from the seam
            dx = -dx
        ActionChains(browser).click_and_hold(handle).move_by_offset(dx // 2, dy // 2).move_by_offset(
            dx - dx // 2, dy - dy // 2
        ).release().perform()
        _full_page(browser, folder / "editor-after.jpg")
        texts["editor-after.jpg"] = _page_texts(browser)
    (folder / "screenshots.json").write_text(json.dumps(texts, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
