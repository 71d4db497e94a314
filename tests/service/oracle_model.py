"""Oracle ONNX density models, built with the ``onnx.helper`` API (no torch).

The graph returns a fixed logit map plus 0 × mean(input): its output is known exactly, yet
it consumes the input, so a wrongly shaped or typed input still fails inside onnxruntime.
The known map is ``density_logits_from_layout`` of ``ORACLE_ROOM``, so the layout the
predictor returns can be checked against the room itself.

The fixtures at the end are imported by the conftests of ``tests/service``, ``tests/api``
and ``tests/cli``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import cv2
import numpy as np
import onnx
import pytest
from numpy.typing import NDArray
from onnx import TensorProto, helper, numpy_helper

from seg2reg.service.core.decoders.seg2reg import OUTPUT_NAME
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
from seg2reg.service.core.model_metadata import INPUT_NAME, ModelMetadata

ORACLE_ROOM = np.array([[-1.4, -1.1], [2.6, -1.1], [2.9, 1.0], [0.4, 2.3], [-1.4, 1.6]])
"""A convex, non-Manhattan pentagon around the camera, canonical units (camera 1.6 high)."""

ORACLE_LAYOUT_HEIGHT = 2.9
"""Floor-to-ceiling height of ``ORACLE_ROOM``, canonical units."""

INPUT_HEIGHT, INPUT_WIDTH = 256, 512
"""Network input size of the oracle models, pixels."""

LOGIT_HEIGHT = 128
"""The oracle output is (128, 256): a stride-2 head, as a real model may have."""

_OPSET = 17


def oracle_logits(height: int = LOGIT_HEIGHT) -> NDArray[np.float32]:
    """(height, 2·height) float32 ideal logit map of ``ORACLE_ROOM``."""
    return density_logits_from_layout(ORACLE_ROOM, ORACLE_LAYOUT_HEIGHT, height, 2 * height)


def oracle_metadata(input_format: str = "uint8_rgb_nhwc", **overrides: object) -> ModelMetadata:
    """Metadata of an oracle model; ``overrides`` replace fields (to build bad models)."""
    fields: dict[str, object] = {
        "name": f"oracle-{input_format}",
        "input_height": INPUT_HEIGHT,
        "input_width": INPUT_WIDTH,
        "input_format": input_format,
        "backbone": "none",
        "head": "constant",
    }
    return ModelMetadata(**{**fields, **overrides})  # type: ignore[arg-type]


def oracle_model(
    logits: NDArray[np.float32],
    metadata: Optional[ModelMetadata],
    *,
    input_format: str = "uint8_rgb_nhwc",
    input_name: str = INPUT_NAME,
    input_shape: Optional[Sequence[int]] = None,
) -> onnx.ModelProto:
    """An ONNX model whose ``logits`` output is ``logits`` (H, W) as (1, 1, H, W).

    Args:
        logits: the constant map; its shape (even a wrong one) is the output shape.
        metadata: stored under ``metadata_props``; ``None`` builds a model without it.
        input_format: "uint8_rgb_nhwc" or "float32_rgb_nchw" (the graph input's type/layout).
        input_name: graph input name (``"image"`` honours the contract).
        input_shape: graph input shape; default (1, H, W, 3) or (1, 3, H, W) of the metadata
            (or of the oracle input size).
    """
    uint8 = input_format == "uint8_rgb_nhwc"
    if input_shape is None:
        height = metadata.input_height if metadata else INPUT_HEIGHT
        width = metadata.input_width if metadata else INPUT_WIDTH
        input_shape = (1, height, width, 3) if uint8 else (1, 3, height, width)
    constant = numpy_helper.from_array(logits.astype(np.float32)[None, None], name="oracle_map")
    zero = numpy_helper.from_array(np.zeros((), dtype=np.float32), name="zero")
    nodes = [
        helper.make_node("Cast", [input_name], ["as_float"], to=TensorProto.FLOAT)
        if uint8
        else helper.make_node("Identity", [input_name], ["as_float"]),
        helper.make_node("ReduceMean", ["as_float"], ["input_mean"], keepdims=0),
        helper.make_node("Mul", ["input_mean", "zero"], ["input_term"]),
        helper.make_node("Add", ["oracle_map", "input_term"], [OUTPUT_NAME]),
    ]
    graph = helper.make_graph(
        nodes,
        "seg2reg_oracle",
        [helper.make_tensor_value_info(input_name, TensorProto.UINT8 if uint8 else TensorProto.FLOAT, input_shape)],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, (1, 1, *logits.shape))],
        initializer=[constant, zero],
    )
    return _finish(graph, metadata)


def echo_model(metadata: ModelMetadata) -> onnx.ModelProto:
    """A model whose ``logits`` are the red channel of its input, (1, 1, H, W) float32.

    It exposes what the predictor fed the network (resize, channel order, normalisation).
    """
    uint8 = metadata.input_format == "uint8_rgb_nhwc"
    height, width = metadata.input_height, metadata.input_width
    channel_axis = 3 if uint8 else 1
    slice_args = [
        numpy_helper.from_array(np.array([value], dtype=np.int64), name=name)
        for name, value in (("start", 0), ("end", 1), ("axis", channel_axis))
    ]
    nodes = [
        helper.make_node("Cast", [INPUT_NAME], ["as_float"], to=TensorProto.FLOAT),
        helper.make_node("Slice", ["as_float", "start", "end", "axis"], ["red" if uint8 else OUTPUT_NAME]),
    ]
    if uint8:
        nodes.append(helper.make_node("Transpose", ["red"], [OUTPUT_NAME], perm=[0, 3, 1, 2]))
    shape = (1, height, width, 3) if uint8 else (1, 3, height, width)
    graph = helper.make_graph(
        nodes,
        "seg2reg_echo",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.UINT8 if uint8 else TensorProto.FLOAT, shape)],
        [helper.make_tensor_value_info(OUTPUT_NAME, TensorProto.FLOAT, (1, 1, height, width))],
        initializer=slice_args,
    )
    return _finish(graph, metadata)


def _finish(graph: onnx.GraphProto, metadata: Optional[ModelMetadata]) -> onnx.ModelProto:
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", _OPSET)])
    model.ir_version = 8
    if metadata is not None:
        helper.set_model_props(model, metadata.to_metadata_props())
    onnx.checker.check_model(model)
    return model


def write_oracle_model(
    path: Path,
    logits: Optional[NDArray[np.float32]] = None,
    *,
    input_format: str = "uint8_rgb_nhwc",
    metadata: Optional[ModelMetadata] = None,
    with_metadata: bool = True,
    input_name: str = INPUT_NAME,
    input_shape: Optional[Sequence[int]] = None,
) -> Path:
    """Save an oracle model to ``path`` (defaults: the room's map, ``oracle_metadata``)."""
    if with_metadata and metadata is None:
        metadata = oracle_metadata(input_format)
    model = oracle_model(
        oracle_logits() if logits is None else logits,
        metadata if with_metadata else None,
        input_format=input_format,
        input_name=input_name,
        input_shape=input_shape,
    )
    onnx.save(model, str(path))
    return path


def random_panorama(height: int, seed: int = 0) -> NDArray[np.uint8]:
    """(height, 2·height, 3) uint8 RGB noise image."""
    return np.random.default_rng(seed).integers(0, 256, (height, 2 * height, 3), dtype=np.uint8)


def encode_image(rgb: NDArray[np.uint8], extension: str = ".png") -> bytes:
    """Encode an RGB image with OpenCV (which expects BGR)."""
    ok, buffer = cv2.imencode(extension, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok, extension
    return buffer.tobytes()


@pytest.fixture(scope="session")
def oracle_model_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The uint8-input oracle model of ``ORACLE_ROOM``."""
    return write_oracle_model(tmp_path_factory.mktemp("oracle") / "oracle.onnx")


@pytest.fixture(scope="session")
def panorama_png() -> bytes:
    """A 64×128 PNG panorama (its pixels do not matter to the oracle)."""
    return encode_image(random_panorama(64))


def write_constant_model(path: Path, outputs: dict[str, NDArray[np.float32]], metadata: ModelMetadata) -> Path:
    """Save a model whose outputs are the given constants (each with its batch axis) plus 0 × mean(input),
    in the given order: the oracle of a baseline decoder (``RuntimeDecoder.outputs``)."""
    shape = (1, metadata.input_height, metadata.input_width, 3)
    nodes = [
        helper.make_node("Cast", [INPUT_NAME], ["as_float"], to=TensorProto.FLOAT),
        helper.make_node("ReduceMean", ["as_float"], ["input_mean"], keepdims=0),
        helper.make_node("Mul", ["input_mean", "zero"], ["input_term"]),
    ]
    initializers = [numpy_helper.from_array(np.zeros((), dtype=np.float32), name="zero")]
    results = []
    for name, value in outputs.items():
        initializers.append(numpy_helper.from_array(value.astype(np.float32), name=f"{name}_constant"))
        nodes.append(helper.make_node("Add", [f"{name}_constant", "input_term"], [name]))
        results.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, value.shape))
    graph = helper.make_graph(
        nodes,
        "seg2reg_constant",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.UINT8, shape)],
        results,
        initializer=initializers,
    )
    onnx.save(_finish(graph, metadata), str(path))
    return path
