"""The REST routes (``POST /layout``, ``GET /healthz``) as an ``APIRouter`` with dependencies.

Each route gets what it needs through FastAPI dependencies, which tests replace with
``app.dependency_overrides``:

* ``get_settings_dependency`` → the app's ``ServiceSettings``;
* ``get_predictor`` → the loaded ``LayoutPredictor`` (``ModelNotReadyError`` when none);
* ``layout_options`` → the request's ``LayoutOptions``, from the form fields, with the
  settings' defaults for those the client left out.
"""

from __future__ import annotations

from typing import Annotated, Optional

from fastapi import APIRouter, Depends, File, Form, Request, UploadFile
from fastapi.responses import JSONResponse

from seg2reg.service.errors import ImageTooLargeError, ModelNotReadyError
from seg2reg.service.options import DEFAULT_CAMERA_HEIGHT_M, DEFAULT_SIMPLIFY_M, LayoutOptions, PlanSource
from seg2reg.service.predictor import LayoutPredictor
from seg2reg.service.schemas import ErrorResponse, HealthResponse, LayoutResponse, ModelInfo
from seg2reg.service.settings import ServiceSettings

ERROR_RESPONSES = {status: {"model": ErrorResponse} for status in (413, 422, 500, 503)}

router = APIRouter()


def get_settings_dependency(request: Request) -> ServiceSettings:
    """The settings the app was built with."""
    return request.app.state.settings


def get_predictor(request: Request) -> LayoutPredictor:
    """The loaded predictor; ``ModelNotReadyError`` (503) when the service has none."""
    predictor: Optional[LayoutPredictor] = request.app.state.predictor
    if predictor is None:
        raise ModelNotReadyError(f"no model loaded: {request.app.state.model_problem}")
    return predictor


def layout_options(
    settings: Annotated[ServiceSettings, Depends(get_settings_dependency)],
    camera_height: Annotated[
        float, Form(allow_inf_nan=False, description="camera-to-floor distance, metres (0.2–10)")
    ] = DEFAULT_CAMERA_HEIGHT_M,
    secondary: Annotated[Optional[bool], Form(description="render secondary cameras")] = None,
    plan_source: Annotated[
        Optional[PlanSource],
        Form(description="trace the floor plan from the ceiling line or the floor line (the paper's)"),
    ] = None,
    include_primary: Annotated[bool, Form(description="add the primary-camera polygon")] = False,
    simplify: Annotated[
        float, Form(allow_inf_nan=False, description="polygon simplification tolerance, metres (0–1; 0: off)")
    ] = DEFAULT_SIMPLIFY_M,
) -> LayoutOptions:
    """The ``LayoutOptions`` of one request (validated there: out-of-range values are 422)."""
    return settings.layout_options().replace(
        camera_height_m=camera_height,
        secondary=settings.secondary if secondary is None else secondary,
        plan_source=settings.plan_source if plan_source is None else plan_source,
        include_primary=include_primary,
        simplify_m=simplify,
    )


@router.get("/healthz", response_model=HealthResponse, responses={503: {"model": HealthResponse}})
def healthz(request: Request) -> JSONResponse:
    """200 ``ok`` with the model when one is loaded, else 503 ``model_not_ready``."""
    predictor: Optional[LayoutPredictor] = request.app.state.predictor
    if predictor is None:
        health = HealthResponse(status="model_not_ready", message=request.app.state.model_problem)
        return JSONResponse(health.model_dump(), status_code=503)
    health = HealthResponse(status="ok", model=ModelInfo.from_metadata(predictor.metadata))
    return JSONResponse(health.model_dump())


@router.post("/layout", response_model=LayoutResponse, responses=ERROR_RESPONSES)
def post_layout(
    image: Annotated[UploadFile, File(description="equirectangular panorama, 2:1")],
    predictor: Annotated[LayoutPredictor, Depends(get_predictor)],
    options: Annotated[LayoutOptions, Depends(layout_options)],
    settings: Annotated[ServiceSettings, Depends(get_settings_dependency)],
) -> LayoutResponse:
    """Room layout of the uploaded panorama (metres, camera at the origin)."""
    if image.size is not None and image.size > settings.max_upload_bytes:
        raise ImageTooLargeError(f"upload of {image.size} bytes exceeds the limit of {settings.max_upload_bytes}")
    data = image.file.read(settings.max_upload_bytes + 1)
    layout = predictor.predict(data, options)
    model = ModelInfo.from_metadata(predictor.metadata)
    return LayoutResponse.from_layout(layout, model, include_primary=options.include_primary)
