"""The rows of a batch job's Parquet table: one per input, a layout or an error.

Every field of the layout JSON (``seg2reg.service.outputs.document.LayoutResponse``, what ``seg2reg predict
--out`` writes) is a column of the same name; ``layout_json`` holds the whole document as written
(fields a later schema adds included). Beside them:

    input            the input's path or URI          input_id        its identity (location + row options)
    content_sha256   sha256 of the bytes read         size_bytes      their count
    source_stamp     "size:mtime" when it was read    options_key     sha256 of the options, model and writes
    options          the effective LayoutOptions, JSON
    status           "ok" or "error"                  error_code, error_message   (a failed input)
    confidence       the layout's confidence, when the document has one (else null)
    model_name, model_sha256   the network and the sha256 of its ONNX file
    files            the --write files of this input, relative to OUT
    worker           "host:pid" of the process that computed it (varies between runs, as timing_ms)

Rows are plain dicts until ``rows_table`` makes them an Arrow table with ``SCHEMA``.
"""

from __future__ import annotations

import dataclasses
import json
import numbers
from dataclasses import dataclass, field
from typing import Any, Optional

import pyarrow as pa

POINTS = pa.list_(pa.list_(pa.float64()))

LAYOUT_FIELDS: dict[str, pa.DataType] = {
    "schema_version": pa.string(),
    "units": pa.string(),
    "floor_polygon": POINTS,
    "layout_height": pa.float64(),
    "camera_height": pa.float64(),
    "area_m2": pa.float64(),
    "num_corners": pa.int32(),
    "wall_lengths_m": pa.list_(pa.float64()),
    "plan_source": pa.string(),
    "plane_agreement": pa.float64(),
    "confidence": pa.float64(),
    "wall_confidence": pa.list_(pa.float64()),
    "alignment": pa.struct(
        [
            ("pitch_deg", pa.float64()),
            ("roll_deg", pa.float64()),
            ("yaw_deg", pa.float64()),
            ("confidence", pa.float64()),
            ("applied", pa.bool_()),
        ]
    ),
    "primary_polygon": POINTS,
    "model": pa.struct(
        [("name", pa.string()), ("input_height", pa.int32()), ("input_width", pa.int32()), ("decoder", pa.string())]
    ),
    "timing_ms": pa.map_(pa.string(), pa.float64()),
    "warnings": pa.list_(pa.struct([("code", pa.string()), ("message", pa.string())])),
}
"""The layout document's fields (``LayoutResponse.model_fields``) and their column types."""

JOB_FIELDS: dict[str, pa.DataType] = {
    "input": pa.string(),
    "input_id": pa.string(),
    "content_sha256": pa.string(),
    "size_bytes": pa.int64(),
    "source_stamp": pa.string(),
    "options_key": pa.string(),
    "options": pa.string(),
    "status": pa.string(),
    "error_code": pa.string(),
    "error_message": pa.string(),
}

TAIL_FIELDS: dict[str, pa.DataType] = {
    "confidence": pa.float64(),
    "model_name": pa.string(),
    "model_sha256": pa.string(),
    "files": pa.list_(pa.string()),
    "worker": pa.string(),
    "layout_json": pa.string(),
}

SCHEMA = pa.schema([pa.field(name, kind) for name, kind in {**JOB_FIELDS, **LAYOUT_FIELDS, **TAIL_FIELDS}.items()])
"""The Arrow schema of every part file."""

VOLATILE_COLUMNS = ("timing_ms", "worker")
"""Columns that differ between two runs of the same job (``layout_json`` holds the timings too)."""

OK, ERROR = "ok", "error"


@dataclass(frozen=True)
class RowContext:
    """What every row of one input shares: its identity and the job's options and model."""

    input: str
    input_id: str
    options_key: str
    options: str
    """The job's ``LayoutOptions`` as sorted JSON (the ``options`` column)."""
    model_name: str
    model_sha256: str
    source: dict[str, Any] = field(default_factory=dict)
    """``content_sha256``, ``size_bytes``, ``source_stamp``: what was read, when it was."""


def _base(context: RowContext) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(SCHEMA.names)
    identity = dataclasses.asdict(context)
    source = identity.pop("source")
    row.update(identity, files=[])
    row.update({key: source.get(key) for key in ("content_sha256", "size_bytes", "source_stamp")})
    return row


def layout_row(context: RowContext, document: dict[str, Any], files: list[str], worker: str) -> dict[str, Any]:
    """The row of a layout: ``document`` is ``LayoutResponse.model_dump(mode="json")``."""
    row = _base(context)
    row.update({name: document.get(name) for name in LAYOUT_FIELDS})
    confidence = document.get("confidence")
    is_number = isinstance(confidence, numbers.Real) and not isinstance(confidence, bool)
    row.update(
        status=OK,
        confidence=float(confidence) if is_number else None,
        files=list(files),
        worker=worker,
        layout_json=json.dumps(document, ensure_ascii=False),
    )
    return row


def error_row(context: RowContext, code: str, message: str, worker: Optional[str] = None) -> dict[str, Any]:
    """The row of an input that has no layout: its error ``code`` and ``message``."""
    row = _base(context)
    row.update(status=ERROR, error_code=code, error_message=message, worker=worker)
    return row


def rows_table(rows: list[dict[str, Any]]) -> pa.Table:
    """``rows`` as an Arrow table with ``SCHEMA``."""
    return pa.Table.from_pylist(rows, schema=SCHEMA)
