"""Shared fixtures. Real data lives outside the repo (licences forbid copying it): in the folder that
``SEG2REG_DATA`` names, by default ``../shared/data`` beside the clone."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"
DATA_ENV = "SEG2REG_DATA"
"""The environment variable naming the real-data folder (``zind_sample/``, ``demo_panos/``)."""

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")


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
