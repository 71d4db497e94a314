"""``run_batch`` with the local engine: a row per input, the layout JSON's fields, resume, crashes."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import pytest

pq = pytest.importorskip("pyarrow.parquet")

from seg2reg.service.batch import BatchConfig, LocalEngine, WorkerSetup, read_results, run_batch
from seg2reg.service.batch.inputs import BatchInput
from seg2reg.service.batch.job import ModelIdentity, options_key, plan_tasks
from seg2reg.service.batch.rows import LAYOUT_FIELDS, SCHEMA
from seg2reg.service.batch.store import DoneRow, JobLockedError, PartStore
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.outputs.document import LayoutResponse, ModelInfo
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.service.batch_helpers import (
    FAST,
    assert_each_input_once,
    children_of,
    command_line,
    run_killing_one,
    stable_rows,
    write_panoramas,
)


def _config(source: Path, out: Path, model: Path, **changes: object) -> BatchConfig:
    fields = {"options": LayoutOptions(**FAST), "setup": WorkerSetup(str(model)), "commit_every": 3, **changes}
    return BatchConfig(str(source), out, **fields)  # type: ignore[arg-type]


def test_every_field_of_the_layout_json_is_a_column() -> None:
    assert set(LayoutResponse.model_fields) <= set(LAYOUT_FIELDS) <= set(SCHEMA.names)


def test_one_row_per_input_equal_to_the_in_process_predictor(tmp_path: Path, oracle_model_path: Path) -> None:
    images = write_panoramas(tmp_path / "in", 5)
    (tmp_path / "in" / "broken.png").write_bytes(b"\x89PNG not really")
    config = _config(tmp_path / "in", tmp_path / "out", oracle_model_path, writes=("json", "plan"))
    report = run_batch(config, LocalEngine(config.setup, workers=2, chunk=2))
    assert (report.inputs, report.computed, report.failed, report.skipped) == (6, 6, 1, 0)
    table = pq.read_table(tmp_path / "out")  # the folder is the dataset
    assert table.num_rows == 6 and len(set(table["input_id"].to_pylist())) == 6
    rows = {Path(row["input"]).name: row for row in table.to_pylist()}
    broken = rows.pop("broken.png")
    assert (broken["status"], broken["error_code"], broken["floor_polygon"]) == ("error", "invalid_image", None)
    assert "broken.png" in broken["error_message"]
    predictor = LayoutPredictor(oracle_model_path, intra_op_threads=1)
    info = ModelInfo.from_metadata(predictor.metadata)
    for image in images:
        row = rows[image.name]
        expected = LayoutResponse.from_layout(predictor.predict(image, config.options), info).model_dump(mode="json")
        assert row["status"] == "ok" and row["error_code"] is None
        for name in set(LAYOUT_FIELDS) - {"timing_ms", "floor_polygon", "primary_polygon"}:
            assert row[name] == expected[name], name
        assert row["floor_polygon"] == [list(point) for point in expected["floor_polygon"]]
        assert set(dict(row["timing_ms"])) == set(expected["timing_ms"])
        assert row["model_name"] == info.name and len(row["model_sha256"]) == 64
        assert row["size_bytes"] == image.stat().st_size
        stem = image.relative_to(tmp_path / "in").with_suffix("").as_posix()
        assert row["files"] == [f"_files/{stem}.json", f"_files/{stem}.plan.svg"]
        written = json.loads((tmp_path / "out" / row["files"][0]).read_text())
        assert written["floor_polygon"] == json.loads(row["layout_json"])["floor_polygon"]
    assert len({row["worker"] for row in rows.values()}) == 2  # both workers computed


def test_a_rerun_skips_what_is_done_by_content_and_options(tmp_path: Path, oracle_model_path: Path) -> None:
    images = write_panoramas(tmp_path / "in", 4)
    config = _config(tmp_path / "in", tmp_path / "out", oracle_model_path)
    engine = LocalEngine(config.setup, workers=1)
    run_batch(config, engine)
    first = stable_rows(read_results(tmp_path / "out"))
    os.utime(images[0], ns=(0, 12345))  # touched, same bytes: still done (its hash is checked)
    images[1].write_bytes(images[2].read_bytes())  # new content: redone
    again = run_batch(config, engine)
    assert (again.skipped, again.computed, again.superseded) == (3, 1, 1)
    table = read_results(tmp_path / "out")
    assert table.num_rows == 4 and pq.read_table(tmp_path / "out").num_rows == 4  # the parts hold each once
    changed = {row["input"]: row for row in stable_rows(table)}[str(images[1].resolve())]
    assert changed["content_sha256"] == {row["input"]: row for row in first}[str(images[2].resolve())]["content_sha256"]
    other = run_batch(_config(tmp_path / "in", tmp_path / "out", oracle_model_path, options=LayoutOptions(
        align="off", camera_height_m=2.0)), engine)  # fmt: skip
    assert (other.skipped, other.computed, other.superseded) == (0, 4, 4)
    assert {row["camera_height"] for row in read_results(tmp_path / "out").to_pylist()} == {2.0}


def test_manifest_rows_with_invalid_options_are_error_rows(tmp_path: Path, oracle_model_path: Path) -> None:
    images = write_panoramas(tmp_path, 2)
    manifest = tmp_path / "m.jsonl"
    lines = [{"path": str(images[0]), "camera_height": 1.2}, {"path": str(images[1]), "camera_height": 99}]
    manifest.write_text("\n".join(json.dumps(line) for line in lines))
    config = _config(manifest, tmp_path / "out", oracle_model_path)
    report = run_batch(config, LocalEngine(config.setup, workers=1))
    assert (report.computed, report.failed) == (2, 1)
    rows = {Path(row["input"]).name: row for row in read_results(tmp_path / "out").to_pylist()}
    assert rows[images[0].name]["camera_height"] == 1.2
    assert rows[images[1].name]["error_code"] == "invalid_parameter"
    assert "camera_height" in rows[images[1].name]["error_message"]


def test_the_plan_gives_each_input_the_key_of_its_own_options(tmp_path: Path) -> None:
    model = ModelIdentity("m", "0" * 64)
    config = BatchConfig(str(tmp_path), tmp_path / "out", options=LayoutOptions(**FAST))
    overrides = [(), (("camera_height_m", 1.4),), (), (("camera_height_m", 99.0),), (("camera_height_m", [1.4]),)]
    inputs = [BatchInput(f"/data/{index}.jpg", row) for index, row in enumerate(overrides * 2)]
    tasks, invalid, skipped = plan_tasks(config, inputs, model, {})
    assert (len(tasks), len(invalid), skipped) == (6, 4, 0)
    for task in tasks:
        expected = LayoutOptions(**FAST).replace(**dict(inputs[int(Path(task.context.input).stem)].overrides))
        assert task.options == expected
        assert (task.context.options_key, task.context.options) == options_key(expected, model.sha256, ())
    assert len({task.context.options_key for task in tasks}) == 2  # the job's options, and 1.4 m
    assert sorted(Path(row["input"]).stem for row in invalid) == ["3", "4", "8", "9"]
    assert all(row["error_code"] == "invalid_parameter" for row in invalid)


def test_an_unknown_or_mistyped_option_is_an_error_row_naming_it(tmp_path: Path) -> None:
    model = ModelIdentity("m", "0" * 64)
    config = BatchConfig(str(tmp_path), tmp_path / "out", options=LayoutOptions(**FAST))
    inputs = [BatchInput("/data/a.jpg", (("bogus", 1),)), BatchInput("/data/b.jpg", (("secondary", "false"),))]
    tasks, invalid, _ = plan_tasks(config, inputs, model, {})
    assert tasks == []
    fields = ", ".join(LayoutOptions.__dataclass_fields__)
    assert [row["error_message"] for row in invalid] == [
        f"/data/a.jpg: options: unknown option 'bogus'; the options are {fields}",
        "/data/b.jpg: options: secondary must be true or false, got 'false'",
    ]
    # A rerun finds those rows committed: they are done, not refused and committed again.
    done = {row["input_id"]: DoneRow(None, None, row["options_key"], row["status"]) for row in invalid}
    assert plan_tasks(config, inputs, model, done) == ([], [], 2)
    retried = dataclasses.replace(config, retry_failed=True)
    assert len(plan_tasks(retried, inputs, model, done)[1]) == 2  # --retry-failed: refused again, anew


def test_a_name_another_job_s_input_owns_in_out_is_not_written_over(tmp_path: Path) -> None:
    model = ModelIdentity("m", "0" * 64)
    config = BatchConfig(str(tmp_path), tmp_path / "out", options=LayoutOptions(**FAST), writes=("json", "plan"))
    mine, other = BatchInput("/b/room.jpg", name="room"), BatchInput("/a/room.jpg", name="room")
    owned = DoneRow(None, None, "k", "ok", ("_files/room.json", "_files/room.plan.svg"))
    (task,), _, _ = plan_tasks(config, [mine], model, {other.input_id: owned})
    assert task.name == f"room-{mine.input_id[:8]}"  # beside the first job's room.json, not over it
    (again,), _, _ = plan_tasks(config, [other], model, {other.input_id: dataclasses.replace(owned, options_key="old")})
    assert again.name == "room"  # its own name, recomputed in place


def test_the_job_that_takes_the_folder_removes_what_a_killed_one_left(tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "_files" / "a").mkdir(parents=True)
    (out / ".part-00000001.parquet.d3n1e39w.tmp").write_bytes(b"")
    (out / "_files" / "a" / ".room.json.k2j4.tmp").write_text("{")
    (out / "_files" / "a" / "room.json").write_text("{}")
    store = PartStore(out)
    store.lock()
    store.unlock()
    assert sorted(path.name for path in out.rglob("*") if path.is_file() and path.suffix != ".lock") == ["room.json"]


def test_the_results_of_a_folder_named_by_a_string_and_of_none(tmp_path: Path) -> None:
    assert read_results(str(tmp_path)).num_rows == 0  # a folder without parts: an empty table
    with pytest.raises(InvalidParameterError, match="no batch output folder here"):
        read_results(tmp_path / "typo")


def test_one_job_at_a_time_per_folder(tmp_path: Path) -> None:
    first, second = PartStore(tmp_path / "out"), PartStore(tmp_path / "out")
    first.lock()
    with pytest.raises(JobLockedError, match="another seg2reg batch job"):
        second.lock()
    first.unlock()
    second.lock()
    second.unlock()


def test_a_killed_worker_has_its_inputs_retried(tmp_path: Path, oracle_model_path: Path) -> None:
    write_panoramas(tmp_path / "in", 10)
    config = _config(tmp_path / "in", tmp_path / "out", oracle_model_path)
    reference = _config(tmp_path / "in", tmp_path / "reference", oracle_model_path)
    run_batch(reference, LocalEngine(reference.setup, workers=1))

    def workers() -> list[int]:
        return [pid for pid in children_of(os.getpid()) if b"spawn_main" in command_line(pid)]

    report, killed = run_killing_one(config, LocalEngine(config.setup, workers=2, chunk=2), workers, 120)
    assert killed, "no worker was killed"
    assert report.computed == 10 and report.failed == 0
    assert_each_input_once(tmp_path / "out", tmp_path / "reference", 10)
