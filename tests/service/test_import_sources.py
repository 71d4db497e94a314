"""Names are imported from the module that defines them, and docstrings name that module."""

from __future__ import annotations

import ast
from pathlib import Path

from seg2reg.service import outputs
from seg2reg.service.core.decoders import DECODERS
from seg2reg.service.core.layout import Layout

ROOT = Path(__file__).resolve().parents[2]


def _imported_from(path: Path, name: str) -> list[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    return [
        node.module or ""
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and any(alias.name == name for alias in node.names)
    ]


def test_the_edit_routes_take_the_output_registry_from_outputs() -> None:
    assert _imported_from(ROOT / "service" / "rest" / "edit_routes.py", "OUTPUT_FORMATS") == ["seg2reg.service.outputs"]
    from seg2reg.service.rest import edit_routes

    assert edit_routes.OUTPUT_FORMATS is outputs.OUTPUT_FORMATS


def test_the_layout_docstring_names_the_runtime_decoder_registry() -> None:
    doc = Layout.__doc__ or ""
    assert "seg2reg.service.core.decoders.DECODERS" in doc and "model_metadata.DECODERS" not in doc
    assert "seg2reg" in DECODERS  # the registry the docstring points to holds the default decoder
