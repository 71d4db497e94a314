"""Shared fixtures. Real data lives outside the repo (licences forbid copying it): in the folder that
``SEG2REG_DATA`` names, by default ``../shared/data`` beside the clone."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any, Iterator

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"
DATA_ENV = "SEG2REG_DATA"
"""The environment variable naming the real-data folder (``zind_sample/``, ``demo_panos/``)."""

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
CHROMIUM_WINDOW = "1280,2400"


def real_data_dir() -> Path:
    """``$SEG2REG_DATA`` (relative: to the current folder), else ``../shared/data`` beside the clone."""
    configured = os.environ.get(DATA_ENV, "").strip()
    return Path(configured).expanduser().resolve() if configured else SHARED_DIR / "data"


@pytest.fixture(scope="session")
def shared_data_dir() -> Path:
    """``real_data_dir()``; tests that need real panoramas skip cleanly when it is absent."""
    data = real_data_dir()
    if not data.is_dir():
        pytest.skip(f"real evaluation data not available at {data} (set {DATA_ENV} to its folder)")
    return data


@pytest.fixture(scope="session")
def demo_panoramas(shared_data_dir: Path) -> dict[str, Path]:
    """The demo panoramas (``demo_panos/*/``) by stem, sorted."""
    folder = shared_data_dir / "demo_panos"
    found = sorted(path for path in folder.glob("*/*") if path.suffix.lower() in IMAGE_SUFFIXES)
    if not found:
        pytest.skip(f"no demo panoramas in {folder}")
    return {path.stem: path for path in found}


@pytest.fixture(scope="session")
def demo_layouts(demo_panoramas: dict[str, Path]) -> dict:
    """The bundled model's layout (default options) of each demo panorama, by stem."""
    from seg2reg.service.runtime.predictor import LayoutPredictor

    predictor = LayoutPredictor()
    return {name: predictor.predict(path) for name, path in demo_panoramas.items()}


def _chromium() -> tuple[str, str]:
    """The Chromium binary and its driver; skips the test with the reason when either is absent."""
    binary = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_path = shutil.which("chromedriver")
    if binary is None or driver_path is None:
        pytest.skip("Chromium and its driver are absent: apt-get install chromium chromium-driver")
    return binary, driver_path


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "chromium: uses the chromium fixture; skipped before any fixture without it")


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker("chromium"):
        _chromium()


@pytest.fixture(scope="module")
def chromium() -> Iterator[Any]:
    """A headless Chromium (a ``selenium.webdriver.Chrome``, window ``CHROMIUM_WINDOW``) that keeps its
    console log (``get_log("browser")``), quit after the module.

    Needs Debian's ``chromium`` and ``chromium-driver`` (``.ci/run`` installs them) and Selenium (the
    ``test`` extra); skips with the reason otherwise (a module marked ``chromium``: before its other
    fixtures start)."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (the test extra has it)")
    binary, driver_path = _chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", f"--window-size={CHROMIUM_WINDOW}"):
        options.add_argument(argument)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=webdriver.ChromeService(executable_path=driver_path), options=options)
    try:
        yield driver
    finally:
        driver.quit()
