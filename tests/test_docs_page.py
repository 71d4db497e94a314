"""``/docs`` in a real headless Chromium, offline: the vendored Swagger UI renders the OpenAPI 3.1
document FastAPI serves, down to the ``POST /layout`` operation (the 4.15 bundle said "Unable to
render this definition"). The app runs in this process on 127.0.0.1 with an oracle model; the
page may fetch nothing but that server (no CDN) and log no console error.

The browser is the ``chromium`` fixture (``tests/conftest.py``), which skips without Chromium or Selenium.
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Iterator

import pytest
import uvicorn

from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.settings import ServiceSettings
from tests.service.oracle_model import oracle_model_path  # noqa: F401 (a fixture)

webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (the test extra has it)")
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support import expected_conditions  # noqa: E402
from selenium.webdriver.support.wait import WebDriverWait  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.chromium]
PAGE_TIMEOUT_S = 60


@pytest.fixture(scope="module")
def docs_url(oracle_model_path: Path) -> Iterator[str]:  # noqa: F811
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = int(probe.getsockname()[1])
    settings = ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads")
    server = uvicorn.Server(uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + PAGE_TIMEOUT_S
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started, "the service did not start"
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def test_docs_render_the_layout_operation_offline(chromium: "webdriver.Chrome", docs_url: str) -> None:
    chromium.get(f"{docs_url}/docs")
    wait = WebDriverWait(chromium, PAGE_TIMEOUT_S)
    operation = wait.until(
        expected_conditions.presence_of_element_located((By.ID, "operations-default-post_layout_layout_post"))
    )
    assert operation.find_element(By.CSS_SELECTOR, ".opblock-summary-method").text == "POST"
    assert operation.find_element(By.CSS_SELECTOR, ".opblock-summary-path").text.replace("\u200b", "") == "/layout"
    assert "Unable to render" not in chromium.page_source
    fetched = chromium.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert fetched and all(url.startswith(docs_url) for url in fetched), fetched
    errors = [entry for entry in chromium.get_log("browser") if entry["level"] == "SEVERE"]
    assert errors == [], errors
