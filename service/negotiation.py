"""Which output ``POST /layout`` answers with: the ``format`` form field, else the ``Accept`` header.

=============  =====================  ===============================================
``format``     media type             the body
=============  =====================  ===============================================
``json``       ``application/json``   ``LayoutResponse`` (the default)
``overlay``    ``image/png``          boundaries and corners on the panorama, its own size
``plan``       ``image/svg+xml``      the floor plan from above, wall lengths in metres
``mesh``       ``model/gltf-binary``  glTF 2.0 binary of floor, ceiling and walls, textured
``horizonnet`` ``application/json``   HorizonNet's ``{"z0", "z1", "uv"}`` document
=============  =====================  ===============================================

``Accept`` follows RFC 9110 §12.5.1: media ranges with ``q`` weights; the acceptable format of
highest weight wins, ties going to the table's order (so ``*/*`` and a missing header give JSON,
``image/*`` the overlay). HorizonNet's JSON shares its media type with ours, so only the
``format`` field asks for it. Nothing acceptable → ``NotAcceptableError`` (406).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Optional, get_args

from seg2reg.service.errors import NotAcceptableError
from seg2reg.service.image_io import ImageLimits, header_size, read_image
from seg2reg.service.layout import Layout
from seg2reg.service.outputs.horizonnet import inference_json
from seg2reg.service.outputs.mesh import layout_mesh_glb
from seg2reg.service.outputs.overlay import overlay_png
from seg2reg.service.outputs.plan_svg import plan_svg

OutputName = Literal["json", "overlay", "plan", "mesh", "horizonnet"]
OUTPUT_NAMES: tuple[str, ...] = get_args(OutputName)


@dataclass(frozen=True)
class OutputFormat:
    """One answer format: its ``format`` name, media type, whether ``Accept`` can ask for it, and
    whether it needs the panorama at its own resolution (the overlay draws on it, the mesh is
    textured from it) rather than at the network's."""

    name: OutputName
    media_type: str
    negotiable: bool
    needs_panorama: bool


OUTPUT_FORMATS: dict[str, OutputFormat] = {
    "json": OutputFormat("json", "application/json", negotiable=True, needs_panorama=False),
    "overlay": OutputFormat("overlay", "image/png", negotiable=True, needs_panorama=True),
    "plan": OutputFormat("plan", "image/svg+xml", negotiable=True, needs_panorama=False),
    "mesh": OutputFormat("mesh", "model/gltf-binary", negotiable=True, needs_panorama=True),
    "horizonnet": OutputFormat("horizonnet", "application/json", negotiable=False, needs_panorama=False),
}


def choose_output(accept: Optional[str], format_name: Optional[str]) -> OutputFormat:
    """The format a request asks for (``format`` wins over ``Accept``); raises ``NotAcceptableError``."""
    if format_name is not None:
        if format_name not in OUTPUT_FORMATS:
            raise NotAcceptableError(f"unknown format {format_name!r}; choose one of {', '.join(OUTPUT_NAMES)}")
        return OUTPUT_FORMATS[format_name]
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


def render_output(output: OutputFormat, layout: Layout, image: bytes, limits: ImageLimits) -> bytes:
    """The body of a non-JSON ``output`` of ``layout``, made from the uploaded ``image`` file
    (decoded again at its own resolution for the overlay and the mesh; its header gives the size
    HorizonNet's pixel coordinates refer to)."""
    if output.name == "plan":
        return plan_svg(layout).encode()
    if output.name == "horizonnet":
        width, height = header_size(image)
        return inference_json(layout, width, height).encode()
    if output.name not in ("overlay", "mesh"):
        raise ValueError(f"{output.name} is not a rendered output")
    panorama = read_image(image, limits)
    return overlay_png(layout, panorama) if output.name == "overlay" else layout_mesh_glb(layout, panorama)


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
