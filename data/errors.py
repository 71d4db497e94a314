"""``DatasetError``: a label or image file that cannot be turned into a ``LayoutSample``."""

from __future__ import annotations

from pathlib import Path
from typing import Union


class DatasetError(ValueError):
    """A dataset file is missing or malformed.

    The message names the file and what is wrong with it, e.g.
    ``label_cor/room.txt: odd number of corner lines (7); expected ceiling/floor pairs``.

    Attributes:
        path: the offending file (or folder).
        problem: what is wrong, without the path.
    """

    def __init__(self, path: Union[str, Path], problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = Path(path)
        self.problem = problem
