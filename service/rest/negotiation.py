"""Which output ``POST /layout`` answers with: the ``format`` form field, else the ``Accept`` header.

The formats are the records of ``seg2reg.service.outputs.OUTPUT_FORMATS`` (each its ``name``,
``media_type`` and writer); the default answer, ``json``, is ``LayoutResponse``.

``Accept`` follows RFC 9110 §12.5.1: media ranges with ``q`` weights; the acceptable format of
highest weight wins, ties going to the registry's order (so ``*/*`` and a missing header give JSON,
``image/*`` the overlay). A format that is not ``negotiable`` (HorizonNet's JSON, which shares its
media type with ours) is reached through the ``format`` field only. Nothing acceptable →
``NotAcceptableError`` (406).
"""

from __future__ import annotations

from pathlib import PurePath
from typing import Literal, Optional

from seg2reg.service.core.errors import NotAcceptableError
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs import OUTPUT_FORMATS, OutputFormat, OutputSource
from seg2reg.service.runtime.image_formats import header_size
from seg2reg.service.runtime.image_io import ImageLimits, read_image

OUTPUT_NAMES: tuple[str, ...] = tuple(OUTPUT_FORMATS)
OutputName = Literal[OUTPUT_NAMES]  # type: ignore[valid-type]
"""The ``format`` field's values, the registry's names."""


def choose_output(accept: Optional[str], format_name: Optional[str]) -> OutputFormat:
    """The format a request asks for (``format`` wins over ``Accept``); raises ``NotAcceptableError``."""
    if format_name is not None:
        return OUTPUT_FORMATS.lookup(format_name)
    ranges = _media_ranges(accept or "*/*")
    best: Optional[tuple[float, OutputFormat]] = None
    for output in (f for f in OUTPUT_FORMATS.values() if f.negotiable):
        weight = max((q for media_range, q in ranges if _matches(media_range, output.media_type)), default=0.0)
        if weight > 0 and (best is None or weight > best[0]):
            best = (weight, output)
    if best is None:
        offered = ", ".join(f.media_type for f in OUTPUT_FORMATS.values() if f.negotiable)
        raise NotAcceptableError(f"none of the accepted media types ({accept}) is offered; offered: {offered}")
    return best[1]


def render_output(
    output: OutputFormat, layout: Layout, image: bytes, limits: ImageLimits, filename: Optional[str] = None
) -> bytes:
    """The body of ``output`` of ``layout``, made from the uploaded ``image`` file (decoded again at
    its own resolution where the format needs the panorama; its header gives the size where it
    needs that) and its ``filename`` (the plan's title)."""
    source = OutputSource(
        panorama=read_image(image, limits) if output.needs_panorama else None,
        size=header_size(image) if output.needs_size else None,
        title=PurePath(filename).name if filename else None,
    )
    return output.render(layout, source)


def _media_ranges(accept: str) -> list[tuple[str, float]]:
    """``Accept`` → [(lower-case media range, q)], a malformed ``q`` counting as 1."""
    ranges = []
    for part in accept.split(","):
        media_range, *parameters = (piece.strip() for piece in part.split(";"))
        if not media_range:
            continue
        q = 1.0
        for parameter in parameters:
            key, _, value = parameter.partition("=")
            if key.strip().lower() == "q":
                try:
                    q = min(max(float(value), 0.0), 1.0)
                except ValueError:
                    q = 1.0
        ranges.append((media_range.lower(), q))
    return ranges


def _matches(media_range: str, media_type: str) -> bool:
    kind, _, subtype = media_range.partition("/")
    offered_kind, _, offered_subtype = media_type.partition("/")
    return kind == "*" or (kind == offered_kind and subtype in ("*", offered_subtype))
