"""seg2reg runtime: NumPy layout engine, onnxruntime predictor and REST service.

Torch-free by design. Public names are resolved lazily so that importing
``seg2reg.service`` stays cheap (no onnxruntime or FastAPI until used)::

    from seg2reg.service import Layout, LayoutOptions, LayoutPredictor, density_to_layout
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "density_to_layout": "seg2reg.service.core.layout",
    "Layout": "seg2reg.service.core.layout",
    "LayoutPredictor": "seg2reg.service.runtime.predictor",
    "LayoutOptions": "seg2reg.service.core.options",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'seg2reg.service' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
