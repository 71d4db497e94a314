"""The service under bad input, faults and load: sizes, blank images, unknown fields, readiness,
request ids, what responses never show, the API key, CORS, admission and body timeouts."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Iterator

import anyio
import cv2
import numpy as np
import onnx
import pytest
from fastapi.testclient import TestClient
from starlette.exceptions import HTTPException as StarletteHTTPException

from seg2reg.service.core.errors import InvalidModelError, OverloadedError
from seg2reg.service.rest.admission import Admission
from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.middleware import BodyLimits, LoadShedding
from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.runtime.image_io import ImageLimits, decoded_bytes
from tests.service.oracle_model import encode_image, oracle_logits, oracle_metadata, oracle_model, random_panorama


def _client(**settings: object) -> TestClient:
    settings.setdefault("inference", "threads")  # the worker processes have tests of their own
    return TestClient(create_app(ServiceSettings(**settings)))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def client(oracle_model_path: Path) -> Iterator[TestClient]:
    with _client(model_path=oracle_model_path, intra_op_threads=1) as test_client:
        yield test_client


def _post(client: TestClient, image: bytes, headers: dict | None = None, **form: str):  # type: ignore[no-untyped-def]
    return client.post("/layout", files={"image": ("pano.png", image, "image/png")}, data=form, headers=headers)


def _code(response) -> str:  # type: ignore[no-untyped-def]
    return response.json()["error"]["code"]


@pytest.mark.parametrize("height", [1, 16, 63])
def test_panoramas_below_64_rows_are_refused(client: TestClient, height: int) -> None:
    response = _post(client, encode_image(random_panorama(height)))
    assert response.status_code == 422 and _code(response) == "invalid_image"
    assert "too small a panorama" in response.json()["error"]["message"]


def test_a_64_row_panorama_is_enough(client: TestClient) -> None:
    assert _post(client, encode_image(random_panorama(64))).status_code == 200


@pytest.mark.parametrize("value", [0, 255, 128])
def test_blank_panoramas_are_uninformative_not_a_made_up_room(client: TestClient, value: int) -> None:
    response = _post(client, encode_image(np.full((256, 512, 3), value, np.uint8)))
    assert response.status_code == 422 and _code(response) == "uninformative_image"


def test_faint_noise_on_a_blank_panorama_is_still_uninformative(client: TestClient) -> None:
    rng = np.random.default_rng(0)
    faint = np.clip(40 + rng.normal(0.0, 1.0, (256, 512, 3)), 0, 255).astype(np.uint8)
    assert _code(_post(client, encode_image(faint))) == "uninformative_image"


def test_unknown_fields_and_a_second_image_are_refused(client: TestClient) -> None:
    png = encode_image(random_panorama(64))
    unknown = _post(client, png, camera_hieght="1.5")
    assert unknown.status_code == 422 and "unknown form fields: camera_hieght" in unknown.text
    twice = client.post(
        "/layout", files=[("image", ("a.png", png, "image/png")), ("image", ("b.png", png, "image/png"))]
    )
    assert twice.status_code == 422 and "more than once: image" in twice.text


def test_every_response_has_a_request_id_and_a_usable_one_is_echoed(client: TestClient) -> None:
    fresh = client.get("/healthz").headers["x-request-id"]
    assert len(fresh) == 32 and fresh != client.get("/healthz").headers["x-request-id"]
    assert client.get("/readyz", headers={"X-Request-ID": "trace-42"}).headers["x-request-id"] == "trace-42"
    assert len(client.get("/healthz", headers={"X-Request-ID": "bad id!"}).headers["x-request-id"]) == 32


def _runtime_failing_model(path: Path) -> Path:
    """A model that loads and honours its contract's shapes, but computes NaN logits at run time."""
    onnx.save(oracle_model(np.full(oracle_logits().shape, np.nan, np.float32), oracle_metadata()), str(path))
    return path


def test_a_model_that_fails_at_run_time_is_never_ready(tmp_path: Path, panorama_png: bytes) -> None:
    with _client(model_path=_runtime_failing_model(tmp_path / "nan.onnx")) as failing:
        assert failing.get("/healthz").status_code == 200
        ready = failing.get("/readyz")
        assert ready.status_code == 503 and "warm-up" in ready.json()["message"]
        assert str(tmp_path) not in ready.text
        assert _code(_post(failing, panorama_png)) == "model_not_ready"


def test_repeated_model_failures_turn_readiness_off_and_hide_the_details(
    oracle_model_path: Path, panorama_png: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    with _client(model_path=oracle_model_path, intra_op_threads=1, ready_after_failures=2) as service:
        assert service.get("/readyz").status_code == 200
        predictor = service.app.state.predictor

        def broken(*args: object) -> None:
            raise InvalidModelError("/srv/secret/model.onnx: onnxruntime said something internal")

        monkeypatch.setattr(predictor, "predict", broken)
        first = _post(service, panorama_png)
        assert first.status_code == 500 and "/srv/secret" not in first.text and "onnxruntime" not in first.text
        assert first.headers["x-request-id"] in first.json()["error"]["message"]
        assert service.get("/readyz").status_code == 200
        _post(service, panorama_png)
        assert service.get("/readyz").status_code == 503
        monkeypatch.undo()
        assert _post(service, panorama_png).status_code == 503  # not ready: refused before running


def test_the_api_key_guards_layout_only(oracle_model_path: Path, panorama_png: bytes) -> None:
    with _client(model_path=oracle_model_path, intra_op_threads=1, api_key="s3cret") as guarded:
        assert guarded.get("/healthz").status_code == 200
        for headers in (None, {"X-API-Key": "wrong"}, {"X-API-Key": ""}):
            refused = _post(guarded, panorama_png, headers=headers)
            assert refused.status_code == 401 and _code(refused) == "unauthorized"
        assert _post(guarded, panorama_png, headers={"X-API-Key": "s3cret"}).status_code == 200


def test_cors_is_off_by_default_and_follows_the_allow_list(oracle_model_path: Path) -> None:
    preflight = {"Origin": "https://app.example", "Access-Control-Request-Method": "POST"}
    with _client(model_path=oracle_model_path) as closed:
        assert "access-control-allow-origin" not in closed.options("/layout", headers=preflight).headers
    with _client(model_path=oracle_model_path, cors_origins=["https://app.example"]) as open_to_one:
        allowed = open_to_one.options("/layout", headers=preflight)
        assert allowed.headers["access-control-allow-origin"] == "https://app.example"
        other = open_to_one.options("/layout", headers={**preflight, "Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in other.headers


def test_admission_bounds_running_queued_and_decoded_bytes() -> None:
    async def scenario() -> list[str]:
        admission = Admission(max_concurrent=1, max_queue=1, memory_budget_bytes=1000, queue_timeout_s=0.2)
        outcomes = []
        async with admission.slot(400), admission.slot(400):
            for cost in (1, 300, 5000):
                try:
                    async with admission.slot(cost):
                        outcomes.append("admitted")
                except OverloadedError as exc:
                    outcomes.append(exc.message.split("(")[1].split(")")[0])
        async with admission.slot(900):
            outcomes.append(f"free again, {admission.bytes_in_flight} bytes")
        async with anyio.create_task_group() as tasks:
            tasks.start_soon(admission.run, time.sleep, 0.5)  # the only inference thread is busy
            await anyio.sleep(0.05)
            try:
                await admission.run(time.sleep, 0.0)
            except OverloadedError as exc:
                outcomes.append(exc.message.split("(")[1].split(")")[0])
        return outcomes

    assert anyio.run(scenario) == [
        "1 running and 1 queued",
        "1 running and 1 queued",
        "1 running and 1 queued",
        "free again, 900 bytes",
        "no inference thread free within 0.2 s",
    ]

    async def budget() -> str:
        admission = Admission(max_concurrent=4, max_queue=4, memory_budget_bytes=1000, queue_timeout_s=1)
        async with admission.slot(700):
            try:
                async with admission.slot(400):
                    return "admitted"
            except OverloadedError as exc:
                return exc.message

    assert "decoding budget of 1000 bytes in use" in anyio.run(budget)


def test_the_queue_shortens_for_a_window_after_a_refusal_the_full_queue_had_no_place_for() -> None:
    """3 queue places normally, 1 for 2 s after a refusal with all 4 places held (a fake clock),
    places already taken kept. The refusals the short queue itself causes do not prolong it: after a
    burst, clients that wait for each answer get the full queue back (they were refused for good)."""
    now = [100.0]
    admission = Admission(1, 3, 1000, 1.0, overload_queue=1, overload_window_s=2.0, clock=lambda: now[0])

    async def scenario() -> list[object]:
        seen: list[object] = [admission.queue_limit()]
        async with contextlib.AsyncExitStack() as held:
            for _ in range(4):
                await held.enter_async_context(admission.slot(1))
            seen.append(admission.full())
            with pytest.raises(OverloadedError, match="1 running and 3 queued"):
                await held.enter_async_context(admission.slot(1))
            seen += [admission.queue_limit(), admission.admitted]  # the 4 places taken stay
        async with admission.slot(1), admission.slot(1):
            seen.append(admission.full())  # 2 ≥ 1 running + 1 queued
            now[0] += 1.5
            with pytest.raises(OverloadedError, match="1 running and 1 queued"):
                async with admission.slot(1):
                    pass
            now[0] += 0.4  # 1.9 s after the refusal that shortened it: still short
            seen.append(admission.queue_limit())
            now[0] += 0.2  # 2.1 s: the short queue's own refusal 0.6 s ago did not prolong it
            seen += [admission.queue_limit(), admission.full()]
        return seen

    assert anyio.run(scenario) == [3, True, 1, 4, True, 1, 3, False]
    with_default = Admission(2, 6, 1000, 1.0)
    assert with_default.overload_queue == 6 and Admission(2, 6, 1000, 1.0, overload_queue=9).overload_queue == 6


def test_when_the_queue_shortens_its_newest_waiters_are_refused() -> None:
    """1 thread busy, 3 waiting; a refusal shortens the queue to 1: the 2 newest get 503, the oldest runs."""
    admission = Admission(1, 3, 1000, 5.0, overload_queue=1)
    outcomes: dict[str, str] = {}

    async def request(name: str, seconds: float) -> None:
        try:
            await admission.run(time.sleep, seconds)
            outcomes[name] = "ran"
        except OverloadedError as exc:
            outcomes[name] = exc.message.split("(")[1].split(")")[0]

    async def scenario() -> None:
        async with anyio.create_task_group() as tasks:
            tasks.start_soon(request, "running", 0.3)
            for name in ("first", "second", "third"):
                await anyio.sleep(0.02)
                tasks.start_soon(request, name, 0.0)
            await anyio.sleep(0.05)
            admission.arriving = 4  # the four, past the load shedding: a fifth finds every place held
            admission.refusal()

    anyio.run(scenario)
    shortened = "the queue shortened under overload"
    assert outcomes == {"running": "ran", "first": "ran", "second": shortened, "third": shortened}
    assert admission.limiter.borrowed_tokens == 0


def test_decoded_bytes_come_from_the_header_before_decoding() -> None:
    png = encode_image(random_panorama(64))
    # OpenCV holds the decoded RGB twice at its peak (bench/bench_decode_memory.py)
    assert decoded_bytes(png, ImageLimits()) == 2 * 3 * 64 * 128 + len(png)
    big = cv2.imencode(".jpg", np.zeros((512, 1024, 3), np.uint8))[1].tobytes()
    # DCT-scaled by 4, plus libjpeg's row buffers of 64 bytes a column
    assert decoded_bytes(big, ImageLimits(), min_height=128) == 2 * 3 * 128 * 256 + 64 * 1024 + len(big)


def test_requests_beyond_the_queue_are_refused_at_once_with_retry_after(
    oracle_model_path: Path, panorama_png: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = {"intra_op_threads": 1, "max_concurrent": 1, "max_queue": 0, "align": "off"}
    with _client(model_path=oracle_model_path, **settings) as service:
        predictor = service.app.state.predictor
        real_predict = predictor.predict

        def slow(*args: object):  # type: ignore[no-untyped-def]
            time.sleep(0.6)
            return real_predict(*args)

        monkeypatch.setattr(predictor, "predict", slow)
        responses: list = []
        threads = [threading.Thread(target=lambda: responses.append(_post(service, panorama_png))) for _ in range(3)]
        for thread in threads:
            thread.start()
            time.sleep(0.1)
        start = time.monotonic()
        for thread in threads:
            thread.join()
        statuses = sorted(r.status_code for r in responses)
        assert statuses == [200, 503, 503]
        refused = [r for r in responses if r.status_code == 503]
        assert all(r.headers["retry-after"] == "1" and _code(r) == "overloaded" for r in refused)
        assert all(r.headers["x-request-id"] for r in refused)
        assert time.monotonic() - start < 2.0


def test_a_full_service_refuses_before_reading_the_body() -> None:
    admission = Admission(max_concurrent=1, max_queue=1, memory_budget_bytes=1000, queue_timeout_s=1)
    calls: list[str] = []

    async def inner(scope, receive, send) -> None:  # type: ignore[no-untyped-def]
        calls.append("app")

    async def receive() -> dict:
        calls.append("receive")
        return {"type": "http.request", "body": b"x", "more_body": False}

    sent: list[dict] = []

    async def send(message: dict) -> None:
        sent.append(message)

    shedding = LoadShedding(inner, admission=admission, path="/layout")

    async def request(method: str, path: str) -> None:
        await shedding({"type": "http", "method": method, "path": path, "headers": []}, receive, send)

    async def scenario() -> None:
        await request("POST", "/layout")
        async with admission.slot(10), admission.slot(10):
            await request("GET", "/layout")
            await request("POST", "/healthz")
            assert calls == ["app", "app", "app"]
            await request("POST", "/layout")

    anyio.run(scenario)
    assert calls == ["app", "app", "app"]
    start = next(m for m in sent if m["type"] == "http.response.start")
    assert start["status"] == 503 and (b"retry-after", b"1") in start["headers"]
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    assert b'"overloaded"' in body


@pytest.mark.parametrize(
    ("cores", "max_concurrent", "max_queue", "overload_queue", "expected"),
    [
        (2, None, None, None, (6, 2)),
        (2, 1, None, None, (3, 1)),
        (2, None, 5, None, (5, 2)),
        (2, None, 1, None, (1, 1)),
        (2, None, None, 4, (6, 4)),
    ],
)
def test_the_default_queue_holds_three_requests_per_inference_and_one_under_overload(
    monkeypatch: pytest.MonkeyPatch,
    cores: int,
    max_concurrent: int | None,
    max_queue: int | None,
    overload_queue: int | None,
    expected: tuple[int, int],
) -> None:
    monkeypatch.setattr(os, "cpu_count", lambda: cores)
    settings = ServiceSettings(
        max_concurrent=max_concurrent, max_queue=max_queue, overload_queue=overload_queue, inference="threads"
    )
    assert (settings.queue_length, settings.overload_queue_length) == expected


def test_a_stalled_body_is_cut_off_with_408() -> None:
    async def stalled() -> dict:
        await anyio.sleep(5)
        return {"type": "http.request", "body": b"", "more_body": False}

    async def read(scope: dict, receive, send) -> None:  # type: ignore[no-untyped-def]
        await receive()

    async def send(message: dict) -> None:
        raise AssertionError("nothing may be sent")

    limits = BodyLimits(read, max_body_bytes=1000, timeout_s=0.2)
    scope = {"type": "http", "method": "POST", "path": "/layout", "headers": []}
    start = time.monotonic()
    with pytest.raises(StarletteHTTPException) as refused:
        anyio.run(limits, scope, stalled, send)
    assert refused.value.status_code == 408 and time.monotonic() - start < 1.0


def test_oracle_logits_stay_the_reference(client: TestClient) -> None:
    """The hardening leaves the happy path alone: a textured panorama still gets the oracle room."""
    response = _post(client, encode_image(random_panorama(64)), simplify="0", secondary="false", polygon="raw")
    assert response.status_code == 200
    assert response.json()["num_corners"] == oracle_logits().shape[1]


def test_large_uploads_at_concurrency_8_stay_within_the_decoding_budget(
    oracle_model_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Eight 2048×1024 PNGs (6 MiB each once decoded) against a budget that holds two: the bytes
    admitted at any moment never pass it, and what does not fit is refused, not queued in memory."""
    rows = np.broadcast_to(np.arange(1024, dtype=np.uint8)[:, None, None], (1024, 2048, 3))
    # eight different images: the result cache would run one of eight identical uploads only
    pngs = [cv2.imencode(".png", np.ascontiguousarray(rows + np.uint8(k)))[1].tobytes() for k in range(8)]
    cost = max(decoded_bytes(png, ImageLimits(), min_height=None) for png in pngs)
    with _client(model_path=oracle_model_path, intra_op_threads=1, memory_budget_bytes=int(2.5 * cost)) as service:
        admission = service.app.state.admission
        in_flight: list[int] = []
        real_run = admission.run

        async def watched_run(function, *args):  # type: ignore[no-untyped-def]
            in_flight.append(admission.bytes_in_flight)  # what admitted requests hold while this one runs
            return await real_run(function, *args)

        monkeypatch.setattr(admission, "run", watched_run)
        responses: list = []
        threads = [threading.Thread(target=lambda png=png: responses.append(_post(service, png))) for png in pngs]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    statuses = [r.status_code for r in responses]
    assert set(statuses) <= {200, 503} and 200 in statuses
    assert len(in_flight) == statuses.count(200) and max(in_flight) <= 2.5 * cost
    assert admission.bytes_in_flight == 0
    assert all(_code(r) == "overloaded" for r in responses if r.status_code == 503)


def test_predicting_leaves_no_onnxruntime_telemetry_files(
    tmp_path: Path, oracle_model_path: Path, panorama_png: bytes
) -> None:
    """A fresh interpreter with its own HOME and TMPDIR: loading and running a model writes neither
    onnxruntime's ``$TMPDIR/.ses`` nor ``~/.cache/Microsoft``. A bare ``import onnxruntime`` is the
    control: where it writes those files the check can fail; some machines' onnxruntime writes none
    (seen on CI), and there the test reports a skip after its own assertion has passed."""
    image = tmp_path / "pano.png"
    image.write_bytes(panorama_png)
    script = (
        "from seg2reg.service.runtime.predictor import LayoutPredictor\n"
        f"LayoutPredictor({str(oracle_model_path)!r}, intra_op_threads=1).predict({str(image)!r})\n"
    )
    written = {
        name: _files_written_by(code, tmp_path / name)
        for name, code in (("seg2reg", script), ("bare", "import onnxruntime\n"))
    }
    assert written["seg2reg"] == []
    if not written["bare"]:
        pytest.skip("onnxruntime on this machine writes no telemetry files even unguarded: the check cannot fail here")
    assert "tmp/.ses" in written["bare"] and any(p.startswith("home/.cache/Microsoft/") for p in written["bare"])


def _files_written_by(code: str, root: Path) -> list[str]:
    """Runs ``code`` in a fresh interpreter whose HOME and TMPDIR lie under ``root`` (telemetry opt-out
    unset) and returns the files it left there, relative to ``root``."""
    home, temp = root / "home", root / "tmp"
    home.mkdir(parents=True)
    temp.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "ORT_DISABLE_TELEMETRY"}
    env.update(HOME=str(home), TMPDIR=str(temp))
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=120)
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
