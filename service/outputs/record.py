"""What every consumer knows of one output format: one ``OutputFormat`` record per format.

Each writer module (``layout_json``, ``overlay``, ``plan_svg``, ``mesh``, ``horizonnet_json``)
defines its record, ``FORMAT``; ``seg2reg.service.outputs`` registers them in
``OUTPUT_FORMATS``. The REST service answers with one (``negotiation``: its ``format`` field or
``Accept``), the CLI writes them to files (``seg2reg predict``: the flag ``--<name> PATH``, or
``--out`` with ``--format <name>`` for a layout document).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import PurePath
from typing import TYPE_CHECKING, Optional, Union

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.layout import Layout

if TYPE_CHECKING:
    from seg2reg.service.outputs.document import ModelInfo


@dataclass(frozen=True)
class OutputSource:
    """What a writer may read besides the layout.

    Attributes:
        panorama: the input panorama, (H, W, 3) uint8 RGB at its own resolution; given when the
            format ``needs_panorama``.
        size: (width, height) of the input panorama, pixels; given when the format ``needs_size``.
        title: the plan's title, the input's file name (None: no title).
        model: the model that made the layout (the layout JSON names it).
        include_primary: the layout JSON also lists the primary-camera polygon.
    """

    panorama: Optional[NDArray[np.uint8]] = None
    size: Optional[tuple[int, int]] = None
    title: Optional[str] = None
    model: Optional[ModelInfo] = None
    include_primary: bool = False

    def pixels(self) -> NDArray[np.uint8]:
        """``panorama``; ``InvalidParameterError`` when it was not given."""
        if self.panorama is None:
            raise InvalidParameterError("this output is drawn on the panorama: give OutputSource.panorama")
        return self.panorama

    def pixel_size(self) -> tuple[int, int]:
        """(width, height): ``size``, else that of ``panorama``; ``InvalidParameterError`` without either."""
        if self.size is not None:
            return self.size
        height, width = self.pixels().shape[:2]
        return width, height


Writer = Callable[[Layout, OutputSource], Union[bytes, str]]
"""A layout and what else it reads → the file's content (text is UTF-8)."""


PanoramaDrawer = Callable[[Layout, NDArray[np.uint8]], bytes]
"""A layout and the (H, W, 3) uint8 RGB panorama → the file's content."""


@dataclass(frozen=True)
class _OnPanorama:
    """The writer of a format drawn on, or textured from, the panorama (picklable for workers)."""

    draw: PanoramaDrawer

    def __call__(self, layout: Layout, source: OutputSource) -> bytes:
        return self.draw(layout, source.pixels())


def no_check() -> None:
    """The availability check of a format that needs no optional library."""


@dataclass(frozen=True)
class Companion:
    """A second file a format writes beside the first: ``<folder>/<stem><suffix>`` next to it."""

    folder: str
    suffix: str
    write: Writer


@dataclass(frozen=True)
class OutputFormat:
    """One output format.

    Attributes:
        name: the REST ``format`` value and the CLI's name for it (``--<name>``, ``--format <name>``).
        media_type: its HTTP media type.
        suffix: the name ``<stem><suffix>`` a file of it gets inside a folder; its last part
            (``Path.suffix``) is the suffix a file named for it must have.
        write: the writer.
        help: what it holds, for the CLI's help.
        needs_panorama: it draws on the panorama or is textured from it (``OutputSource.panorama``).
        needs_size: it reads the panorama's pixel size (``OutputSource.size``).
        extra: the ``pip install "seg2reg[<extra>]"`` its writer needs, or None.
        check_support: raises ``MissingDependencyError`` when ``extra`` is not installed.
        negotiable: ``Accept`` may choose it (else only the ``format`` field).
        document: a layout document, which the CLI writes with ``--out``/``--out-dir`` as
            ``--format`` says (else it has its own flag ``--<name>``).
        companion: a file it writes beside the first in the CLI (HorizonNet's ``label_cor``).
    """

    name: str
    media_type: str
    suffix: str
    write: Writer
    help: str
    needs_panorama: bool = False
    needs_size: bool = False
    extra: Optional[str] = None
    check_support: Callable[[], None] = no_check
    negotiable: bool = True
    document: bool = False
    companion: Optional[Companion] = None

    @classmethod
    def on_panorama(
        cls, name: str, media_type: str, suffix: str, draw: PanoramaDrawer, help: str, **fields: object
    ) -> OutputFormat:
        """A format that ``needs_panorama``: its writer is ``draw(layout, source.pixels())``."""
        return cls(name, media_type, suffix, _OnPanorama(draw), help, needs_panorama=True, **fields)  # type: ignore[arg-type]

    def render(self, layout: Layout, source: OutputSource) -> bytes:
        """The file's content as bytes."""
        content = self.write(layout, source)
        return content.encode("utf-8") if isinstance(content, str) else content

    def check_path(self, path: PurePath, option: str) -> None:
        """A file named ``path`` for this format must end in its suffix (any case).

        Raises:
            InvalidParameterError: another suffix, naming the option, the format and the one it needs.
        """
        wanted = "." + self.suffix.rsplit(".", 1)[-1]  # of ".plan.svg", ".svg"; of ".glb", itself
        if path.suffix.lower() != wanted:
            raise InvalidParameterError(
                f"{option} {path}: the {self.name} output is {self.media_type}, its name must end in {wanted}"
                f" (got {path.suffix or 'no suffix'})"
            )
