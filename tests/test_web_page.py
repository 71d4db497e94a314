"""The web page in a real headless Chromium against a real ``seg2reg serve`` on 127.0.0.1.

Needs Debian's ``chromium`` and ``chromium-driver`` (``apt-get install chromium chromium-driver``;
``.ci/run`` installs them) and Selenium from the ``test`` extra; skips with the reason otherwise.
With ``SEG2REG_SCREENSHOT=<path.png>`` set, the test saves the page as the README shows it.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from typing import Iterator

import cv2
import httpx
import pytest

from tests.bundled import EXAMPLE_IMAGE

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (the test extra has it)")
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support import expected_conditions  # noqa: E402
from selenium.webdriver.support.wait import WebDriverWait  # noqa: E402

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        CHROMIUM is None or CHROMEDRIVER is None,
        reason="Chromium and its driver are absent: apt-get install chromium chromium-driver",
    ),
]
PAGE_TIMEOUT_S = 60


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture(scope="module")
def service_url() -> Iterator[str]:
    """``seg2reg serve`` with the bundled model, ready."""
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    command = [sys.executable, "-m", "seg2reg.cli", "serve", "--host", "127.0.0.1", "--port", str(port)]
    env = {key: value for key, value in os.environ.items() if not key.startswith("SEG2REG_")}
    server = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + PAGE_TIMEOUT_S
        while time.monotonic() < deadline and server.poll() is None:
            try:
                if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.2)
        else:
            pytest.fail(f"seg2reg serve was not ready within {PAGE_TIMEOUT_S} s")
        yield url
    finally:
        server.terminate()
        server.wait(timeout=10)


@pytest.fixture(scope="module")
def browser() -> Iterator["webdriver.Chrome"]:
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,1500"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=webdriver.ChromeService(executable_path=str(CHROMEDRIVER)), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def _natural_size(browser: "webdriver.Chrome", element_id: str) -> tuple[int, int]:
    script = f"const i = document.getElementById('{element_id}'); return [i.naturalWidth, i.naturalHeight];"
    width, height = browser.execute_script(script)
    return int(width), int(height)


def test_the_page_shows_the_plan_and_overlay_of_the_bundled_example(
    browser: "webdriver.Chrome", service_url: str
) -> None:
    browser.get(service_url + "/")
    browser.find_element(By.ID, "file").send_keys(str(EXAMPLE_IMAGE))
    wait = WebDriverWait(browser, PAGE_TIMEOUT_S)
    wait.until(expected_conditions.text_to_be_present_in_element((By.ID, "status"), "done"))
    wait.until(lambda _: _natural_size(browser, "overlay")[0] > 0 and _natural_size(browser, "plan")[0] > 0)
    document = httpx.post(
        f"{service_url}/layout", files={"image": ("room.jpg", EXAMPLE_IMAGE.read_bytes())}, timeout=60
    ).json()
    assert browser.find_element(By.ID, "area").text == f"{document['area_m2']:.2f} m²"
    assert browser.find_element(By.ID, "corners").text == str(document["num_corners"])
    panorama_height, panorama_width = cv2.imread(str(EXAMPLE_IMAGE)).shape[:2]
    assert _natural_size(browser, "overlay") == (panorama_width, panorama_height)
    for link in ("download-json", "download-overlay", "download-plan"):
        assert browser.find_element(By.ID, link).get_attribute("href").startswith("blob:")
    screenshot = os.environ.get("SEG2REG_SCREENSHOT")
    if screenshot:
        browser.save_screenshot(screenshot)
