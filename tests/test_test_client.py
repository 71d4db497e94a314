"""The tests' HTTP client: starlette's TestClient on httpx2, without its deprecation warning for httpx."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_the_test_client_imports_without_a_deprecation_warning() -> None:
    pytest.importorskip("httpx2", reason="the test extra's httpx2 is not installed")
    # A fresh interpreter: the warning is raised once, when starlette.testclient is first imported.
    code = "import fastapi.testclient, starlette.testclient as t; print(t.httpx.__name__)"
    result = subprocess.run(
        [sys.executable, "-W", "error::UserWarning", "-W", "error::DeprecationWarning", "-c", code],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "httpx2"
