"""How every seg2reg command reports failure: a message on stderr and a non-zero exit."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Iterable, Iterator, Literal, get_args

import typer

from seg2reg.data.errors import DatasetError
from seg2reg.service.core.errors import Seg2RegError
from seg2reg.service.core.geometry.upright import TILT_THRESHOLD_DEG
from seg2reg.service.core.options import TEST_TIME_VIEWS

EXIT_BAD_INPUT = 2

TRAIN_EXTRA_MODULES = frozenset({"torch", "yaml", "onnx", "onnxscript"})
"""Top-level modules that only the ``train`` extra installs."""

TRAIN_EXTRA_HINT = "pip install torch==2.13.0 && pip install 'seg2reg[train]'"


def fail(message: str, code: int = EXIT_BAD_INPUT) -> "typer.Exit":
    """Print ``error: message`` on stderr and return the ``typer.Exit`` to raise."""
    print(f"error: {message}", file=sys.stderr)
    return typer.Exit(code)


@contextlib.contextmanager
def exit_on_error() -> Iterator[None]:
    """Turn seg2reg errors, bad dataset files, unreadable files and a missing ``train`` extra into a
    stderr message and exit 2."""
    try:
        yield
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] not in TRAIN_EXTRA_MODULES:
            raise
        raise fail(f"this command needs the train extra (missing module {exc.name!r}): {TRAIN_EXTRA_HINT}") from exc
    except Seg2RegError as exc:
        raise fail(exc.message) from exc
    except DatasetError as exc:
        raise fail(str(exc)) from exc
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise fail(f"{exc.filename}: {reason}" if exc.filename else reason) from exc


def check_output_file(path: Path, inputs: Iterable[Path] = ()) -> None:
    """Stop with exit 2 before any work when ``path`` could not take the command's output: a folder,
    one of the command's ``inputs`` under any name, or a place where no file can be created."""
    if path.is_dir():
        raise fail(f"{path} is a folder; name the file to write")
    if any(_same_file(path, source) for source in inputs):
        raise fail(f"{path} is also an input of the command; name another output file")
    existing = path.absolute().parent
    while not existing.exists():  # the folders the write will make: the nearest one there must take a file
        existing = existing.parent
    if not existing.is_dir():
        raise fail(f"cannot write {path}: {existing} is a file, not a folder")
    try:
        tempfile.TemporaryFile(dir=existing).close()  # created and gone: nothing is left before the work
    except OSError as exc:
        raise fail(f"cannot write {path}: {exc.strerror or exc}") from exc


def _same_file(a: Path, b: Path) -> bool:
    if a.exists() and b.exists():
        return os.path.samefile(a, b)
    return a.resolve() == b.resolve()


Views = Literal[1, 2, 4]
"""``--views`` as a typer choice (its help then lists 1|2|4): ``TEST_TIME_VIEWS``."""
if get_args(Views) != TEST_TIME_VIEWS:
    raise ImportError(f"cli.console.Views {get_args(Views)} differs from TEST_TIME_VIEWS {TEST_TIME_VIEWS}")

VIEWS_HELP = "Network runs averaged per panorama: 1, 2 (+ mirror) or 4 (+ both turned by π)."

ALIGN_HELP = (
    f"Level a tilted panorama before the network: auto (when the estimated tilt is trusted and over "
    f"{TILT_THRESHOLD_DEG:g}°), on (whenever the estimate is trusted), off (no estimate)."
)

PLAN_SOURCE_HELP = (
    "Trace the floor plan from the ceiling line (default; the floor line when the two disagree) "
    "or from the floor line (the paper's)."
)
