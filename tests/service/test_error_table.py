"""Issue 35, item 4: the README's error table is complete: every code the REST service can answer
with, each with the HTTP status it comes with, and no code it never sends."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from seg2reg.service.core import errors
from seg2reg.service.outputs import edits
from seg2reg.service.rest.app import HTTP_STATUS
from seg2reg.service.rest.request_errors import http_error

ROOT = Path(__file__).resolve().parents[2]
SERVICE_MODULES = ("app.py", "middleware.py", "connections.py", "edit_routes.py", "api.py")


def _table() -> dict[str, set[str]]:
    """code → the statuses the README's ``| status | code | when |`` table gives it."""
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index("| status | code | when |")
    table: dict[str, set[str]] = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        status_cell, code_cell = (cell.strip() for cell in line.strip("|").split("|")[:2])
        statuses = [s.strip() for s in status_cell.split("/")]
        codes = [c.strip().strip("`") for c in code_cell.split("/")]
        for index, code in enumerate(codes):
            table.setdefault(code, set()).update(statuses if len(statuses) != len(codes) else [statuses[index]])
    return table


def _status(cls: type[errors.Seg2RegError]) -> int:
    return next((HTTP_STATUS[c] for c in cls.__mro__ if c in HTTP_STATUS), 500)


def _subclasses(cls: type) -> list[type]:
    return [sub for direct in cls.__subclasses__() for sub in (direct, *_subclasses(direct))]


def _covers(listed: set[str], status: int) -> bool:
    return str(status) in listed or (f"{str(status)[0]}xx" in listed)


def test_every_error_class_of_the_service_is_in_the_table_with_its_status() -> None:
    table = _table()
    modules = {errors.__name__, edits.__name__}
    classes = [cls for cls in _subclasses(errors.Seg2RegError) if cls.__module__ in modules]
    assert len(classes) >= 14
    for cls in classes:
        assert cls.code in table, f"{cls.__name__}: {cls.code} is not in the README's error table"
        assert _covers(table[cls.code], _status(cls)), (cls.code, table[cls.code], _status(cls))


def test_every_code_the_framework_handlers_answer_is_in_the_table() -> None:
    table = _table()
    found: dict[str, set[int]] = {}
    for name in SERVICE_MODULES:
        source = (ROOT / "service" / "rest" / name).read_text()
        for match in re.finditer(r"_error\(\s*(\d+),\s*\"([a-z_]+)\"", source):
            found.setdefault(match.group(2), set()).add(int(match.group(1)))
        for match in re.finditer(r'_response\(\s*"(\d{3})[^"]*",\s*"([a-z_]+)"', source):
            found.setdefault(match.group(2), set()).add(int(match.group(1)))
    for status, detail in ((400, "x"), (404, "Not Found"), (405, "Method Not Allowed"), (408, "slow"), (418, "x")):
        found.setdefault(http_error(status, detail, "GET", "/")[0], set()).add(status)
    assert {"invalid_request", "internal_error", "invalid_multipart", "overloaded", "http_error"} <= set(found)
    for code, statuses in found.items():
        assert code in table, f"{code} is not in the README's error table"
        assert all(_covers(table[code], status) for status in statuses), (code, table[code], statuses)


def test_the_table_lists_no_code_the_service_never_sends() -> None:
    sent = {cls.code for cls in _subclasses(errors.Seg2RegError)}
    modules = (*SERVICE_MODULES, "request_errors.py")
    sources = "".join((ROOT / "service" / "rest" / name).read_text() for name in modules)
    for code in _table():
        assert code in sent or f'"{code}"' in sources, f"the README lists {code}, which nothing sends"


def test_an_error_class_cannot_be_declared_without_its_code() -> None:
    with pytest.raises(TypeError, match="code"):

        class NoCode(errors.InvalidParameterError):
            pass

    class WithCode(errors.InvalidParameterError, code="with_code"):
        pass

    assert (WithCode.code, WithCode("m").message, errors.InvalidParameterError.code) == (
        "with_code",
        "m",
        "invalid_parameter",
    )
