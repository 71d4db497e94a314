"""``POST /layout/export``: an edited layout rendered by the writers ``seg2reg predict`` uses.

The form carries ``layout`` (seg2reg's layout JSON as text, validated by ``seg2reg.service.outputs.edits``),
``format`` and, for the outputs drawn on or measured from the panorama, ``image``:

==============  ==============================  ==================================  =========
``format``      media type                      the body (the file ``predict`` writes)  ``image``
==============  ==============================  ==================================  =========
``json``        ``application/json``            the edited label, ``"source": "edited"``   no
``plan``        ``image/svg+xml``               ``<stem>.plan.svg``                  no
``overlay``     ``image/png``                   ``<stem>.overlay.png``               yes
``mesh``        ``model/gltf-binary``           ``<stem>.glb``                       yes
``horizonnet``  ``application/json``            ``--format horizonnet``'s JSON       yes (its size)
``label_cor``   ``text/plain``                  ``label_cor/<stem>.txt``             yes (its size)
==============  ==============================  ==================================  =========

No network runs; rendering takes a place in the service's admission like ``POST /layout`` (the
panorama decoded at its own resolution counts against the memory budget). Errors: 422
``invalid_layout`` for a layout that is not a room, 422 ``invalid_parameter`` for a missing image
or an unknown form field, 413/422 for the image as ``POST /layout``.
"""

from __future__ import annotations

import json
from typing import Annotated, Literal, Optional

from fastapi import APIRouter, Depends, File, Form, Request, UploadFile
from fastapi.responses import Response

from seg2reg.service.core.errors import ImageTooLargeError, InvalidParameterError
from seg2reg.service.core.layout import Layout
from seg2reg.service.outputs import OUTPUT_FORMATS
from seg2reg.service.outputs.document import ModelInfo
from seg2reg.service.outputs.edits import edited_document, edited_layout, parse_edited_layout
from seg2reg.service.outputs.horizonnet_json import label_cor_text
from seg2reg.service.rest.api import (
    ERROR_RESPONSES,
    check_form_fields,
    get_settings_dependency,
    no_query_parameters,
    require_api_key,
)
from seg2reg.service.rest.negotiation import render_output
from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.runtime.image_formats import header_size
from seg2reg.service.runtime.image_io import ImageLimits, decoded_bytes

ExportName = Literal["json", "plan", "overlay", "mesh", "horizonnet", "label_cor"]
MEDIA_TYPES = {
    "json": "application/json",
    "plan": "image/svg+xml",
    "overlay": "image/png",
    "mesh": "model/gltf-binary",
    "horizonnet": "application/json",
    "label_cor": "text/plain; charset=utf-8",
}
NEEDS_IMAGE = frozenset({"overlay", "mesh", "horizonnet", "label_cor"})
EXPORT_FIELDS = frozenset({"layout", "image", "format"})

router = APIRouter()


async def known_export_fields(request: Request) -> None:
    """422 for a form field the export does not know, or one given twice."""
    check_form_fields(await request.form(), EXPORT_FIELDS)


def _model_info(request: Request, posted: Optional[ModelInfo]) -> ModelInfo:
    """The posted layout's model, else the service's; a document needs one."""
    if posted is not None:
        return posted
    predictor = request.app.state.predictor
    if predictor is None:
        raise InvalidParameterError("the layout names no model and the service has none loaded")
    return ModelInfo.from_metadata(predictor.metadata)


def render_export(name: str, layout: Layout, model: ModelInfo, image: Optional[bytes], limits: ImageLimits) -> bytes:
    """The body of export ``name`` of ``layout`` (``image``: the uploaded panorama file, or None)."""
    if name == "json":
        return (json.dumps(edited_document(layout, model), ensure_ascii=False) + "\n").encode()
    if name in NEEDS_IMAGE and image is None:
        raise InvalidParameterError(f"format {name} needs the panorama: post it as the image field")
    if name == "label_cor":
        width, height = header_size(image, formats=limits.formats)
        return label_cor_text(layout, width, height).encode()
    return render_output(OUTPUT_FORMATS[name], layout, image or b"", limits)


@router.post(
    "/layout/export",
    responses={
        **ERROR_RESPONSES,
        200: {"description": "the edited layout in the asked format", "content": {t: {} for t in MEDIA_TYPES.values()}},
    },
    dependencies=[Depends(require_api_key), Depends(no_query_parameters), Depends(known_export_fields)],
)
async def export_layout(
    request: Request,
    layout: Annotated[str, Form(description="seg2reg's layout JSON, edited (text)")],
    settings: Annotated[ServiceSettings, Depends(get_settings_dependency)],
    format: Annotated[ExportName, Form(description="json, plan, overlay, mesh, horizonnet or label_cor")] = "json",
    image: Annotated[Optional[UploadFile], File(description="the panorama the layout was made from")] = None,
) -> Response:
    """An edited layout (its corners or height changed by a person) as the same files a prediction
    gives: the label JSON, the plan SVG, the overlay PNG, the GLB mesh, HorizonNet's JSON or label_cor."""
    edit = parse_edited_layout(layout)
    room = edited_layout(edit)
    model = _model_info(request, edit.model)
    limits = ImageLimits(settings.max_upload_bytes, settings.max_pixels, settings.aspect_tolerance)
    data: Optional[bytes] = None
    cost = 0
    if image is not None and format in NEEDS_IMAGE:
        if image.size is not None and image.size > settings.max_upload_bytes:
            raise ImageTooLargeError(f"upload of {image.size} bytes exceeds the limit of {settings.max_upload_bytes}")
        data = await image.read(settings.max_upload_bytes + 1)
        decoding = decoded_bytes(data, limits)  # the service's formats, byte and pixel caps, for every format
        cost = decoding if format in ("overlay", "mesh") else 0
    admission = request.app.state.admission
    async with admission.slot(cost):
        body = await admission.run(render_export, format, room, model, data, limits)
    return Response(body, media_type=MEDIA_TYPES[format])
