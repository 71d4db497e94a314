"""Atomic output: the old file or the complete new one, never a partial file or a leftover."""

from __future__ import annotations

from pathlib import Path

import pytest

from seg2reg.service.core.files import atomic_path, write_atomically


def test_write_atomically_creates_folders_and_replaces(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b.json"
    write_atomically(target, "first")
    write_atomically(target, b"second")
    assert target.read_bytes() == b"second"
    assert sorted(p.name for p in target.parent.iterdir()) == ["b.json"]


def test_a_failure_keeps_the_old_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    target.write_text("previous")
    with pytest.raises(RuntimeError, match="half way"):
        with atomic_path(target) as temporary:
            temporary.write_text("partial")
            raise RuntimeError("half way")
    assert target.read_text() == "previous"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]
