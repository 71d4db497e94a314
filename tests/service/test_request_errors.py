"""Issue 35, item 4: an empty form field is a 422 naming it, a text ``image`` and an over-long filename
get our own code and message, and no library's wording reaches a client."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from seg2reg.service.rest.request_errors import MAX_FORM_PARTS, MAX_TEXT_FIELD_BYTES, MULTIPART_MESSAGE

LIBRARY_WORDING = ("UploadFile", "<class", "Invalid multipart data", "Value error", "Maximum header size", "pydantic")


def _error(response) -> tuple[int, str, str]:  # type: ignore[no-untyped-def]
    body = response.json()
    assert set(body) == {"error"}, body
    message = body["error"]["message"]
    assert not any(words in message for words in LIBRARY_WORDING), message
    return response.status_code, body["error"]["code"], message


@pytest.mark.parametrize("field", ["camera_height", "simplify", "secondary", "polygon", "align", "format"])
def test_an_empty_form_field_is_a_422_naming_it(client: TestClient, panorama_png: bytes, field: str) -> None:
    response = client.post("/layout", files={"image": ("pano.png", panorama_png, "image/png")}, data={field: ""})
    status, code, message = _error(response)
    assert (status, code) == (422, "invalid_parameter")
    assert message.startswith(f"empty form fields: {field};")


def test_a_whitespace_field_is_empty_too_and_a_filled_one_still_works(client: TestClient, panorama_png: bytes) -> None:
    files = {"image": ("pano.png", panorama_png, "image/png")}
    status, code, message = _error(client.post("/layout", files=files, data={"camera_height": "  "}))
    assert (status, code) == (422, "invalid_parameter") and "camera_height" in message
    filled = client.post("/layout", files=files, data={"camera_height": "1.5"})
    assert filled.status_code == 200 and filled.json()["camera_height"] == 1.5


@pytest.mark.parametrize(
    "path", ["/layout?camera_height=2.0", "/layout?camera_height=nan&x=1", "/layout/export?format=plan"]
)
def test_options_in_the_query_string_are_a_422_not_ignored(client: TestClient, panorama_png: bytes, path: str) -> None:
    response = client.post(path, files={"image": ("pano.png", panorama_png, "image/png")})
    status, code, message = _error(response)
    assert (status, code) == (422, "invalid_parameter")
    assert message.startswith("options go in form fields, not the query string (got ")
    assert path.split("?")[1].split("=")[0] in message


@pytest.mark.parametrize("content_type", ["image/jpeg", "application/json", None])
def test_a_body_that_is_no_form_is_told_how_to_upload(
    client: TestClient, panorama_png: bytes, content_type: object
) -> None:
    headers = {} if content_type is None else {"Content-Type": content_type}
    status, code, message = _error(client.post("/layout", content=panorama_png, headers=headers))
    assert (status, code) == (422, "invalid_parameter")
    assert message.startswith("POST /layout takes a multipart/form-data upload (curl -F image=@pano.jpg)")
    assert message.endswith(f"Content-Type is {content_type or 'missing'}")


def test_an_image_sent_as_text_gets_our_code_and_message(client: TestClient) -> None:
    status, code, message = _error(client.post("/layout", data={"image": "notafile"}))
    assert (status, code) == (422, "invalid_parameter")
    assert "must be files were sent as text: image" in message


def test_a_5000_character_filename_gets_a_documented_code(client: TestClient, panorama_png: bytes) -> None:
    response = client.post("/layout", files={"image": ("a" * 5000 + ".png", panorama_png, "image/png")})
    assert _error(response) == (400, "invalid_multipart", MULTIPART_MESSAGE)
    fine = client.post("/layout", files={"image": ("a" * 200 + ".png", panorama_png, "image/png")})
    assert fine.status_code == 200


@pytest.mark.parametrize("what", ["parts", "text"])
def test_a_form_over_the_parsers_limits_is_told_the_limit(client: TestClient, panorama_png: bytes, what: str) -> None:
    files = {"image": ("pano.png", panorama_png, "image/png")}
    if what == "parts":
        data = {f"f{index}": "1" for index in range(MAX_FORM_PARTS + 1)}
    else:
        data = {"camera_height": "1" * (MAX_TEXT_FIELD_BYTES + 1)}
    status, code, message = _error(client.post("/layout", files=files, data=data))
    assert (status, code, message) == (400, "invalid_multipart", MULTIPART_MESSAGE)
    assert f"at most {MAX_FORM_PARTS} parts, each text field at most {MAX_TEXT_FIELD_BYTES} bytes" in message


def test_a_body_cut_before_its_closing_boundary_is_invalid_multipart(client: TestClient) -> None:
    body = b'--xyz\r\nContent-Disposition: form-data; name="image"; filename="p.png"\r\n\r\nabc'
    response = client.post("/layout", content=body, headers={"Content-Type": "multipart/form-data; boundary=xyz"})
    status, code, _ = _error(response)
    assert (status, code) in {(400, "invalid_multipart"), (422, "invalid_request")}


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"camera_height": "tall"}, "camera_height: Input should be a valid number"),
        ({"camera_height": "0"}, "camera_height: Input should be greater than or equal to 0.2"),
        ({"secondary": "maybe"}, "secondary: Input should be a valid boolean (true/false, 1/0, yes/no, on/off)"),
        ({"plan_source": "wall"}, "plan_source: Input should be 'ceiling' or 'floor'"),
    ],
)
def test_validation_messages_are_our_templates(
    client: TestClient, panorama_png: bytes, data: dict[str, str], expected: str
) -> None:
    response = client.post("/layout", files={"image": ("pano.png", panorama_png, "image/png")}, data=data)
    status, code, message = _error(response)
    assert (status, code, message) == (422, "invalid_request", expected)


def test_unknown_route_and_wrong_method_say_what_was_asked(client: TestClient) -> None:
    assert _error(client.get("/nowhere")) == (404, "not_found", "Not Found: nothing is served at /nowhere")
    assert _error(client.put("/layout")) == (405, "method_not_allowed", "Method Not Allowed: /layout does not take PUT")
    long = "/" + "x" * 20_000
    status, code, message = _error(client.get(long))
    assert (status, code) == (404, "not_found") and len(message) < 300
    assert message == f"Not Found: nothing is served at {long[:200]}… (20001 characters)"


def test_load_balancers_may_probe_with_head(client: TestClient) -> None:
    for path in ("/healthz", "/readyz"):
        head, get = client.head(path), client.get(path)
        assert (head.status_code, head.content) == (get.status_code, b"")
