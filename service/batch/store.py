"""The output folder of a batch job: committed Parquet part files, one job at a time.

    OUT/part-00000001.parquet ...   the rows, in committed parts (``pq.read_table(OUT)`` reads them all)
    OUT/_files/<name>.json ...      the ``--write`` files of each input
    OUT/_batch.lock                 held (``flock``) while a job runs on OUT

A part is written to a hidden temporary file beside it and renamed into place (``files.atomic_path``),
so a job killed at any moment leaves only whole parts: it loses at most the rows not yet committed.
Parts are numbered in commit order. An input has one row; if a later part holds a newer row of
the same input (it was redone: its file or options changed), the newer one wins, and
``compact`` rewrites the older parts without the rows they lost, so that the folder again holds
each input once. Readers see hidden (``.``) and ``_`` names as not part of the dataset (pyarrow's
default ``ignore_prefixes``).
"""

from __future__ import annotations

import fcntl
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Union

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from seg2reg.service.batch.rows import SCHEMA, rows_table
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import atomic_path

FILES_DIR = "_files"
LOCK_NAME = "_batch.lock"
_PART = re.compile(r"^part-(\d{8})\.parquet$")
_INDEX_COLUMNS = ["input_id", "content_sha256", "source_stamp", "options_key", "status"]


@dataclass(frozen=True)
class DoneRow:
    """What decides whether an input's committed row is still current."""

    content_sha256: Optional[str]
    source_stamp: Optional[str]
    options_key: str
    status: str
    files: tuple[str, ...] = ()
    """Its ``--write`` files, relative to OUT: whose names they are, for the inputs of later jobs."""


class JobLockedError(InvalidParameterError, code="output_locked"):
    """Another batch job holds the output folder."""


class PartStore:
    """The committed parts of ``out``; ``lock()`` before writing.

    Raises:
        InvalidParameterError: ``out`` exists and is not a folder.
    """

    def __init__(self, out: Path) -> None:
        if out.exists() and not out.is_dir():
            raise InvalidParameterError(f"{out}: the output must be a folder (a Parquet dataset), it is a file")
        self.out = out
        self._lock: Optional[Any] = None

    def lock(self) -> None:
        """Take the folder for this job (creating it).

        Raises:
            JobLockedError: another job on this folder is running.
        """
        self.out.mkdir(parents=True, exist_ok=True)
        handle = open(self.out / LOCK_NAME, "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            handle.close()
            raise JobLockedError(f"{self.out}: another seg2reg batch job is writing this folder") from exc
        self._lock = handle
        self._remove_leftovers()

    def _remove_leftovers(self) -> None:
        """The temporary files a killed job left (``.part-*.tmp`` and ``_files/**/.*.tmp``): with the
        lock held no other job is writing them, and no committed file is one of them."""
        for leftover in [*self.out.glob(".part-*.tmp"), *(self.out / FILES_DIR).glob("**/.*.tmp")]:
            leftover.unlink(missing_ok=True)

    def unlock(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def parts(self) -> list[Path]:
        """The committed part files, in commit order."""
        if not self.out.is_dir():
            return []
        found = [(int(m.group(1)), p) for p in self.out.iterdir() if (m := _PART.match(p.name))]
        return [path for _, path in sorted(found)]

    def commit(self, rows: list[dict[str, Any]]) -> Optional[Path]:
        """Write ``rows`` as the next part, atomically; None when there are none."""
        if not rows:
            return None
        existing = self.parts()
        number = int(_PART.match(existing[-1].name).group(1)) + 1 if existing else 1  # type: ignore[union-attr]
        target = self.out / f"part-{number:08d}.parquet"
        with atomic_path(target) as temporary:
            pq.write_table(rows_table(rows), temporary)
            with open(temporary, "rb") as stream:
                os.fsync(stream.fileno())
        return target

    def done(self, with_files: bool = True) -> dict[str, DoneRow]:
        """Per input_id, its newest committed row's identity; ``with_files=False`` leaves out the
        ``--write`` files (a job that writes none needs not read them: a quarter of a rerun's time)."""
        columns = [*_INDEX_COLUMNS, "files"] if with_files else _INDEX_COLUMNS
        index: dict[str, DoneRow] = {}
        for part in self.parts():
            for row in pq.read_table(part, columns=columns).to_pylist():
                files = tuple(row.get("files") or ())
                index[row["input_id"]] = DoneRow(
                    row["content_sha256"], row["source_stamp"], row["options_key"], row["status"], files
                )
        return index

    def compact(self) -> int:
        """Drop every row a later part supersedes (same input_id); returns how many were dropped."""
        parts = self.parts()
        ids = [pq.read_table(part, columns=["input_id"]).column(0).to_pylist() for part in parts]
        newest: dict[str, int] = {}
        for number, part_ids in enumerate(ids):
            for input_id in part_ids:
                newest[input_id] = number
        dropped = 0
        for number, (part, part_ids) in enumerate(zip(parts, ids)):
            keep = [newest[input_id] == number for input_id in part_ids]
            if all(keep):
                continue
            dropped += keep.count(False)
            if not any(keep):
                part.unlink()
                continue
            table = pq.read_table(part, schema=SCHEMA).filter(pa.array(keep))
            with atomic_path(part) as temporary:
                pq.write_table(table, temporary)
        return dropped


def read_results(out: Union[str, "os.PathLike[str]"], input_ids: Optional[list[str]] = None) -> pa.Table:
    """The job's table: the newest row of each input, sorted by ``input`` then ``input_id``.

    Args:
        out: the job's output folder.
        input_ids: only these inputs (default: every input of every job on ``out``).

    Raises:
        InvalidParameterError: ``out`` is no folder (a mistyped path is not an empty table).
    """
    out = Path(out)
    if not out.is_dir():
        raise InvalidParameterError(f"{out}: no batch output folder here")
    parts = PartStore(out).parts()
    if not parts:
        return SCHEMA.empty_table()
    tables = []
    for number, part in enumerate(parts):
        table = pq.read_table(part, schema=SCHEMA)
        tables.append(table.append_column("_part", pa.array([number] * table.num_rows, pa.int64())))
    table = pa.concat_tables(tables)
    if input_ids is not None:
        table = table.filter(pc.is_in(table["input_id"], value_set=pa.array(input_ids, pa.string())))
    table = table.sort_by([("input_id", "ascending"), ("_part", "descending")])
    ids = table["input_id"].to_pylist()
    first = [index == 0 or ids[index - 1] != ids[index] for index in range(len(ids))]
    table = table.filter(pa.array(first)).drop_columns(["_part"])
    return table.sort_by([("input", "ascending"), ("input_id", "ascending")])
