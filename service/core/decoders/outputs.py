"""The graph outputs of a decoder (``RuntimeDecoder.outputs``): checks and test-time views.

A model's outputs travel through the runtime as ``NetworkOutputs``: a mapping from each output
name to its float32 array with the batch axis removed, ``map`` (h, 2h), ``columns`` (C, W) and
``scalar`` (C,). Column axes are axis 1 of ``map`` and ``columns`` outputs alike, so the
panorama views of ``equirect`` (``mirror_columns``, ``rotate_half_turn``) apply to them as they
are, and leave a ``scalar`` output (a room height) alone.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.decoders.record import NetworkOutputs, OutputSpec
from seg2reg.service.core.errors import InvalidModelError

if TYPE_CHECKING:
    from seg2reg.service.core.model_metadata import ModelMetadata

ColumnView = Callable[[NDArray], NDArray]
"""A panorama view acting on axis 1 (``equirect.mirror_columns``, ``rotate_half_turn``)."""


def dims_match(actual: Sequence[object], expected: Sequence[int]) -> bool:
    """True when ranks agree and every static dim equals the expected one (symbolic dims pass)."""
    return len(actual) == len(expected) and all(not isinstance(a, int) or a == e for a, e in zip(actual, expected))


def _graph_shape_ok(spec: OutputSpec, shape: Sequence[object], meta: ModelMetadata) -> bool:
    if spec.kind == "map":
        static = len(shape) == 4 and all(isinstance(d, int) for d in shape[2:])
        return (
            len(shape) == 4
            and dims_match(shape[:2], (1, 1))
            and (not static or (shape[3] == 2 * shape[2] and shape[2] <= meta.input_height))  # type: ignore[operator]
        )
    if spec.kind == "columns":
        return dims_match(shape, (1, spec.channels, meta.input_width))
    return dims_match(shape, (1, spec.channels))


def _describe(spec: OutputSpec, meta: ModelMetadata) -> str:
    if spec.kind == "map":
        return f"float32 (1, 1, h, 2h) with h ≤ {meta.input_height}"
    if spec.kind == "columns":
        return f"float32 (1, {spec.channels}, {meta.input_width})"
    return f"float32 (1, {spec.channels})"


def check_graph_outputs(
    outputs: Sequence[object], specs: Sequence[OutputSpec], meta: ModelMetadata, source: str
) -> None:
    """The session's outputs (``onnxruntime.NodeArg``: name, type, shape) must include ``specs``,
    those of the decoder ``meta`` names.

    Raises:
        InvalidModelError: an output is missing or has another type or static shape.
    """
    by_name = {o.name: o for o in outputs}  # type: ignore[attr-defined]
    for spec in specs:
        found = by_name.get(spec.name)
        if found is None:
            raise InvalidModelError(
                f"{source}: a {meta.decoder} model needs the output '{spec.name}', the graph has {sorted(by_name)}"
            )
        if found.type != "tensor(float)" or not _graph_shape_ok(spec, found.shape, meta):
            raise InvalidModelError(
                f"{source}: output '{spec.name}' must be {_describe(spec, meta)}, is {found.type} {found.shape}"
            )


def _value_shape_ok(spec: OutputSpec, raw: np.ndarray, meta: ModelMetadata) -> bool:
    if spec.kind == "map":
        return raw.ndim == 4 and raw.shape[:2] == (1, 1) and raw.shape[3] == 2 * raw.shape[2]
    if spec.kind == "columns":
        return raw.shape == (1, spec.channels, meta.input_width)
    return raw.shape == (1, spec.channels)


def check_outputs(
    raw: Sequence[np.ndarray], specs: Sequence[OutputSpec], meta: ModelMetadata, source: str
) -> dict[str, NDArray[np.float32]]:
    """The session's results for ``specs`` (the decoder's outputs), in order → ``NetworkOutputs``.

    Raises:
        InvalidModelError: a value of another dtype or shape, or NaN/infinite values.
    """
    outputs = {}
    for spec, value in zip(specs, raw):
        if value.dtype != np.float32 or not _value_shape_ok(spec, value, meta):
            raise InvalidModelError(
                f"{source}: output '{spec.name}' is {value.dtype} {value.shape}, expected {_describe(spec, meta)}"
            )
        if not np.isfinite(value).all():
            raise InvalidModelError(f"{source}: output '{spec.name}' holds NaN or infinite values")
        outputs[spec.name] = spec.sample(value)
    return outputs


def view_outputs(outputs: NetworkOutputs, view: ColumnView) -> dict[str, NDArray[np.float32]]:
    """Every output seen through the panorama ``view``: its columns (axis 1) moved, a scalar kept."""
    return {name: np.ascontiguousarray(view(value)) if value.ndim == 2 else value for name, value in outputs.items()}


def mean_outputs(views: Sequence[NetworkOutputs]) -> dict[str, NDArray[np.float32]]:
    """The element-wise mean of several ``NetworkOutputs`` of the same model (float64 sum, float32 result)."""
    names = views[0].keys()
    return {
        name: (sum(view[name].astype(np.float64) for view in views) / len(views)).astype(np.float32)  # type: ignore[union-attr]
        for name in names
    }
