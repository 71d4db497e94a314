"""Atomic file output: a reader sees the old file or the complete new one, never a half-written one;
a folder of files appears whole or not at all (``staged_folder``)."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator, Union


def _default_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


@contextlib.contextmanager
def atomic_path(path: Union[str, "os.PathLike[str]"]) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write to.

    When the block ends normally the temporary file replaces ``path`` (``os.replace``, with
    the permissions a plain ``open`` would give); when it raises, the temporary file is
    removed and ``path`` is untouched. Parent folders are created.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        os.chmod(temporary, _default_mode())
        os.replace(temporary, target)
    finally:
        temporary.unlink(missing_ok=True)


def write_atomically(path: Union[str, "os.PathLike[str]"], data: Union[bytes, str]) -> None:
    """Write ``data`` (str is UTF-8 encoded) to ``path`` through ``atomic_path``, fsynced."""
    payload = data.encode("utf-8") if isinstance(data, str) else data
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        stream.write(payload)
        stream.flush()
        os.fsync(stream.fileno())


@contextlib.contextmanager
def staged_folder(path: Union[str, "os.PathLike[str]"]) -> Iterator[Path]:
    """Yield a temporary folder beside the folder ``path`` to write files into.

    When the block ends normally its files move into ``path`` (created; a file of the same name is
    replaced); when it raises they are deleted and ``path`` is untouched, so a failed run leaves
    none of its files behind.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield staging
        target.mkdir(exist_ok=True)
        for written in sorted(staging.iterdir()):
            os.replace(written, target / written.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
