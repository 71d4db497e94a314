"""Fixtures of the service tests: the oracle model and panorama (``oracle_model``), and ``client``, the app
on the oracle model with in-process inference (a module may define its own ``client`` instead)."""

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.settings import ServiceSettings
from tests.service.oracle_model import oracle_model_path, panorama_png

__all__ = ["client", "oracle_model_path", "panorama_png"]


@pytest.fixture(scope="module")
def client(oracle_model_path: Path) -> Iterator[TestClient]:
    settings = ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads")
    with TestClient(create_app(settings)) as test_client:
        yield test_client
