"""Schemathesis over the service's OpenAPI schema: every generated request, valid or not, gets an
answer the schema documents (status, content type, body), and never a 5xx."""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import pytest

schemathesis = pytest.importorskip("schemathesis", reason="schemathesis is in the test extra")
from fastapi import FastAPI  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402

from seg2reg.service.rest.app import create_app  # noqa: E402
from seg2reg.service.rest.settings import ServiceSettings  # noqa: E402


@pytest.fixture(scope="module")
def served_app(oracle_model_path: Path) -> Iterator[FastAPI]:
    app = create_app(ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads"))
    with TestClient(app):  # runs the lifespan: model loaded and warmed up
        yield app


SEMANTIC_CHECKS = [schemathesis.checks.positive_data_acceptance]
"""Left out for ``POST /layout``: a schema can say "binary", not "a decodable 2:1 panorama of at
least 64×128 that shows a room", so a schema-valid upload may rightly be a 422. Every other check
(no 5xx, documented status, content type, headers and body, negative data rejected) stays."""

MAX_EXAMPLES = 30
"""Examples per operation (positive and negative), bounded to keep the suite quick."""


def _fuzz(operation, excluded) -> None:  # type: ignore[no-untyped-def]
    @given(case=operation.as_strategy())
    @settings(
        max_examples=MAX_EXAMPLES,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    def answer_is_documented(case) -> None:  # type: ignore[no-untyped-def]
        case.call_and_validate(excluded_checks=excluded)

    answer_is_documented()


def test_every_generated_request_gets_a_documented_answer(served_app: FastAPI) -> None:
    schema = schemathesis.openapi.from_asgi("/openapi.json", served_app)
    operations = [result.ok() for result in schema.get_all_operations()]
    assert {op.path for op in operations} == {"/layout", "/layout/export", "/healthz", "/readyz"}
    for operation in operations:
        # an upload's bytes and an edit's layout text have content rules no multipart schema states
        _fuzz(operation, SEMANTIC_CHECKS if operation.path in ("/layout", "/layout/export") else None)
