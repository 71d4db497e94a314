"""The review queue: a folder of panoramas with the layouts ``seg2reg predict --out-dir`` wrote for
them, served for correction (``seg2reg serve --review DIR``; off unless asked for).

The folder holds ``<stem>.<jpg|jpeg|png|webp>`` with ``<stem>.json`` beside it (``predict DIR
--recursive --out-dir DIR``), at any depth: a subfolder per room, as ``seg2reg finetune`` groups
them, is one queue, each panorama named by its path below the folder (``kitchen/pano.jpg``). A
panorama without its layout JSON is not listed, nor is an overlay an earlier run drew
(``<stem>.overlay.png``) or a link leading out of the folder. Routes (``add_review``):

* ``GET /review``: the queue page (``web/review.html``), lowest confidence first; a row opens the
  editor at ``/?review=<image name>``.
* ``GET /review/api/items``: the queue as JSON, sorted by the layout's ``confidence`` (its
  ``plane_agreement`` when the JSON has none; 0 when neither), lowest first.
* ``GET /review/api/items/{name}/image`` and ``…/layout``: the panorama, and its layout (the saved
  edit when there is one, else the prediction), checked as an edit is (422 ``invalid_layout`` naming
  the file when the editor could not open it; the queue lists such an item with the problem).
  None of the queue's answers may be cached: a reopened item shows the file as it is now.
* ``POST /review/api/items/{name}/edited``: a layout JSON body, validated as ``POST /layout/export``
  validates it (``seg2reg.service.outputs.edits``), written atomically to ``<stem>.edited.json`` beside the
  image (the label ``seg2reg.data.labelled`` prefers). The prediction ``<stem>.json`` is never
  written.

``{name}`` is looked up among the listed names, never joined to a path, so nothing outside the
folder can be read or written (404 ``not_found`` for any other name).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from fastapi import APIRouter, Depends, FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from pydantic import ValidationError
from starlette.exceptions import HTTPException

from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.json_text import parse_json
from seg2reg.service.outputs import is_written_picture
from seg2reg.service.outputs.document import ModelInfo
from seg2reg.service.outputs.edits import (
    MAX_DOCUMENT_BYTES,
    InvalidLayoutError,
    edited_document,
    edited_layout,
    parse_edited_layout,
)
from seg2reg.service.rest.api import require_api_key
from seg2reg.service.runtime.image_formats import format_suffixes

EDITED_SUFFIX = ".edited.json"
IMAGE_SUFFIXES = format_suffixes({"JPEG", "PNG", "WEBP"})
"""The panoramas of a review folder (those ``seg2reg.data.labelled`` trains on)."""
WEB_DIR = Path(__file__).resolve().parent / "web"


@dataclass(frozen=True)
class ReviewItem:
    """One panorama of the queue: its file, its predicted layout and where its edit goes."""

    name: str
    image: Path
    layout: Path
    edited: Path

    def current(self) -> Path:
        """The layout to open: the saved edit when there is one, else the prediction."""
        return self.edited if self.edited.is_file() else self.layout


def _read_layout(path: Path) -> tuple[Optional[dict[str, Any]], Optional[str]]:
    try:
        document = parse_json(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        return None, f"unreadable layout JSON: {exc}"
    return (document, None) if isinstance(document, dict) else (None, "the layout JSON is not an object")


def _openable_layout(path: Path) -> str:
    """The text of the layout file ``path``, checked as an edit is; ``InvalidLayoutError`` naming it."""
    try:
        text = path.read_text(encoding="utf-8")
        edited_layout(parse_edited_layout(text))
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidLayoutError(f"{path.name} is unreadable: {exc}") from exc
    except InvalidLayoutError as exc:
        raise InvalidLayoutError(f"{path.name} is no layout the editor can open: {exc.message}") from exc
    return text


def _number(document: Optional[dict[str, Any]], key: str) -> Optional[float]:
    """``document[key]`` when it is a finite number, else None (a hand-edited file may hold anything)."""
    value = None if document is None else document.get(key)
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def _score(document: Optional[dict[str, Any]]) -> float:
    """The sort key: confidence, else plane agreement, else 0 (an unknown is checked first)."""
    for key in ("confidence", "plane_agreement"):
        value = _number(document, key)
        if value is not None:
            return value
    return 0.0


def _warning_codes(document: Optional[dict[str, Any]]) -> tuple[list[str], Optional[str]]:
    """The codes of the layout's warnings, and a problem when they are not seg2reg's warning objects."""
    warnings = [] if document is None else document.get("warnings", [])
    if not isinstance(warnings, list):
        return [], "the layout JSON's warnings are not a list"
    codes = [w["code"] for w in warnings if isinstance(w, dict) and isinstance(w.get("code"), str)]
    return codes, None if len(codes) == len(warnings) else "a warning of the layout JSON has no code"


class ReviewFolder:
    """The queue of one folder, rescanned on every request (files may come and go)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root).resolve()
        if not self.root.is_dir():
            raise InvalidParameterError(f"{root}: review folder not found")

    def items(self) -> dict[str, ReviewItem]:
        """The listed panoramas by their path below the folder, ``room/pano.jpg`` (module docstring)."""
        found = {}
        for image in sorted(self.root.rglob("*")):
            if image.suffix.lower() not in IMAGE_SUFFIXES or is_written_picture(image.name) or not image.is_file():
                continue
            layout, edited = image.with_suffix(".json"), image.with_name(image.stem + EDITED_SUFFIX)
            if self._inside(image) and self._inside(layout) and layout.is_file():
                name = image.relative_to(self.root).as_posix()
                found[name] = ReviewItem(name, image, layout, edited)
        return found

    def _inside(self, path: Path) -> bool:
        """``path`` itself, its links followed, lies in the folder (a link leading out is not listed)."""
        return path.resolve().is_relative_to(self.root) and path.resolve().parent == path.parent.resolve()

    def item(self, name: str) -> ReviewItem:
        """The listed panorama ``name``; 404 for any other name."""
        item = self.items().get(name)
        if item is None:
            raise HTTPException(404, f"no panorama {name!r} in the review folder")
        return item

    def current_layout(self, name: str) -> str:
        """The text of the item's layout to open (``ReviewItem.current``), checked as an edit would be:
        ``InvalidLayoutError`` (422) naming the file when it is no layout the editor can open."""
        return _openable_layout(self.item(name).current())

    @staticmethod
    def _edit_problem(item: ReviewItem) -> Optional[str]:
        """Why the item's saved edit cannot be opened, or None (no edit, or a good one)."""
        if not item.edited.is_file():
            return None
        try:
            _openable_layout(item.edited)
        except InvalidLayoutError as exc:
            return exc.message
        return None

    def queue(self) -> list[dict[str, Any]]:
        """Every item's summary, lowest confidence first (ties by name)."""
        rows = []
        for item in self.items().values():
            document, problem = _read_layout(item.layout)
            codes, warnings_problem = _warning_codes(document)
            corners = _number(document, "num_corners")
            rows.append(
                {
                    "name": item.name,
                    "confidence": _number(document, "confidence"),
                    "plane_agreement": _number(document, "plane_agreement"),
                    "score": _score(document),
                    "area_m2": _number(document, "area_m2"),
                    "num_corners": None if corners is None else int(corners),
                    "warnings": codes,
                    "edited": item.edited.is_file(),
                    "problem": problem or warnings_problem or self._edit_problem(item),
                }
            )
        return sorted(rows, key=lambda row: (row["score"], row["name"]))

    def save(self, name: str, text: str) -> tuple[ReviewItem, dict[str, Any]]:
        """Validate the edited layout ``text`` and write it to the item's ``<stem>.edited.json``."""
        item = self.item(name)
        if any(item.edited == other.layout for other in self.items().values()):
            raise InvalidParameterError(f"{item.edited.name} is another panorama's prediction; it is not overwritten")
        edit = parse_edited_layout(text)
        model = edit.model
        if model is None:
            predicted, _ = _read_layout(item.layout)
            model = _predicted_model(predicted)
        if model is None:
            raise InvalidParameterError("the edited layout names no model, nor does its prediction")
        document = edited_document(edited_layout(edit), model)
        write_atomically(item.edited, json.dumps(document, ensure_ascii=False) + "\n")
        return item, document


def _folder(request: Request) -> ReviewFolder:
    return request.app.state.review


router = APIRouter(prefix="/review", include_in_schema=False)
KEYED = [Depends(require_api_key)]
"""The queue's data needs the service's API key when it has one; the page itself does not."""


@router.get("")
def review_page() -> FileResponse:
    return FileResponse(WEB_DIR / "review.html", media_type="text/html")


NOT_CACHED = {"Cache-Control": "no-store"}
"""The queue's files change under the page (a save, an edit by hand): a browser must never reuse one."""


@router.get("/api/items", dependencies=KEYED)
def review_items(folder: ReviewFolder = Depends(_folder)) -> JSONResponse:
    return JSONResponse({"items": folder.queue()}, headers=NOT_CACHED)


@router.get("/api/items/{name:path}/image", dependencies=KEYED)
def review_image(name: str, folder: ReviewFolder = Depends(_folder)) -> FileResponse:
    return FileResponse(folder.item(name).image, headers=NOT_CACHED)


@router.get("/api/items/{name:path}/layout", dependencies=KEYED)
def review_layout(name: str, folder: ReviewFolder = Depends(_folder)) -> Response:
    return Response(folder.current_layout(name), media_type="application/json", headers=NOT_CACHED)


@router.post("/api/items/{name:path}/edited", dependencies=KEYED)
async def review_save(name: str, request: Request, folder: ReviewFolder = Depends(_folder)) -> JSONResponse:
    body = await request.body()
    if len(body) > MAX_DOCUMENT_BYTES:
        raise InvalidParameterError(f"the layout document exceeds {MAX_DOCUMENT_BYTES} bytes")
    item, document = folder.save(name, body.decode("utf-8", errors="replace"))
    return JSONResponse({"saved": item.edited.name, "layout": document})


def add_review(app: FastAPI, root: Path) -> None:
    """Serve the review queue of folder ``root`` on ``app`` (``InvalidParameterError`` without it)."""
    app.state.review = ReviewFolder(root)
    app.include_router(router)


def _predicted_model(predicted: Optional[dict[str, Any]]) -> Optional[ModelInfo]:
    """The model the prediction names, None when it names none or not as seg2reg writes it."""
    try:
        return ModelInfo.model_validate(predicted["model"]) if predicted and "model" in predicted else None
    except ValidationError:
        return None
