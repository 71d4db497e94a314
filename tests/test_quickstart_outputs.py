"""The documented ``seg2reg predict`` commands write only where git ignores: a quickstart leaves no untracked file."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("**/*.md"))]
OUTPUT_OPTION = re.compile(r"seg2reg predict [^\n`|]*?(?:--out|--out-dir|-o|--overlay|--plan|--mesh)\s+([^\s`|]+)")


def _documented_outputs() -> list[tuple[str, str]]:
    """``(document, path)`` of each output of a ``seg2reg predict`` line in a fenced block, relative to the clone."""
    found = []
    for document in DOCUMENTS:
        blocks = re.findall(r"```(?:bash|sh|console)?\n(.*?)```", document.read_text(), flags=re.DOTALL)
        for block in blocks:
            for line in block.splitlines():
                if line.lstrip().startswith("#"):
                    continue
                for match in OUTPUT_OPTION.finditer(line):
                    path = match.group(1)
                    if not path.startswith(("/", "$", "~", "<", "..")) and path.upper() != path:
                        found.append((document.name, path))
    return found


def test_the_quickstart_is_found() -> None:
    assert ("README.md", "out/layout.json") in _documented_outputs()


@pytest.mark.skipif(shutil.which("git") is None or not (ROOT / ".git").exists(), reason="needs git and a clone")
def test_every_documented_output_in_the_clone_is_ignored() -> None:
    outputs = _documented_outputs()
    paths = sorted({path for _, path in outputs})
    result = subprocess.run(
        ["git", "check-ignore", "--no-index", "--stdin"],
        cwd=ROOT,
        input="\n".join(paths) + "\n",
        capture_output=True,
        text=True,
        check=False,
    )
    ignored = set(result.stdout.split())
    assert [(document, path) for document, path in outputs if path not in ignored] == []
