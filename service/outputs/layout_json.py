"""The layout JSON: ``seg2reg.service.outputs.document.LayoutResponse``, the document ``POST /layout`` returns."""

from __future__ import annotations

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs.document import LayoutResponse
from seg2reg.service.outputs.record import OutputFormat, OutputSource


def layout_json(layout: Layout, source: OutputSource) -> str:
    """``LayoutResponse`` of ``layout`` and ``source.model`` as JSON text, newline-terminated.

    Raises:
        InvalidParameterError: ``source`` names no model.
    """
    if source.model is None:
        raise InvalidParameterError("the layout JSON names its model: give OutputSource.model")
    document = LayoutResponse.from_layout(layout, source.model, include_primary=source.include_primary)
    return document.model_dump_json() + "\n"


FORMAT = OutputFormat("json", "application/json", ".json", layout_json, "seg2reg's layout document", document=True)
