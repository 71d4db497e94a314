"""Issue 35's defects, each with a test that fails on the code before it: readiness that recovers,
auth before the body, the small limits. (The image size's defects are in ``test_image_io``.)"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from seg2reg.service.app import create_app
from seg2reg.service.errors import InvalidModelError
from seg2reg.service.settings import ServiceSettings

RECOVERY_BOUND_S = 10.0
"""The issue's target: ready again within 10 s of the cause of the failures being gone."""


def _client(**settings: object) -> TestClient:
    settings.setdefault("inference", "threads")
    return TestClient(create_app(ServiceSettings(**settings)))  # type: ignore[arg-type]


def _post(client: TestClient, image: bytes, headers: dict | None = None, **form: str):  # type: ignore[no-untyped-def]
    return client.post("/layout", files={"image": ("pano.png", image, "image/png")}, data=form, headers=headers)


def _wait_ready(client: TestClient, bound_s: float) -> float:
    """Seconds until ``/readyz`` answers 200 (``bound_s`` + 1 when it does not within ``bound_s``)."""
    start = time.monotonic()
    while time.monotonic() - start < bound_s:
        if client.get("/readyz").status_code == 200:
            return time.monotonic() - start
        time.sleep(0.05)
    return bound_s + 1


def test_readiness_recovers_without_a_restart_once_the_cause_is_gone(
    oracle_model_path: Path, panorama_png: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    with _client(model_path=oracle_model_path, intra_op_threads=1, ready_after_failures=3, ready_probe_s=0.5) as svc:
        predictor = svc.app.state.predictor
        working = predictor.predict

        def broken(*args: object, **kwargs: object) -> None:
            raise InvalidModelError("the network's output has the wrong shape")

        monkeypatch.setattr(predictor, "predict", broken)
        assert [_post(svc, panorama_png).status_code for _ in range(3)] == [500, 500, 500]
        refused = _post(svc, panorama_png)
        assert refused.status_code == 503 and refused.json()["error"]["code"] == "model_not_ready"
        ready = svc.get("/readyz")
        assert ready.status_code == 503
        assert "failed on the last 3 requests" in ready.json()["message"]
        assert "retries every 0.5 s" in ready.json()["message"]
        assert _wait_ready(svc, 2.0) > 2.0  # the probes fail while the cause is there
        assert svc.get("/healthz").status_code == 200  # liveness stays up throughout

        monkeypatch.setattr(predictor, "predict", working)  # the cause is gone
        elapsed = _wait_ready(svc, RECOVERY_BOUND_S)
        assert elapsed <= 0.5 + 2.0, elapsed  # one probe interval plus one inference, well within 10 s
        assert _post(svc, panorama_png).status_code == 200
