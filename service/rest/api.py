"""The REST routes (``POST /layout``, ``GET /healthz``, ``GET /readyz``) as an ``APIRouter``.

Each route gets what it needs through FastAPI dependencies, which tests replace with
``app.dependency_overrides``:

* ``get_settings_dependency`` → the app's ``ServiceSettings``;
* ``get_predictor`` → the loaded ``LayoutPredictor`` (``ModelNotReadyError`` when none);
* ``layout_options`` → the request's ``LayoutOptions``, from the form fields, with the
  settings' defaults for those the client left out;
* ``require_api_key`` → 401 unless ``X-API-Key`` matches ``SEG2REG_API_KEY`` (when it is set);
* ``no_query_parameters`` → 422 for a query string (the options are form fields).
* ``known_form_fields`` → 422 for a form field ``POST /layout`` does not know, or a second image.

``POST /layout`` passes admission (``seg2reg.service.rest.admission``) before anything heavy runs: the
image header gives the decoded size, which must fit the memory budget, and the request must
find a place among the running and queued inferences, else 503 ``overloaded``. The inference runs
in one of the app's worker processes (``seg2reg.service.rest.workers``) or, with
``SEG2REG_INFERENCE=threads``, on the inference thread itself.
"""

from __future__ import annotations

import hmac
import logging
from collections.abc import Callable
from functools import partial
from typing import Annotated, Optional

from fastapi import APIRouter, Depends, File, Form, Header, Request, UploadFile
from fastapi.responses import JSONResponse, Response
from starlette.datastructures import FormData

from seg2reg.service.core.errors import (
    ImageTooLargeError,
    InvalidModelError,
    InvalidParameterError,
    ModelNotReadyError,
    Seg2RegError,
    UnauthorizedError,
)
from seg2reg.service.core.geometry.upright import TILT_THRESHOLD_DEG
from seg2reg.service.core.options import (
    CAMERA_HEIGHT_RANGE_M,
    DEFAULT_CAMERA_HEIGHT_M,
    DEFAULT_POLYGON,
    DEFAULT_SIMPLIFY_M,
    MAX_SIMPLIFY_M,
    AlignMode,
    LayoutOptions,
    PlanSource,
    PolygonKind,
)
from seg2reg.service.outputs import OUTPUT_FORMATS, OutputFormat
from seg2reg.service.outputs.document import LayoutResponse, ModelInfo
from seg2reg.service.rest.health import ModelHealth
from seg2reg.service.rest.negotiation import OutputName, choose_output, render_output
from seg2reg.service.rest.request_errors import check_form_values
from seg2reg.service.rest.result_cache import cache_key, result_cache
from seg2reg.service.rest.schemas import ErrorResponse, HealthResponse
from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.rest.workers import Answer, WorkerPool, compute_answer
from seg2reg.service.runtime.image_io import decoded_bytes
from seg2reg.service.runtime.predictor import LayoutPredictor

logger = logging.getLogger(__name__)

ERROR_RESPONSES = {status: {"model": ErrorResponse} for status in (401, 406, 413, 422, 500, 501, 503)}
LAYOUT_FIELDS = frozenset(
    {"image", "camera_height", "secondary", "plan_source", "include_primary", "simplify", "polygon", "align", "format"}
)
OUTPUT_RESPONSES = {
    200: {
        "description": "the layout in the negotiated format (JSON by default)",
        "content": {f.media_type: {} for f in OUTPUT_FORMATS.values() if f.media_type != "application/json"},
    }
}

router = APIRouter()


def get_settings_dependency(request: Request) -> ServiceSettings:
    """The settings the app was built with."""
    return request.app.state.settings


def get_predictor(request: Request) -> LayoutPredictor:
    """The loaded, warmed-up predictor; ``ModelNotReadyError`` (503) when the service has none."""
    predictor: Optional[LayoutPredictor] = request.app.state.predictor
    if predictor is None or not request.app.state.health.ready:
        raise ModelNotReadyError("no model is ready: the service could not load or run its model")
    return predictor


def require_api_key(
    settings: Annotated[ServiceSettings, Depends(get_settings_dependency)],
    x_api_key: Annotated[Optional[str], Header(description="the service's API key, when it has one")] = None,
) -> None:
    """Compare the key in constant time; no key configured lets every request through."""
    if settings.api_key is None:
        return
    expected = settings.api_key.get_secret_value().encode()
    if x_api_key is None or not hmac.compare_digest(x_api_key.encode(), expected):
        raise UnauthorizedError("a valid X-API-Key header is required")


def no_query_parameters(request: Request) -> None:
    """422 for a query string: the options are form fields, and one ignored would answer a request
    the client did not make (``?camera_height=2`` would be a layout at 1.6 m). Reads no body."""
    if request.query_params:
        names = ", ".join(sorted(set(request.query_params.keys())))
        raise InvalidParameterError(f"options go in form fields, not the query string (got {names})")


def check_form_fields(form: FormData, known: frozenset[str]) -> None:
    """422 for a field of ``form`` not in ``known``, or one given more than once (silently ignoring
    either would answer a request the client did not make)."""
    unknown = sorted(set(form.keys()) - known)
    if unknown:
        raise InvalidParameterError(f"unknown form fields: {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    repeated = sorted(key for key in set(form.keys()) if len(form.getlist(key)) > 1)
    if repeated:
        raise InvalidParameterError(f"form fields given more than once: {', '.join(repeated)}")


async def known_form_fields(request: Request) -> None:
    """422 for a body that is not a multipart form (its image could only be missing), an empty field,
    an image sent as text, an unknown field or a second ``image`` part."""
    content_type = request.headers.get("content-type", "")
    if not content_type.lower().startswith(("multipart/form-data", "application/x-www-form-urlencoded")):
        raise InvalidParameterError(
            "POST /layout takes a multipart/form-data upload (curl -F image=@pano.jpg); "
            f"this request's Content-Type is {content_type[:100] or 'missing'}"
        )
    form = await request.form()
    check_form_values(form)
    check_form_fields(form, LAYOUT_FIELDS)


def layout_options(
    settings: Annotated[ServiceSettings, Depends(get_settings_dependency)],
    camera_height: Annotated[
        float,
        Form(
            ge=CAMERA_HEIGHT_RANGE_M[0],
            le=CAMERA_HEIGHT_RANGE_M[1],
            allow_inf_nan=False,
            description="camera-to-floor distance, metres",
        ),
    ] = DEFAULT_CAMERA_HEIGHT_M,
    # Typed without None so that the schema does not promise a null, which a form cannot send; an
    # absent field still arrives as None, which means "the settings' default".
    secondary: Annotated[bool, Form(description="render secondary cameras (default: SEG2REG_SECONDARY)")] = None,  # type: ignore[assignment]
    plan_source: Annotated[
        PlanSource,
        Form(
            description="trace the floor plan from the ceiling line or the floor line (the paper's) "
            "(default: SEG2REG_PLAN_SOURCE)"
        ),
    ] = None,  # type: ignore[assignment]
    include_primary: Annotated[bool, Form(description="add the primary-camera polygon")] = False,
    simplify: Annotated[
        float,
        Form(
            ge=0.0,
            le=MAX_SIMPLIFY_M,
            allow_inf_nan=False,
            description="polygon simplification tolerance, metres (0: every rendered vertex)",
        ),
    ] = DEFAULT_SIMPLIFY_M,
    polygon: Annotated[
        PolygonKind,
        Form(description="walls: the room's corners, fitted with straight walls (default); raw: the rendered polygon"),
    ] = DEFAULT_POLYGON,
    align: Annotated[
        AlignMode,
        Form(
            description=f"level a tilted panorama first: auto (when the estimated tilt is trusted and over "
            f"{TILT_THRESHOLD_DEG:g}°), on (whenever the estimate is trusted), off (no estimate); the floor plan is "
            "then level (default: SEG2REG_ALIGN)"
        ),
    ] = None,  # type: ignore[assignment]
) -> LayoutOptions:
    """The ``LayoutOptions`` of one request (validated there: out-of-range values are 422)."""
    return LayoutOptions(
        camera_height_m=camera_height,
        secondary=settings.secondary if secondary is None else secondary,
        plan_source=settings.plan_source if plan_source is None else plan_source,
        include_primary=include_primary,
        simplify_m=simplify,
        polygon=polygon,
        test_time_views=settings.test_time_views,
        align=settings.align if align is None else align,
    )


@router.head("/healthz", include_in_schema=False)  # a load balancer's probe; the schema documents GET
@router.get("/healthz", response_model=HealthResponse)
def healthz(request: Request) -> HealthResponse:
    """Liveness: 200 while the process answers, with the model once one is ready."""
    predictor: Optional[LayoutPredictor] = request.app.state.predictor
    if predictor is None or not request.app.state.health.ready:
        return HealthResponse(status="model_not_ready", message="see /readyz")
    return HealthResponse(status="ok", model=ModelInfo.from_metadata(predictor.metadata))


@router.head("/readyz", include_in_schema=False)
@router.get("/readyz", response_model=HealthResponse, responses={503: {"model": HealthResponse}})
def readyz(request: Request) -> JSONResponse:
    """Readiness: 200 once the model passed its warm-up inference, 503 before that, without a
    model, or after ``SEG2REG_READY_AFTER_FAILURES`` model failures in a row."""
    predictor: Optional[LayoutPredictor] = request.app.state.predictor
    health = request.app.state.health
    if predictor is None or not health.ready:
        body = HealthResponse(status="model_not_ready", message=health.problem)
        return JSONResponse(body.model_dump(), status_code=503)
    return JSONResponse(HealthResponse(status="ok", model=ModelInfo.from_metadata(predictor.metadata)).model_dump())


def output_format(
    format: Annotated[
        OutputName,
        Form(
            description="answer format: "
            + ", ".join(f"{f.name} ({f.media_type})" for f in OUTPUT_FORMATS.values())
            + "; json by default: without it the Accept header chooses"
        ),
    ] = None,  # type: ignore[assignment]
    accept: Annotated[Optional[str], Header(include_in_schema=False)] = None,
) -> OutputFormat:
    """The request's answer format (``seg2reg.service.rest.negotiation``); 406 when none is acceptable."""
    return choose_output(accept, format)


@router.post(
    "/layout",
    response_model=LayoutResponse,
    responses={**ERROR_RESPONSES, **OUTPUT_RESPONSES},
    dependencies=[Depends(require_api_key), Depends(no_query_parameters), Depends(known_form_fields)],
)
async def post_layout(
    request: Request,
    image: Annotated[UploadFile, File(description="equirectangular panorama, 2:1, at least 64×128")],
    predictor: Annotated[LayoutPredictor, Depends(get_predictor)],
    options: Annotated[LayoutOptions, Depends(layout_options)],
    output: Annotated[OutputFormat, Depends(output_format)],
    settings: Annotated[ServiceSettings, Depends(get_settings_dependency)],
) -> Response:
    """Room layout of the uploaded panorama (metres, camera at the origin), as JSON or, by ``format``
    or ``Accept``, as an overlay PNG, a plan SVG, a GLB mesh or HorizonNet's JSON."""
    if image.size is not None and image.size > settings.max_upload_bytes:
        raise ImageTooLargeError(f"upload of {image.size} bytes exceeds the limit of {settings.max_upload_bytes}")
    data = await image.read(settings.max_upload_bytes + 1)
    cost = decoded_bytes(data, predictor.limits, predictor.metadata.input_height)
    if output.needs_panorama:
        cost += decoded_bytes(data, predictor.limits)
    admission = request.app.state.admission
    workers: Optional[WorkerPool] = request.app.state.workers
    if workers is not None and predictor is request.app.state.predictor:
        compute = partial(workers.answer, data, options, output, image.filename)
    else:  # threads, or a predictor a test put in place of the app's
        compute = partial(compute_answer, predictor, data, options, output, image.filename)

    async def infer() -> Answer:
        async with admission.slot(cost):
            return await admission.run(_answer, compute, request.app.state.health)

    # One inference per upload: its other formats render from the kept layout (``result_cache``).
    key = cache_key(data, options, (str(predictor.model_path), id(predictor)))
    (layout, body), computed = await result_cache(request.app.state).get_or_compute(key, infer)
    if not computed and output.name != "json":
        async with admission.slot(cost):
            body = await admission.run(render_output, output, layout, data, predictor.limits, image.filename)
    if body is not None:
        return Response(body, media_type=output.media_type)
    model = ModelInfo.from_metadata(predictor.metadata)
    document = LayoutResponse.from_layout(layout, model, include_primary=options.include_primary)
    return JSONResponse(document.model_dump(mode="json"))


def _answer(compute: Callable[[], Answer], health: ModelHealth) -> Answer:
    """On an inference thread: ``compute()``, here or in a worker process. Only the model's own
    failures count against readiness, not bad input nor the rendering of an output."""
    try:
        answer = compute()
    except Seg2RegError as exc:
        if isinstance(exc, InvalidModelError):
            health.failed()
        raise
    except Exception:
        health.failed()
        raise
    health.succeeded()
    return answer
