"""What a batch job reads: a folder (recursive), a glob, a manifest, or one image; local or fsspec URIs.

``discover_inputs(spec)`` turns the job's INPUT into ``BatchInput``s, in a stable order (sorted
paths; a manifest's own row order), each input once. A manifest is a ``.csv``, ``.jsonl`` or
``.parquet`` file with a ``path`` (or ``uri``) column and, optionally, ``camera_height`` (metres)
and ``options`` (a JSON object, or a mapping, of ``LayoutOptions`` field names), per row. Relative
paths in a manifest are relative to the manifest's folder. A path holding ``://`` is an fsspec URI
(``s3://``, ``gs://``, ``file://``; fsspec and the filesystem's own package must be installed).

An input is identified by its location and per-row options (``BatchInput.input_id``); whether its
result is still current is judged by its content hash (``content_sha256``) and the job's options.
"""

from __future__ import annotations

import csv
import functools
import glob
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Optional

from seg2reg.service.core.errors import InvalidParameterError, MissingDependencyError
from seg2reg.service.core.json_text import parse_json
from seg2reg.service.outputs import is_written_picture
from seg2reg.service.runtime.image_formats import IMAGE_SUFFIXES

MANIFEST_SUFFIXES = (".csv", ".jsonl", ".parquet")
PATH_COLUMNS = ("path", "uri")
CAMERA_HEIGHT_COLUMN = "camera_height"
OPTIONS_COLUMN = "options"
FSSPEC_HINT = "pip install 'seg2reg[batch]'"
_GLOB_CHARS = frozenset("*?[")


@dataclass(frozen=True)
class BatchInput:
    """One input of a job.

    Attributes:
        uri: an absolute local path, or an fsspec URI.
        overrides: the manifest row's ``LayoutOptions`` changes, sorted by field name (empty: none).
        name: the relative name its ``--write`` files take (``<name>.json``...), without suffix.
    """

    uri: str
    overrides: tuple[tuple[str, Any], ...] = ()
    name: str = ""

    @functools.cached_property
    def input_id(self) -> str:
        """Stable identity: sha256 of the location and the per-row options (hex, 32 characters;
        worked out once per input)."""
        key = json.dumps([self.uri, [list(pair) for pair in self.overrides]], sort_keys=True)
        return hashlib.sha256(key.encode("utf-8")).hexdigest()[:32]


def is_uri(location: str) -> bool:
    """An fsspec URI (``scheme://...``) rather than a local path."""
    return "://" in location


def _filesystem(uri: str) -> tuple[Any, str]:
    try:
        import fsspec
    except ModuleNotFoundError as exc:
        raise MissingDependencyError(f"reading {uri} needs fsspec: {FSSPEC_HINT}") from exc
    try:
        return fsspec.core.url_to_fs(uri)
    except (ImportError, ValueError) as exc:
        raise MissingDependencyError(f"no fsspec filesystem for {uri}: {exc}") from exc


def read_source(uri: str, max_bytes: int) -> bytes:
    """The bytes of one input (a local path or an fsspec URI), refusing more than ``max_bytes``.

    Raises:
        OSError: missing or unreadable.
        MissingDependencyError: a URI whose filesystem is not installed.
    """
    if not is_uri(uri):
        with open(uri, "rb") as stream:
            return stream.read(max_bytes + 1)
    fs, path = _filesystem(uri)
    with fs.open(path, "rb") as stream:
        return stream.read(max_bytes + 1)


def source_stamp(uri: str) -> Optional[str]:
    """``size:mtime`` of an input, cheap (a stat), or None when it cannot be read."""
    try:
        if not is_uri(uri):
            found = os.stat(uri)
            return f"{found.st_size}:{found.st_mtime_ns}"
        fs, path = _filesystem(uri)
        info = fs.info(path)
    except OSError:
        return None
    changed = info.get("mtime") or info.get("LastModified") or info.get("ETag") or info.get("etag") or ""
    return f"{info.get('size')}:{changed}"


def content_sha256(data: bytes) -> str:
    """sha256 hex digest of an input's bytes."""
    return hashlib.sha256(data).hexdigest()


def discover_inputs(spec: str, exclude: Optional[Path] = None) -> list[BatchInput]:
    """The inputs of ``spec``: a folder, a glob, a manifest or one image (see the module docstring).

    A folder's or a glob's files inside the folder ``exclude`` (the job's OUT, whose ``--write``
    pictures are images too) are not inputs.

    Raises:
        InvalidParameterError: nothing found, a malformed manifest, or a missing path.
        MissingDependencyError: a URI or Parquet manifest without its package.
    """
    if is_uri(spec):
        return _named(_uri_inputs(spec), root=None)
    path = Path(spec).expanduser()
    outside = _outside(exclude)
    if path.is_dir():
        found = sorted(
            filter(outside, (str(p.resolve()) for p in path.rglob("*") if p.is_file() and _is_image(p.name)))
        )
        if not found:
            raise InvalidParameterError(f"{spec}: no {'/'.join(IMAGE_SUFFIXES)} images in this folder or below")
        return _named([BatchInput(uri) for uri in found], root=str(path.resolve()))
    if path.is_file() and path.suffix.lower() in MANIFEST_SUFFIXES:
        return _named(read_manifest(path), root=str(path.resolve().parent))
    if path.is_file():
        return _named([BatchInput(str(path.resolve()))], root=str(path.resolve().parent))
    if _GLOB_CHARS & set(spec):
        matches = {str(Path(p).resolve()) for p in glob.glob(str(path), recursive=True) if Path(p).is_file()}
        found = sorted(filter(outside, matches))
        if not found:
            raise InvalidParameterError(f"{spec}: the glob matches no file")
        return _named([BatchInput(uri) for uri in found], root=None)
    raise InvalidParameterError(f"{spec}: no such file, folder or glob")


def _outside(folder: Optional[Path]) -> Callable[[str], bool]:
    """Whether a resolved path lies outside ``folder`` (always, for None)."""
    if folder is None:
        return lambda _: True
    inside = str(folder.expanduser().resolve()).rstrip(os.sep) + os.sep
    return lambda resolved: not resolved.startswith(inside)


def _is_image(name: str) -> bool:
    """An image file name, but not one of the pictures seg2reg draws (``is_written_picture``)."""
    return name.lower().endswith(IMAGE_SUFFIXES) and not is_written_picture(name)


def _uri_inputs(spec: str) -> list[BatchInput]:
    fs, path = _filesystem(spec)
    protocol = fs.protocol[0] if isinstance(fs.protocol, (tuple, list)) else fs.protocol
    if _GLOB_CHARS & set(path):
        found = [p for p in fs.glob(path) if fs.isfile(p)]
    elif fs.isdir(path):
        found = [p for p in fs.find(path) if _is_image(p)]
    else:
        found = [path] if fs.exists(path) else []
    if not found:
        raise InvalidParameterError(f"{spec}: no images found there")
    return [BatchInput(f"{protocol}://{p.lstrip('/') if protocol != 'file' else p}") for p in sorted(found)]


def read_manifest(path: Path) -> list[BatchInput]:
    """The rows of a CSV, JSONL or Parquet manifest as inputs (duplicates of a row dropped).

    Raises:
        InvalidParameterError: no path column, an empty path, or a malformed ``options``.
    """
    rows = _manifest_rows(path)
    if not rows:
        raise InvalidParameterError(f"{path}: the manifest has no rows")
    column = next((name for name in PATH_COLUMNS if name in rows[0]), None)
    if column is None:
        raise InvalidParameterError(f"{path}: a manifest needs a 'path' or 'uri' column, has {sorted(rows[0])}")
    return _unique([_manifest_input(row, column, path, number) for number, row in enumerate(rows, 1)])


def _manifest_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a manifest; text manifests are UTF-8, with or without a byte-order mark (Excel's)."""
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            with open(path, newline="", encoding="utf-8-sig") as stream:
                return list(csv.DictReader(stream))
        if suffix == ".jsonl":
            return [_json_row(line, path, number) for number, line in enumerate(_lines(path), 1) if line.strip()]
    except UnicodeDecodeError as exc:
        raise InvalidParameterError(f"{path}: the manifest is not UTF-8 text ({exc.reason})") from exc
    except csv.Error as exc:
        raise InvalidParameterError(f"{path}: not a readable CSV manifest: {exc}") from exc
    return _parquet_rows(path)


def _lines(path: Path) -> Iterable[str]:
    with open(path, encoding="utf-8-sig") as stream:
        yield from stream


def _unique(inputs: list[BatchInput]) -> list[BatchInput]:
    """``inputs`` without repeats, in order; by ``input_id``, which a row's list-valued option cannot break
    (such a row is an error row of the plan, not a crash here)."""
    return list({item.input_id: item for item in inputs}.values())


def _json_row(line: str, path: Path, number: int) -> dict[str, Any]:
    try:
        row = parse_json(line)
    except json.JSONDecodeError as exc:
        raise InvalidParameterError(f"{path}: line {number} is not JSON: {exc.msg}") from exc
    if not isinstance(row, dict):
        raise InvalidParameterError(f"{path}: line {number} is not a JSON object")
    return row


def _parquet_rows(path: Path) -> list[dict[str, Any]]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError as exc:
        raise MissingDependencyError(f"a Parquet manifest needs pyarrow: {FSSPEC_HINT}") from exc
    try:
        return pq.read_table(path).to_pylist()
    except pa.ArrowException as exc:
        raise InvalidParameterError(f"{path}: not a readable Parquet manifest: {exc}") from exc


def _manifest_input(row: dict[str, Any], column: str, manifest: Path, number: int) -> BatchInput:
    where = f"{manifest}: row {number}"
    location = row.get(column)
    if location is not None and not isinstance(location, str):
        raise InvalidParameterError(f"{where}: '{column}' must be a path or URI string, got {location!r}")
    if not location or not location.strip():
        raise InvalidParameterError(f"{where}: empty '{column}'")
    options = row.get(OPTIONS_COLUMN)
    if isinstance(options, str) and options.strip():
        try:
            options = parse_json(options)
        except json.JSONDecodeError as exc:
            raise InvalidParameterError(f"{where}: 'options' is not JSON: {exc.msg}") from exc
    if options in (None, ""):
        options = {}
    if not isinstance(options, dict):
        raise InvalidParameterError(f"{where}: 'options' must be a JSON object of LayoutOptions fields")
    height = row.get(CAMERA_HEIGHT_COLUMN)
    if isinstance(height, bool):
        raise InvalidParameterError(f"{where}: camera_height {height!r} is not a number")
    if height not in (None, ""):
        try:
            options = {**options, "camera_height_m": float(height)}
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"{where}: camera_height {height!r} is not a number") from exc
    location = location.strip()
    if not is_uri(location):
        location = str((manifest.parent / Path(location).expanduser()).resolve())
    return BatchInput(location, tuple(sorted(options.items())))


def _named(inputs: list[BatchInput], root: Optional[str]) -> list[BatchInput]:
    """Each input with its ``--write`` name: its path under ``root`` without suffix, made unique."""
    unique = _unique(inputs)
    if root is None:
        parents = [os.path.dirname(_plain(i.uri)) for i in unique]
        root = os.path.commonpath(parents) if parents and all(p.startswith("/") for p in parents) else ""
    stems = [_stem(_plain(i.uri), root) for i in unique]
    counts: dict[str, int] = {}
    for stem in stems:
        counts[stem] = counts.get(stem, 0) + 1
    return [
        BatchInput(i.uri, i.overrides, stem if counts[stem] == 1 else f"{stem}-{i.input_id[:8]}")
        for i, stem in zip(unique, stems)
    ]


def _plain(uri: str) -> str:
    """The path part of a URI (scheme dropped), or the local path."""
    return uri.split("://", 1)[1] if is_uri(uri) else uri


def _stem(path: str, root: str) -> str:
    inside = os.path.relpath(path, root) if root and path.startswith(root.rstrip("/") + "/") else path.lstrip("/")
    base, _ = os.path.splitext(inside)
    return base.replace(os.sep, "/")
