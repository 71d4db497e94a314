"""Files a person can use, made from a ``Layout``: NumPy/OpenCV in, bytes or text out.

One module per output, each torch-free and importable without its optional libraries, each
defining its ``OutputFormat`` record (``record``: media type, file suffix, writer, whether it needs
the panorama, its extra), registered in ``OUTPUT_FORMATS`` below: the REST service answers with
one (``seg2reg.service.rest.negotiation``), the CLI writes them (``seg2reg predict``), the same bytes:

``layout_json``
    seg2reg's layout document, ``document.LayoutResponse`` (JSON).

``overlay``
    the floor and ceiling boundaries and the visible wall corners drawn on the panorama (PNG).
``plan_svg``
    a top view in metres: wall lengths, area, height, camera, scale bar, the panorama's
    centre direction (SVG text).
``mesh``
    floor, ceiling and walls textured with the panorama (glTF 2.0 binary, ``.glb``); needs
    the ``mesh`` extra (``pip install "seg2reg[mesh]"``).
``horizonnet_json``
    HorizonNet's inference JSON (``{"z0", "z1", "uv"}``) and its ``label_cor`` corner text.

Every writer takes the ``seg2reg.service.core.layout.Layout`` in metres (camera at the origin,
paper frame of ``seg2reg.service.core.geometry.equirect``) and, where it needs one, the input
panorama as (H, W, 3) uint8 RGB at its own resolution.
"""

from __future__ import annotations

from seg2reg.service.core.errors import NotAcceptableError
from seg2reg.service.core.registry import Registry
from seg2reg.service.outputs import horizonnet_json, layout_json, mesh, overlay, plan_svg
from seg2reg.service.outputs.record import OutputFormat, OutputSource

OUTPUT_FORMATS: Registry[OutputFormat] = Registry(
    "format",
    (layout_json.FORMAT, overlay.FORMAT, plan_svg.FORMAT, mesh.FORMAT, horizonnet_json.FORMAT),
    NotAcceptableError,
)
"""The registry, in the order ``Accept`` breaks ties in (``negotiation``)."""

_PICTURE_SUFFIXES = tuple(
    output.suffix.lower() for output in OUTPUT_FORMATS.values() if output.media_type.startswith("image/")
)


def is_written_picture(name: str) -> bool:
    """Whether a file name is one a picture format of the registry gives (``room.overlay.png``): an
    image seg2reg drew, which folders of panoramas leave out on a second run."""
    return name.lower().endswith(_PICTURE_SUFFIXES)


__all__ = ["OUTPUT_FORMATS", "OutputFormat", "OutputSource", "is_written_picture"]
