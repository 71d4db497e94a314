"""``seg2reg batch``: the command, its errors, and a job killed with SIGKILL at about half way."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pq = pytest.importorskip("pyarrow.parquet")

from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.service.batch import read_results
from seg2reg.service.batch.store import PartStore
from tests.service.batch_helpers import stable_rows, write_panoramas

COUNT = 12


def _command(source: Path, out: Path, model: Path, *extra: str) -> list[str]:
    return [
        sys.executable, "-m", "seg2reg.cli", "batch", str(source), "--out", str(out), "--model", str(model),
        "--align", "off", "--workers", "1", "--chunk", "1", "--commit-every", "2", "--no-progress", *extra,
    ]  # fmt: skip


def _summary(stdout: str) -> tuple[int, int, int]:
    """(inputs, already done, computed) from the command's last line."""
    found = re.search(r"(\d+) inputs: (\d+) already done, (\d+) computed", stdout)
    assert found, stdout
    return int(found.group(1)), int(found.group(2)), int(found.group(3))


def test_sigkill_at_half_then_rerun_equals_an_uninterrupted_run(tmp_path: Path, oracle_model_path: Path) -> None:
    write_panoramas(tmp_path / "in", COUNT)
    whole = subprocess.run(
        _command(tmp_path / "in", tmp_path / "whole", oracle_model_path), capture_output=True, text=True, timeout=300
    )
    assert whole.returncode == 0, whole.stderr
    assert _summary(whole.stdout) == (COUNT, 0, COUNT)
    job = subprocess.Popen(
        _command(tmp_path / "in", tmp_path / "out", oracle_model_path),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip
    store = PartStore(tmp_path / "out")
    deadline = time.monotonic() + 300
    while len(store.parts()) * 2 < COUNT // 2 and job.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(job.pid, signal.SIGKILL)  # the job and its worker, at once
    job.wait(timeout=30)
    assert job.returncode == -signal.SIGKILL, "the job ended before it was killed"
    committed = read_results(tmp_path / "out").num_rows
    assert COUNT // 2 <= committed < COUNT
    rerun = subprocess.run(
        _command(tmp_path / "in", tmp_path / "out", oracle_model_path), capture_output=True, text=True, timeout=300
    )
    assert rerun.returncode == 0, rerun.stderr
    assert _summary(rerun.stdout) == (COUNT, committed, COUNT - committed)  # nothing finished is redone
    assert pq.read_table(tmp_path / "out").num_rows == COUNT  # every input once in the parts themselves
    assert stable_rows(read_results(tmp_path / "out")) == stable_rows(read_results(tmp_path / "whole"))


def test_the_command_writes_files_and_reports(tmp_path: Path, oracle_model_path: Path) -> None:
    write_panoramas(tmp_path / "in", 2)
    args = ["batch", str(tmp_path / "in"), "--out", str(tmp_path / "out"), "--model", str(oracle_model_path)]
    result = CliRunner().invoke(app, [*args, "--align", "off", "--write", "json,plan", "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "2 inputs: 0 already done, 2 computed (0 failed)" in result.output
    assert sorted(p.name for p in (tmp_path / "out" / "_files").rglob("*.*")) == [
        "room-000.json", "room-000.plan.svg", "room-001.json", "room-001.plan.svg",
    ]  # fmt: skip
    again = CliRunner().invoke(app, [*args, "--align", "off", "--write", "json,plan", "--no-progress"])
    assert "2 already done, 0 computed" in again.output
    image, plan = tmp_path / "in" / "room-000.png", tmp_path / "predicted.plan.svg"
    single = ["predict", str(image), "--plan", str(plan), "--model", str(oracle_model_path), "--align", "off"]
    assert CliRunner().invoke(app, single).exit_code == 0
    assert (tmp_path / "out" / "_files" / "room-000.plan.svg").read_bytes() == plan.read_bytes()  # one writer


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--write", "pdf"], "unknown --write pdf"),
        (["--engine", "spark"], "must be one of local, ray"),
        (["--camera-height", "50"], "camera_height must be"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(tmp_path: Path, extra: list[str], message: str) -> None:
    write_panoramas(tmp_path / "in", 1)
    result = CliRunner().invoke(app, ["batch", str(tmp_path / "in"), "--out", str(tmp_path / "out"), *extra])
    assert result.exit_code == 2
    assert message in result.output


def test_a_missing_input_exits_2(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["batch", str(tmp_path / "nothing"), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "no such file, folder or glob" in result.output
