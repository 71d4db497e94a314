"""How commands fail: the ``train`` extra named with how to install it, a file error with its file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import typer

from seg2reg.cli.console import TRAIN_EXTRA_HINT, exit_on_error


def test_a_missing_train_module_becomes_a_message(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(typer.Exit) as stopped, exit_on_error():
        raise ModuleNotFoundError("No module named 'torch'", name="torch")
    assert stopped.value.exit_code == 2
    assert TRAIN_EXTRA_HINT in capsys.readouterr().err


@pytest.mark.parametrize(
    ("error", "line"),
    [
        (
            OSError(28, "No space left on device", "out/part-1.parquet"),
            "error: out/part-1.parquet: No space left on device",
        ),
        (OSError("Error writing bytes to file. [errno 28] No space left on device"), "error: Error writing bytes"),
    ],
)
def test_a_file_error_names_the_file_when_it_has_one(
    capsys: pytest.CaptureFixture[str], error: OSError, line: str
) -> None:
    with pytest.raises(typer.Exit), exit_on_error():
        raise error
    assert capsys.readouterr().err.startswith(line)  # never an empty ": " where a file name would be


def test_other_missing_modules_are_bugs_and_propagate() -> None:
    with pytest.raises(ModuleNotFoundError), exit_on_error():
        raise ModuleNotFoundError("No module named 'numpyy'", name="numpyy")


def test_train_without_torch_says_how_to_install_it(tmp_path: Path) -> None:
    script = (
        "import sys; sys.modules['torch'] = None\n"
        "from typer.testing import CliRunner\n"
        "from seg2reg.cli.main import app\n"
        f"result = CliRunner().invoke(app, ['train', '--config', 'configs/tiny.yaml', '--out', {str(tmp_path)!r}])\n"
        "print(result.exit_code); print(result.stderr)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    code, message = done.stdout.split("\n", 1)
    assert code == "2" and TRAIN_EXTRA_HINT in message
