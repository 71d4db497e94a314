"""The service's pages: the web page at ``/`` and the API docs at ``/docs``, both without a CDN.

* ``/`` is ``service/rest/web/index.html`` with its scripts and style under ``/static/web/``: choose or
  drop a panorama, and one ``POST /layout`` (JSON) gives the layout, which the editor
  (``editor.js``) draws on the panorama and as a plan, both SVG, with the ceiling and floor lines
  projected client-side in ``equirect``'s convention (``geometry.js``, tested against it). Corners
  are dragged on either view, added on a wall, deleted; the ceiling line sets the height; Manhattan
  snapping, undo and redo; the confidence, the warnings and the doubtful walls (``wall_confidence``
  below 0.5) are shown. Exports post the edited layout to ``POST /layout/export``
  (``seg2reg.service.rest.edit_routes``), so they are the files ``predict`` writes. With ``?review=<name>``
  the panorama comes from the review queue (``seg2reg.service.rest.review``) and "Save label" stores
  ``<stem>.edited.json`` there. Plain ES modules, no library, no CDN (about 9 KB gzipped).
* ``/docs`` is FastAPI's Swagger UI page with its JavaScript and CSS served from
  ``service/rest/swagger_ui/`` (``/static/swagger-ui/``), so it works offline: swagger-ui-dist 5.36.0
  from the npm registry (``npm pack swagger-ui-dist@5.36.0``; its bundle, CSS, favicon, LICENSE,
  NOTICE and the bundle's third-party licences), which reads the OpenAPI 3.1 FastAPI serves (the
  ``swagger-ui-bundle`` package's 4.15 could not: "Unable to render this definition"). It is
  loaded by ``/docs`` only (1.8 MB, 475 KB gzipped). ReDoc, which FastAPI would load from a CDN,
  is off.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles

WEB_DIR = Path(__file__).resolve().parent / "web"
"""The web page's files (``index.html``, ``app.js``, ``style.css``), shipped as package data."""

SWAGGER_UI_DIR = Path(__file__).resolve().parent / "swagger_ui"
"""swagger-ui-dist 5.36.0 (Apache-2.0, ``LICENSE`` and ``NOTICE`` beside it), shipped as package data."""

SWAGGER_UI_URL = "/static/swagger-ui"
WEB_URL = "/static/web"


def add_pages(app: FastAPI) -> None:
    """Mount the static files and add ``GET /`` and ``GET /docs`` (neither in the OpenAPI schema)."""
    app.mount(SWAGGER_UI_URL, StaticFiles(directory=SWAGGER_UI_DIR), name="swagger-ui")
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
