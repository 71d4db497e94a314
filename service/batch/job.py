"""``run_batch``: plan a job against what OUT already holds, compute the rest, commit it in parts.

1. The inputs are found (``inputs.discover_inputs``) and each gets its effective options (the
   job's, changed by its manifest row) and ``options_key`` (sha256 of those options, the model's
   sha256 and the files to write). An input whose options are invalid gets its error row here.
2. An input is done when OUT's newest row of it has the same ``options_key`` and the same content:
   the same ``source_stamp`` (size and mtime: no read needed), or else the same sha256 of its bytes
   (read once, here). A failed row counts as done unless ``retry_failed``.
3. The rest goes to the engine; rows are committed every ``commit_every`` rows (or
   ``commit_after_s`` seconds) as one part file, so a kill of the job loses at most those rows.
4. At the end, rows that newer ones superseded are dropped (``PartStore.compact``): OUT then holds
   each input once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Protocol

from seg2reg.service.batch.inputs import BatchInput, content_sha256, discover_inputs, read_source, source_stamp
from seg2reg.service.batch.rows import OK, RowContext, error_row
from seg2reg.service.batch.store import FILES_DIR, DoneRow, PartStore
from seg2reg.service.batch.work import WRITE_SUFFIXES, BatchTask, WorkerSetup
from seg2reg.service.core.errors import InvalidParameterError, Seg2RegError
from seg2reg.service.core.model_metadata import ModelMetadata
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.runtime.onnx_runtime import ort
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH

_HASH_BLOCK = 1 << 20


class Engine(Protocol):
    """Computes tasks: ``LocalEngine`` or ``RayEngine``."""

    name: str

    def run(self, tasks: list[BatchTask]) -> Iterator[dict[str, Any]]: ...


@dataclass(frozen=True)
class BatchConfig:
    """One job.

    Attributes:
        source: INPUT (folder, glob, manifest, image; local or fsspec URI).
        out: the output folder (``store``).
        options: the job's ``LayoutOptions`` (a manifest row may change them for its input).
        setup: the model and the workers' threads and image limits.
        writes: per-input files, names of ``WRITE_SUFFIXES``.
        retry_failed: recompute inputs whose committed row is an error.
        commit_every, commit_after_s: a part is committed at this many rows, or this long after
            the previous one.
    """

    source: str
    out: Path
    options: LayoutOptions = field(default_factory=LayoutOptions)
    setup: WorkerSetup = field(default_factory=lambda: WorkerSetup(None))
    writes: tuple[str, ...] = ()
    retry_failed: bool = False
    commit_every: int = 256
    commit_after_s: float = 30.0

    def __post_init__(self) -> None:
        unknown = sorted(set(self.writes) - WRITE_SUFFIXES.keys())
        if unknown:
            choices = ", ".join(WRITE_SUFFIXES)
            raise InvalidParameterError(f"unknown --write {', '.join(unknown)}: choose from {choices}")
        if self.commit_every < 1 or self.commit_after_s <= 0:
            raise InvalidParameterError("commit_every must be ≥ 1 and commit_after_s > 0")


@dataclass(frozen=True)
class ModelIdentity:
    name: str
    sha256: str


def model_identity(model_path: Optional[str]) -> ModelIdentity:
    """The model's metadata name and the sha256 of its file (read in 1 MiB blocks)."""
    path = Path(model_path) if model_path else BUNDLED_MODEL_PATH
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(_HASH_BLOCK), b""):
            digest.update(block)
    session_options = ort.SessionOptions()
    session_options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    session = ort.InferenceSession(str(path), sess_options=session_options, providers=["CPUExecutionProvider"])
    meta = ModelMetadata.from_metadata_props(session.get_modelmeta().custom_metadata_map, source=str(path))
    return ModelIdentity(meta.name, digest.hexdigest())


def options_key(options: LayoutOptions, model_sha256: str, writes: tuple[str, ...]) -> tuple[str, str]:
    """(key, options JSON): sha256 of the effective options, the model and the files written."""
    options_json = json.dumps(dataclasses.asdict(options), sort_keys=True)
    key = json.dumps({"options": options_json, "model": model_sha256, "writes": sorted(writes)}, sort_keys=True)
    return hashlib.sha256(key.encode("utf-8")).hexdigest(), options_json


def plan_tasks(
    config: BatchConfig, inputs: list[BatchInput], model: ModelIdentity, done: dict[str, DoneRow]
) -> tuple[list[BatchTask], list[dict[str, Any]], int]:
    """(tasks to compute, error rows of inputs with invalid options, inputs already done)."""
    tasks, invalid, skipped = [], [], 0
    files_dir = str((config.out / FILES_DIR).resolve())
    effective = _EffectiveOptions(config, model)
    owners = _file_owners(done)
    for item in inputs:
        try:
            options, key, options_json = effective.of(item.overrides)
        except Seg2RegError as exc:
            if _refused_before(done.get(item.input_id), config.retry_failed):
                skipped += 1
                continue
            overrides = json.dumps(dict(item.overrides))
            context = RowContext(item.uri, item.input_id, "", overrides, model.name, model.sha256)
            invalid.append(error_row(context, InvalidParameterError.code, f"{item.uri}: options: {exc.message}"))
            continue
        if _is_done(item, key, done.get(item.input_id), config.retry_failed, config.setup.limits.max_bytes):
            skipped += 1
            continue
        context = RowContext(item.uri, item.input_id, key, options_json, model.name, model.sha256)
        name = (
            item.name if owners.get(item.name, item.input_id) == item.input_id else f"{item.name}-{item.input_id[:8]}"
        )
        tasks.append(BatchTask(context, options, name, config.writes, files_dir))
    return tasks, invalid, skipped


class _EffectiveOptions:
    """An input's options, ``options_key`` and options JSON from its manifest overrides, worked out
    once per distinct overrides (an archive's inputs mostly share the job's own)."""

    def __init__(self, config: BatchConfig, model: ModelIdentity) -> None:
        self.config, self.model = config, model
        self._known: dict[tuple[tuple[str, Any], ...], tuple[LayoutOptions, str, str]] = {}

    def of(self, overrides: tuple[tuple[str, Any], ...]) -> tuple[LayoutOptions, str, str]:
        """Raises what ``LayoutOptions.replace`` raises for bad overrides (never cached)."""
        try:
            known = self._known.get(overrides)
        except TypeError:  # an unhashable value (a list from a JSON manifest): not cached
            return self._work_out(overrides)
        if known is None:
            known = self._known[overrides] = self._work_out(overrides)
        return known

    def _work_out(self, overrides: tuple[tuple[str, Any], ...]) -> tuple[LayoutOptions, str, str]:
        options = self.config.options.replace(**dict(overrides))
        return (options, *options_key(options, self.model.sha256, self.config.writes))


def _file_owners(done: dict[str, DoneRow]) -> dict[str, str]:
    """The ``--write`` names already taken in OUT (``room`` of ``_files/room.json``), by the input that
    owns them: another job's input of the same name writes beside them, not over them."""
    owners = {}
    suffixes = sorted(WRITE_SUFFIXES.values(), key=len, reverse=True)
    for input_id, row in done.items():
        for path in row.files:
            relative = path.removeprefix(f"{FILES_DIR}/")
            suffix = next((end for end in suffixes if relative.endswith(end)), "")
            owners[relative[: len(relative) - len(suffix)]] = input_id
    return owners


def _refused_before(row: Optional[DoneRow], retry_failed: bool) -> bool:
    """An input whose options were refused, and whose row says so already (its key is empty): the
    same overrides are refused again, so it is done unless failed inputs are retried."""
    return row is not None and not retry_failed and row.options_key == "" and row.status != OK


def _is_done(item: BatchInput, key: str, row: Optional[DoneRow], retry_failed: bool, max_bytes: int) -> bool:
    if row is None or row.options_key != key or (retry_failed and row.status != OK):
        return False
    stamp = source_stamp(item.uri)
    if stamp is None:
        return False
    if stamp == row.source_stamp:
        return True
    if row.content_sha256 is None:
        return False
    try:
        return content_sha256(read_source(item.uri, max_bytes)) == row.content_sha256
    except (OSError, Seg2RegError):
        return False


Progress = Callable[[int, int, int], None]
"""``progress(finished, total, failed)``, called after each row (total: rows this run computes)."""


@dataclass
class BatchReport:
    """What a job did: inputs found, already done, computed now (ok or failed), rows superseded."""

    inputs: int = 0
    skipped: int = 0
    computed: int = 0
    failed: int = 0
    superseded: int = 0
    seconds: float = 0.0


def run_batch(config: BatchConfig, engine: Engine, progress: Optional[Progress] = None) -> BatchReport:
    """Run one job (see the module docstring); returns what it did.

    Raises:
        InvalidParameterError: no inputs, a malformed manifest, OUT not a folder, OUT locked.
        InvalidModelError: the model cannot be read.
    """
    start = time.perf_counter()
    store = PartStore(config.out)
    inputs = discover_inputs(config.source, exclude=config.out)
    model = model_identity(config.setup.model_path)
    store.lock()
    try:
        tasks, invalid, skipped = plan_tasks(config, inputs, model, store.done(with_files=bool(config.writes)))
        report = BatchReport(inputs=len(inputs), skipped=skipped)
        total = len(tasks) + len(invalid)
        buffer: list[dict[str, Any]] = list(invalid)
        last_commit = time.monotonic()
        report.failed = len(invalid)
        if progress is not None:
            progress(len(invalid), total, report.failed)
        seen: set[str] = set()
        for row in _each_once(engine.run(tasks) if tasks else iter(()), tasks, seen):
            buffer.append(row)
            report.computed += 1
            report.failed += row["status"] != OK
            if progress is not None:
                progress(report.computed + len(invalid), total, report.failed)
            if len(buffer) >= config.commit_every or time.monotonic() - last_commit >= config.commit_after_s:
                store.commit(buffer)
                buffer, last_commit = [], time.monotonic()
        store.commit(buffer)
        report.computed += len(invalid)
        report.superseded = store.compact()
    finally:
        store.unlock()
    report.seconds = time.perf_counter() - start
    return report


LOST = "not_computed"


def _each_once(rows: Iterator[dict[str, Any]], tasks: list[BatchTask], seen: set[str]) -> Iterator[dict[str, Any]]:
    """The engine's rows, each input's first only; then an error row for any task it never answered."""
    for row in rows:
        if row["input_id"] not in seen:
            seen.add(row["input_id"])
            yield row
    for task in tasks:
        if task.context.input_id not in seen:
            seen.add(task.context.input_id)
            yield error_row(task.context, LOST, f"{task.context.input}: the engine returned no result for it")
