"""What a malformed request is told, in seg2reg's words: no library's message reaches a client.

* ``check_form_values(form)``: an empty form field (``camera_height=``) is 422 ``invalid_parameter``
  naming it, instead of silently meaning "the default"; an ``image`` that is a plain string, not
  a file part, is 422 ``invalid_parameter`` too.
* ``validation_message(errors)``: the message of a 422 ``invalid_request`` from the request
  validation's errors, each worded by a template of ours from its type and limits; a type without
  a template says only that the field's value is not valid.
* ``http_error(status, detail, method, path)``: the code and message of an HTTP error that the
  framework raised (404, 405, a multipart body its parser refused, 400 ``invalid_multipart``);
  a detail seg2reg itself wrote (a 404, 408 or 413 whose detail is not the status's bare phrase)
  is passed on as it is.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable, Mapping
from http import HTTPStatus
from typing import Any

from python_multipart.multipart import DEFAULT_MAX_HEADER_SIZE
from starlette.datastructures import FormData, UploadFile
from starlette.requests import Request

from seg2reg.service.core.errors import InvalidParameterError

FILE_FIELDS = frozenset({"image"})
"""The form fields that must be file parts."""

_FORM_LIMITS = inspect.signature(Request.form).parameters
MAX_FORM_PARTS = int(_FORM_LIMITS["max_fields"].default)
"""Parts a form may have: Starlette's ``Request.form`` default, which ``POST /layout`` parses with."""
MAX_TEXT_FIELD_BYTES = int(_FORM_LIMITS["max_part_size"].default)
"""Bytes a text form field may hold (Starlette's default, as ``MAX_FORM_PARTS``)."""

MULTIPART_MESSAGE = (
    "the request body is not a well-formed multipart/form-data upload: every part needs a name, "
    f"each part header line (the filename included) at most {DEFAULT_MAX_HEADER_SIZE} bytes, "
    f"at most {MAX_FORM_PARTS} parts, each text field at most {MAX_TEXT_FIELD_BYTES} bytes, "
    "and the body must end with its closing boundary"
)

_TEMPLATES: dict[str, str] = {
    "missing": "Field required",
    "greater_than_equal": "Input should be greater than or equal to {ge}",
    "greater_than": "Input should be greater than {gt}",
    "less_than_equal": "Input should be less than or equal to {le}",
    "less_than": "Input should be less than {lt}",
    "float_parsing": "Input should be a valid number",
    "float_type": "Input should be a valid number",
    "finite_number": "Input should be a finite number",
    "int_parsing": "Input should be a whole number",
    "bool_parsing": "Input should be a valid boolean (true/false, 1/0, yes/no, on/off)",
    "enum": "Input should be {expected}",
    "literal_error": "Input should be {expected}",
    "string_too_long": "Input should have at most {max_length} characters",
    "json_invalid": "the body is not valid JSON",
}


def check_form_values(form: FormData) -> None:
    """``InvalidParameterError`` (422) for empty fields and for a file field sent as text."""
    empty = sorted({key for key, value in form.multi_items() if isinstance(value, str) and value.strip() == ""})
    if empty:
        raise InvalidParameterError(
            f"empty form fields: {', '.join(empty)}; give each a value or leave it out for its default"
        )
    not_files = sorted(key for key in FILE_FIELDS if key in form and not isinstance(form[key], UploadFile))
    if not_files:
        raise InvalidParameterError(
            f"form fields that must be files were sent as text: {', '.join(not_files)}; "
            "upload the image as a file part (curl -F image=@pano.jpg)"
        )


def validation_message(errors: Iterable[Mapping[str, Any]]) -> str:
    """``"field: problem; …"`` in seg2reg's words for the request validation's ``errors``."""
    return "; ".join(f"{_field(error)}: {_problem(error)}" for error in errors)


def _field(error: Mapping[str, Any]) -> str:
    return ".".join(str(part) for part in tuple(error.get("loc", ()))[1:]) or "request"


def _problem(error: Mapping[str, Any]) -> str:
    template = _TEMPLATES.get(str(error.get("type", "")))
    if template is None:
        return "the value is not valid"
    context = {key: str(value) for key, value in dict(error.get("ctx") or {}).items()}
    try:
        return template.format(**context)
    except (KeyError, IndexError):
        return "the value is not valid"


MAX_ECHOED_PATH = 200
"""Characters of a request's path a 404 or 405 message repeats (a 20 KB path is not sent back)."""


def http_error(status: int, detail: object, method: str, path: str) -> tuple[str, str]:
    """(code, message) of an HTTP error; ours (``detail`` not the status's bare phrase) kept."""
    if len(path) > MAX_ECHOED_PATH:
        path = f"{path[:MAX_ECHOED_PATH]}… ({len(path)} characters)"
    if status == 400:
        return "invalid_multipart", MULTIPART_MESSAGE
    phrase = HTTPStatus(status).phrase if status in HTTPStatus._value2member_map_ else "Error"
    if status == 404 and detail == phrase:
        return "not_found", f"{phrase}: nothing is served at {path}"
    if status == 405 and detail == phrase:
        return "method_not_allowed", f"{phrase}: {path} does not take {method}"
    code = {404: "not_found", 405: "method_not_allowed", 408: "request_timeout", 413: "payload_too_large"}
    if status in code and isinstance(detail, str) and detail != phrase:
        return code[status], detail
    return "http_error", f"{phrase} ({status})"
