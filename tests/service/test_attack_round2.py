"""Issue 35's defects, each with a test that fails on the code before it: readiness that recovers,
auth before the body, the small limits. (The image size's defects are in ``test_image_io``.)"""

from __future__ import annotations

import json
import time
from pathlib import Path

import anyio
import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.settings import ServiceSettings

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


def _raw_post(app: object, headers: dict[str, str], body_chunks: int) -> tuple[int, int, bytes]:
    """POST /layout straight into the ASGI ``app`` with a body of ``body_chunks`` 1 MB chunks (a
    declared 62 MB upload): (status, chunks the app asked for, response body)."""
    asked, sent = [0], []
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/layout",
        "raw_path": b"/layout",
        "root_path": "",
        "query_string": b"",
        "server": ("testserver", 80),
        "client": ("client", 1234),
        "headers": [
            (b"content-type", b"multipart/form-data; boundary=xyz"),
            (b"content-length", str(body_chunks << 20).encode()),
            *((name.lower().encode(), value.encode()) for name, value in headers.items()),
        ],
    }

    async def receive() -> dict:
        asked[0] += 1
        return {"type": "http.request", "body": b"x" * (1 << 20), "more_body": asked[0] < body_chunks}

    async def send(message: dict) -> None:
        sent.append(message)

    anyio.run(app, scope, receive, send)  # type: ignore[arg-type]
    status = next(m["status"] for m in sent if m["type"] == "http.response.start")
    return status, asked[0], b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")


@pytest.mark.parametrize("key", [None, "wrong", ""])
def test_an_unauthenticated_upload_is_refused_before_its_body_is_read(key: str | None) -> None:
    app = create_app(ServiceSettings(api_key="s3cret", inference="threads", max_upload_bytes=64 << 20))
    headers = {} if key is None else {"X-API-Key": key}
    status, asked, body = _raw_post(app, headers, body_chunks=62)
    assert status == 401 and json.loads(body)["error"]["code"] == "unauthorized"
    assert asked == 0  # not a byte of the 62 MB: no temp file, no parse, no wait for the body


def test_the_right_key_lets_the_body_be_read() -> None:
    app = create_app(ServiceSettings(api_key="s3cret", inference="threads", max_upload_bytes=64 << 20))
    status, asked, _ = _raw_post(app, {"X-API-Key": "s3cret"}, body_chunks=2)
    assert asked > 0 and status != 401  # past auth: the (unstarted) service reads the body, then answers


@pytest.mark.parametrize("empty", ["", "  "])
def test_an_empty_api_key_setting_is_a_start_up_error(empty: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SEG2REG_API_KEY", empty)
    with pytest.raises(ValidationError, match="api_key"):
        ServiceSettings()
