"""The service's pages: the web page at ``/`` and the API docs at ``/docs``, both without a CDN.

* ``/`` is ``service/web/index.html`` with its script and style under ``/static/web/``: choose
  or drop a panorama, set the camera height, and see the overlay, the floor plan and the
  numbers, with a download of each output format. It only calls ``POST /layout``.
* ``/docs`` is FastAPI's Swagger UI page with its JavaScript and CSS served from the installed
  ``swagger-ui-bundle`` package (``/static/swagger-ui/``), so it works offline. ReDoc, which
  FastAPI would load from a CDN, is off.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles
from swagger_ui_bundle import swagger_ui_path

WEB_DIR = Path(__file__).resolve().parent / "web"
"""The web page's files (``index.html``, ``app.js``, ``style.css``), shipped as package data."""

SWAGGER_UI_URL = "/static/swagger-ui"
WEB_URL = "/static/web"


def add_pages(app: FastAPI) -> None:
    """Mount the static files and add ``GET /`` and ``GET /docs`` (neither in the OpenAPI schema)."""
    app.mount(SWAGGER_UI_URL, StaticFiles(directory=swagger_ui_path), name="swagger-ui")
    app.mount(WEB_URL, StaticFiles(directory=WEB_DIR), name="web")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(WEB_DIR / "index.html", media_type="text/html")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title=f"{app.title} API",
            swagger_js_url=f"{SWAGGER_UI_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{SWAGGER_UI_URL}/swagger-ui.css",
            swagger_favicon_url=f"{SWAGGER_UI_URL}/favicon-32x32.png",
        )
