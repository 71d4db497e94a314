"""The REST service through ``TestClient``: the happy path and every error path."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import anyio
import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.exceptions import HTTPException as StarletteHTTPException

from seg2reg.service.core import errors
from seg2reg.service.core.errors import OverloadedError, UnauthorizedError
from seg2reg.service.core.layout import density_to_layout
from seg2reg.service.core.options import DEFAULT_SIMPLIFY_M, LayoutOptions
from seg2reg.service.outputs.document import SCHEMA_VERSION, LayoutResponse
from seg2reg.service.rest.api import get_predictor, layout_options
from seg2reg.service.rest.app import create_app, http_status
from seg2reg.service.rest.middleware import BodyLimits
from seg2reg.service.rest.settings import MULTIPART_OVERHEAD_BYTES, ServiceSettings
from tests.bundled import BUNDLED_MODEL_NAME
from tests.service.oracle_model import encode_image, oracle_logits, write_oracle_model


def _client(**settings: object) -> TestClient:
    settings.setdefault("inference", "threads")  # the worker processes have tests of their own
    return TestClient(create_app(ServiceSettings(**settings)))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def client(oracle_model_path: Path) -> Iterator[TestClient]:
    with _client(model_path=oracle_model_path, intra_op_threads=1) as test_client:
        yield test_client


def _post(client: TestClient, image: bytes, **form: str):  # type: ignore[no-untyped-def]
    return client.post("/layout", files={"image": ("pano.png", image, "image/png")}, data=form)


def _assert_error(response, status: int, code: str, message: str = "") -> None:  # type: ignore[no-untyped-def]
    assert response.status_code == status, response.text
    body = response.json()
    assert set(body) == {"error"} and body["error"]["code"] == code
    assert message in body["error"]["message"]


def test_layout_of_an_upload(client: TestClient, panorama_png: bytes) -> None:
    response = _post(client, panorama_png)
    assert response.status_code == 200, response.text
    document = LayoutResponse.model_validate(response.json())
    # Camera 1.6 m high: the default tolerance in metres is also the canonical one.
    expected = density_to_layout(oracle_logits(), LayoutOptions(camera_height_m=1.6, simplify_m=DEFAULT_SIMPLIFY_M))
    np.testing.assert_allclose(document.floor_polygon, expected.floor_polygon, atol=5e-5)
    assert document.num_corners == len(expected.floor_polygon)
    assert document.area_m2 == pytest.approx(expected.area_m2, abs=1e-4)
    assert document.layout_height == pytest.approx(expected.layout_height, abs=1e-4)
    assert (document.schema_version, document.units, document.camera_height) == (SCHEMA_VERSION, "m", 1.6)
    assert document.model.model_dump() == {
        "name": "oracle-uint8_rgb_nhwc",
        "input_height": 256,
        "input_width": 512,
        "decoder": "seg2reg",
    }
    assert document.primary_polygon is None
    assert {"decode", "network", "secondary", "merge", "total"} <= set(document.timing_ms)


def test_form_fields_reach_the_predictor(client: TestClient, panorama_png: bytes) -> None:
    form = {"camera_height": "2.0", "secondary": "false", "include_primary": "true", "simplify": "0", "polygon": "raw"}
    response = _post(client, panorama_png, **form)
    assert response.status_code == 200, response.text
    document = LayoutResponse.model_validate(response.json())
    expected = density_to_layout(
        oracle_logits(), LayoutOptions(simplify_m=0.0, camera_height_m=2.0, secondary=False, polygon="raw")
    )
    np.testing.assert_allclose(document.floor_polygon, expected.floor_polygon, atol=5e-5)
    assert document.camera_height == 2.0 and document.num_corners == 256
    assert document.primary_polygon is not None and len(document.primary_polygon) == 256


def test_the_view_setting_reaches_the_predictor(oracle_model_path: Path, panorama_png: bytes) -> None:
    # Two views of the input-blind oracle: its map averaged with its own mirror.
    logits = oracle_logits()
    expected = density_to_layout(
        (logits + logits[:, ::-1]) / 2, LayoutOptions(simplify_m=0.0, camera_height_m=1.6, secondary=False)
    )
    with _client(model_path=oracle_model_path, intra_op_threads=1, test_time_views=2) as two_views:
        response = _post(two_views, panorama_png, secondary="false", simplify="0")
    assert response.status_code == 200, response.text
    np.testing.assert_allclose(response.json()["floor_polygon"], expected.floor_polygon, atol=5e-5)


def test_the_plan_source_field_and_setting_reach_the_predictor(oracle_model_path: Path, panorama_png: bytes) -> None:
    logits = oracle_logits()
    from_floor = density_to_layout(
        logits, LayoutOptions(simplify_m=0.0, camera_height_m=1.6, secondary=False, plan_source="floor")
    )
    from_ceiling = density_to_layout(logits, LayoutOptions(simplify_m=0.0, camera_height_m=1.6, secondary=False))
    assert from_ceiling.plan_source == "ceiling"
    assert from_floor.floor_polygon.shape != from_ceiling.floor_polygon.shape or not np.allclose(
        from_floor.floor_polygon, from_ceiling.floor_polygon, atol=1e-3
    )  # the two reads differ by pixels
    with _client(model_path=oracle_model_path, intra_op_threads=1, plan_source="floor") as floor_default:
        by_setting = _post(floor_default, panorama_png, secondary="false", simplify="0")
        by_field = _post(floor_default, panorama_png, secondary="false", simplify="0", plan_source="ceiling")
    for response, expected in ((by_setting, from_floor), (by_field, from_ceiling)):
        assert response.status_code == 200, response.text
        document = response.json()
        assert document["plan_source"] == expected.plan_source
        assert document["plane_agreement"] == pytest.approx(expected.plane_agreement, abs=1e-4)
        np.testing.assert_allclose(document["floor_polygon"], expected.floor_polygon, atol=5e-5)


def _tilted_room_png() -> bytes:
    """A synthetic room photographed 10° nose-up: the alignment levels it (the oracle ignores pixels)."""
    from seg2reg.data.synth import generate_sample
    from seg2reg.service.core.geometry.rectify import gravity_to_rotation, rectify_panorama

    up = np.radians(10.0)
    levelling = gravity_to_rotation([0.0, -np.sin(up), np.cos(up)])
    return encode_image(rectify_panorama(generate_sample(3, 256, 512).image, levelling.T))


def test_the_align_field_and_setting_reach_the_predictor(client: TestClient, oracle_model_path: Path) -> None:
    tilted = _tilted_room_png()
    by_default = _post_ok(client, tilted)
    assert by_default["alignment"]["applied"] is True
    assert by_default["alignment"]["pitch_deg"] == pytest.approx(10.0, abs=1.5)
    assert 0.3 <= by_default["alignment"]["confidence"] <= 1 and "align" in by_default["timing_ms"]
    with _client(model_path=oracle_model_path, intra_op_threads=1, align="off") as unaligned:
        by_setting = _post_ok(unaligned, tilted)
        by_field = _post_ok(unaligned, tilted, align="auto")
    assert by_setting["alignment"] is None and "align" not in by_setting["timing_ms"]
    assert by_field["alignment"]["applied"] is True
    # The oracle's map ignores the image: the floor plan is the same, levelled or not.
    np.testing.assert_allclose(by_field["floor_polygon"], by_setting["floor_polygon"])


def test_a_panorama_without_lines_is_answered_with_an_alignment_warning(
    client: TestClient, panorama_png: bytes
) -> None:
    document = _post_ok(client, panorama_png, align="on")
    assert document["alignment"]["applied"] is False and document["alignment"]["confidence"] < 0.3
    assert [w["code"] for w in document["warnings"]] == ["alignment_uncertain"]
    assert _post_ok(client, panorama_png, align="off")["warnings"] == []


def test_seg2reg_align_is_read_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SEG2REG_ALIGN", "off")
    assert ServiceSettings().align == "off"
    monkeypatch.setenv("SEG2REG_ALIGN", "sometimes")
    with pytest.raises(ValueError, match="align"):
        ServiceSettings()
    monkeypatch.delenv("SEG2REG_ALIGN")
    assert ServiceSettings().align == "auto"


def _post_ok(client: TestClient, image: bytes, **form: str) -> dict:
    response = _post(client, image, **form)
    assert response.status_code == 200, response.text
    return response.json()


def test_healthz_reports_the_model(client: TestClient) -> None:
    response = client.get("/healthz")
    assert response.status_code == 200
    assert response.json() == {
        "status": "ok",
        "model": {"name": "oracle-uint8_rgb_nhwc", "input_height": 256, "input_width": 512, "decoder": "seg2reg"},
        "message": None,
    }


@pytest.mark.parametrize(
    ("form", "code", "message"),
    [
        ({"camera_height": "0"}, "invalid_request", "camera_height: Input should be greater than or equal to 0.2"),
        ({"camera_height": "-1.5"}, "invalid_request", "camera_height"),
        ({"camera_height": "1e9"}, "invalid_request", "camera_height: Input should be less than or equal to 10"),
        ({"camera_height": "tall"}, "invalid_request", "camera_height: Input should be a valid number"),
        ({"camera_height": "nan"}, "invalid_request", "camera_height"),
        ({"secondary": "maybe"}, "invalid_request", "secondary: Input should be a valid boolean"),
        ({"simplify": "-0.1"}, "invalid_request", "simplify: Input should be greater than or equal to 0"),
        ({"simplify": "1e9"}, "invalid_request", "simplify: Input should be less than or equal to 1"),
        ({"plan_source": "wall"}, "invalid_request", "plan_source: Input should be 'ceiling' or 'floor'"),
        ({"align": "yes"}, "invalid_request", "align: Input should be 'auto', 'on' or 'off'"),
    ],
)
def test_bad_form_fields_are_422(client: TestClient, panorama_png: bytes, form: dict, code: str, message: str) -> None:
    _assert_error(_post(client, panorama_png, **form), 422, code, message)


def test_missing_image_is_422(client: TestClient) -> None:
    response = client.post("/layout", data={"camera_height": "1.6"})
    _assert_error(response, 422, "invalid_request", "image: Field required")


def test_a_non_image_is_422(client: TestClient) -> None:
    _assert_error(_post(client, b"definitely not a picture"), 422, "invalid_image", "unsupported image format")


def test_a_non_panorama_is_422(client: TestClient) -> None:
    _assert_error(_post(client, encode_image(np.zeros((64, 64, 3), np.uint8))), 422, "invalid_image", "not a 2:1")


def test_too_many_pixels_is_413(oracle_model_path: Path, panorama_png: bytes) -> None:
    with _client(model_path=oracle_model_path, max_pixels=1000) as small:
        _assert_error(_post(small, panorama_png), 413, "payload_too_large", "pixels exceeds the limit of 1000")


def test_an_upload_over_the_byte_limit_is_413(oracle_model_path: Path, panorama_png: bytes) -> None:
    with _client(model_path=oracle_model_path, max_upload_bytes=len(panorama_png) - 1) as small:
        _assert_error(_post(small, panorama_png), 413, "payload_too_large", f"limit of {len(panorama_png) - 1}")


def test_a_large_body_is_413_from_its_content_length(oracle_model_path: Path) -> None:
    with _client(model_path=oracle_model_path, max_upload_bytes=1000) as small:
        body = bytes(2000 + MULTIPART_OVERHEAD_BYTES)
        limit = 1000 + MULTIPART_OVERHEAD_BYTES
        allowance = f"limit of {limit} bytes (an image of at most 1000 bytes, {MULTIPART_OVERHEAD_BYTES} for the form)"
        _assert_error(_post(small, body), 413, "payload_too_large", allowance)


def test_a_streamed_body_is_refused_once_it_crosses_the_limit() -> None:
    # TestClient sends a body in one message, so drive the middleware with a chunked one.
    chunks = [{"type": "http.request", "body": bytes(1000), "more_body": True} for _ in range(10)]
    consumed: list[dict] = []

    async def receive() -> dict:
        consumed.append(chunks[len(consumed)])
        return consumed[-1]

    async def read_everything(scope: dict, receive, send) -> None:  # type: ignore[no-untyped-def]
        while (await receive())["more_body"]:
            pass

    async def send(message: dict) -> None:
        raise AssertionError("nothing may be sent")

    middleware = BodyLimits(read_everything, max_body_bytes=2500, timeout_s=10.0)
    scope = {"type": "http", "method": "POST", "path": "/layout", "headers": []}
    with pytest.raises(StarletteHTTPException) as refused:
        anyio.run(middleware, scope, receive, send)
    assert refused.value.status_code == 413
    assert len(consumed) == 3  # refused at the chunk that crosses 2500 bytes


@pytest.mark.parametrize("model_path", ["absent.onnx", "garbage.onnx"])
def test_without_a_usable_model_the_service_answers_503(tmp_path: Path, panorama_png: bytes, model_path: str) -> None:
    (tmp_path / "garbage.onnx").write_bytes(b"garbage")
    with _client(model_path=tmp_path / model_path) as no_model:
        alive = no_model.get("/healthz")
        assert alive.status_code == 200 and alive.json()["status"] == "model_not_ready"
        ready = no_model.get("/readyz")
        assert ready.status_code == 503
        assert ready.json()["status"] == "model_not_ready" and ready.json()["model"] is None
        assert "could not be loaded" in ready.json()["message"]
        assert str(tmp_path) not in ready.text and model_path not in ready.text  # no paths leave the server
        _assert_error(_post(no_model, panorama_png), 503, "model_not_ready", "no model is ready")


def test_without_a_configured_model_the_bundled_one_serves() -> None:
    with _client(model_path=None) as bundled:
        health = bundled.get("/healthz")
    assert health.status_code == 200, health.text
    assert health.json()["model"]["name"] == BUNDLED_MODEL_NAME


def test_a_density_without_a_room_is_422(tmp_path: Path, panorama_png: bytes) -> None:
    path = write_oracle_model(tmp_path / "outside.onnx", np.full((128, 256), 12.0, np.float32))
    with _client(model_path=path) as outside:
        _assert_error(_post(outside, panorama_png), 422, "no_valid_layout")


def test_unknown_routes_and_methods_use_the_error_schema(client: TestClient) -> None:
    _assert_error(client.get("/nowhere"), 404, "not_found", "Not Found")
    response = client.get("/layout")
    _assert_error(response, 405, "method_not_allowed", "Method Not Allowed")
    assert response.headers["allow"] == "POST"


class _ExplodingPredictor:
    """Stands in for the predictor through the dependency the route declares."""

    metadata = None

    def predict(self, data: bytes, options: LayoutOptions) -> None:
        raise RuntimeError("boom")


def test_unexpected_failures_are_500_in_the_error_schema(oracle_model_path: Path, panorama_png: bytes) -> None:
    app = create_app(ServiceSettings(model_path=oracle_model_path, inference="threads"))
    app.dependency_overrides[get_predictor] = _ExplodingPredictor
    with TestClient(app, raise_server_exceptions=False) as failing:
        _assert_error(_post(failing, panorama_png), 500, "internal_error", "internal server error")


def test_the_options_dependency_is_what_the_predictor_receives(oracle_model_path: Path, panorama_png: bytes) -> None:
    app = create_app(ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads"))
    app.dependency_overrides[layout_options] = lambda: LayoutOptions(
        camera_height_m=3.2, simplify_m=0.0, secondary=False
    )
    with TestClient(app) as overridden:
        document = _post(overridden, panorama_png, camera_height="1.0").json()
    expected = density_to_layout(oracle_logits(), LayoutOptions(camera_height_m=3.2, simplify_m=0.0, secondary=False))
    assert document["camera_height"] == 3.2
    np.testing.assert_allclose(document["floor_polygon"], expected.floor_polygon, atol=5e-5)


@pytest.mark.parametrize(
    ("error", "status"),
    [
        (errors.InvalidParameterError("x"), 422),
        (errors.ImageTooLargeError("x"), 413),
        (errors.ModelNotReadyError("x"), 503),
        (OverloadedError("x", 1), 503),
        (UnauthorizedError("x"), 401),
        (errors.InvalidModelError("x"), 500),
        (errors.Seg2RegError("x"), 500),
        (type("BadThumbnail", (errors.InvalidImageError,), {}, code="bad_thumbnail")("x"), 422),
    ],
)
def test_error_classes_map_to_statuses_through_their_hierarchy(error: errors.Seg2RegError, status: int) -> None:
    assert http_status(error) == status


def test_the_openapi_schema_documents_the_errors(client: TestClient) -> None:
    layout = client.get("/openapi.json").json()["paths"]["/layout"]["post"]
    assert {"200", "413", "422", "503"} <= set(layout["responses"])


def test_before_start_up_the_service_is_not_ready(panorama_png: bytes) -> None:
    not_started = TestClient(create_app(ServiceSettings()))  # no `with`: the lifespan never runs
    _assert_error(_post(not_started, panorama_png), 503, "model_not_ready", "no model is ready")
    assert not_started.get("/readyz").json()["message"] == "the service has not started"


def test_the_openapi_schema_offers_the_align_field(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    reference = spec["paths"]["/layout"]["post"]["requestBody"]["content"]["multipart/form-data"]["schema"]["$ref"]
    field = spec["components"]["schemas"][reference.rsplit("/", 1)[-1]]["properties"]["align"]
    assert field["enum"] == ["auto", "on", "off"] and "SEG2REG_ALIGN" in field["description"]
    assert "alignment" in spec["components"]["schemas"]["LayoutResponse"]["properties"]
