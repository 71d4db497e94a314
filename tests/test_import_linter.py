"""The ``[tool.importlinter]`` contracts in pyproject.toml hold, as ``lint-imports`` reads them.

``tests/test_architecture.py`` checks the same layers with its own AST walk; this runs the
standard tool (import-linter, in the test extra) so that its reading of the tree is checked
too. It skips where the command is not installed.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = shutil.which("lint-imports")

pytestmark = pytest.mark.skipif(LINT_IMPORTS is None, reason="import-linter (lint-imports) is not installed")


def _lint(*config: str) -> subprocess.CompletedProcess[str]:
    command = [str(LINT_IMPORTS), "--no-cache", *config]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)


def test_the_contracts_in_pyproject_are_kept() -> None:
    result = _lint()
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Contracts: 5 kept, 0 broken." in result.stdout
    for contract in (
        "layers: cli > model > evaluation > data > service",
        "service layers: rest | batch > runtime | outputs > core",
        "data, evaluation and model import the core side, never the HTTP or batch layer",
        "web frameworks only in the HTTP layer",
        "torch only in seg2reg.model",
    ):
        assert f"{contract} KEPT" in result.stdout


REVERSED = """
[tool.importlinter]
root_packages = ["seg2reg.cli", "seg2reg.model", "seg2reg.evaluation", "seg2reg.data", "seg2reg.service"]

[[tool.importlinter.contracts]]
name = "reversed"
type = "layers"
layers = ["seg2reg.service", "seg2reg.data", "seg2reg.evaluation", "seg2reg.model", "seg2reg.cli"]
"""


def test_the_tool_sees_the_imports_a_reversed_order_would_break(tmp_path: Path) -> None:
    # The same roots with the layers upside down: every real downward import is then a
    # violation, which shows that lint-imports reads seg2reg's namespace packages (a tool that
    # saw an empty graph would keep this contract too).
    config = tmp_path / "reversed.toml"
    config.write_text(REVERSED)
    result = _lint(str(config))
    assert result.returncode == 1, result.stdout + result.stderr
    assert "reversed BROKEN" in result.stdout
    for lower, upper in [("cli", "model"), ("model", "service"), ("data", "service"), ("evaluation", "data")]:
        assert f"seg2reg.{lower} is not allowed to import seg2reg.{upper}:" in result.stdout


def test_the_torch_contract_would_catch_torch(tmp_path: Path) -> None:
    # seg2reg.model does import torch: the same forbidden contract over it must break.
    config = tmp_path / "torch.toml"
    roots = REVERSED.split("[[tool")[0]  # the [tool.importlinter] table with its root packages
    config.write_text(
        roots.replace("[tool.importlinter]", "[tool.importlinter]\ninclude_external_packages = true")
        + '[[tool.importlinter.contracts]]\nname = "no torch in model"\ntype = "forbidden"\n'
        + 'source_modules = ["seg2reg.model"]\nforbidden_modules = ["torch"]\n'
    )
    result = _lint(str(config))
    assert result.returncode == 1 and "no torch in model BROKEN" in result.stdout, result.stdout + result.stderr
