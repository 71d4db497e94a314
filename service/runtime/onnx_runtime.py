"""onnxruntime, imported with its telemetry off (every seg2reg module takes ``ort`` from here), and
the CPU session of a seg2reg model with the checks of its graph (``open_session``, ``check_graph``).

onnxruntime 1.32 opens an offline telemetry store at import time: it writes ``$TMPDIR/.ses``
(the first launch time and a random device id) unless ``ORT_DISABLE_TELEMETRY`` is set *before*
the import, and its session events go to ``~/.cache/Microsoft`` unless
``disable_telemetry_events()`` is called. Both are done here, so the service, the CLI and the
exporter leave no files behind. A user's own ``ORT_DISABLE_TELEMETRY`` setting is kept.
Importing onnxruntime elsewhere first is the one thing this cannot undo.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")

import onnxruntime as ort  # noqa: E402

from seg2reg.service.core.decoders.outputs import check_graph_outputs, dims_match  # noqa: E402
from seg2reg.service.core.decoders.record import OutputSpec  # noqa: E402
from seg2reg.service.core.errors import InvalidModelError, InvalidParameterError  # noqa: E402
from seg2reg.service.core.model_metadata import INPUT_NAME, ModelMetadata  # noqa: E402
from seg2reg.service.runtime.cpus import max_useful_threads  # noqa: E402

ort.disable_telemetry_events()

_ORT_ELEMENT_TYPES = {"uint8_rgb_nhwc": "tensor(uint8)", "float32_rgb_nchw": "tensor(float)"}


def open_session(path: Path, intra_op_threads: Optional[int], fuse_int8: bool = True) -> ort.InferenceSession:
    """A CPU session of ``path``; ``fuse_int8=False`` runs a QDQ model's int8 ops unfused
    (``seg2reg.service.runtime.int8_kernels``)."""
    if path.is_dir():
        raise InvalidModelError(f"{path}: a folder, not an ONNX model file")
    if not path.is_file():
        raise InvalidModelError(f"{path}: model file not found")
    threads_ok = isinstance(intra_op_threads, int) and not isinstance(intra_op_threads, bool)
    if intra_op_threads is not None and not (threads_ok and 1 <= intra_op_threads <= max_useful_threads()):
        raise InvalidParameterError(
            f"intra_op_threads must be a whole number 1–{max_useful_threads()} (this machine's logical CPUs), "
            f"got {intra_op_threads!r}"
        )
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.inter_op_num_threads = 1
    # Idle pool threads sleep instead of spinning after a run: spinning burnt the second core
    # during the layout engine (bench/bench_threads.py).
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    if not fuse_int8:
        options.add_session_config_entry("session.disable_quant_qdq", "1")
    if intra_op_threads is not None:
        options.intra_op_num_threads = intra_op_threads
    try:
        return ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own non-hierarchical exception types
        raise InvalidModelError(f"{path}: not a loadable ONNX model: {exc}") from exc


def check_graph(
    session: ort.InferenceSession, meta: ModelMetadata, outputs: tuple[OutputSpec, ...], source: str
) -> None:
    """The graph's ``image`` input and its decoder's outputs: names, types and static dims must honour ``meta``."""
    inputs = session.get_inputs()
    if [i.name for i in inputs] != [INPUT_NAME]:
        raise InvalidModelError(
            f"{source}: graph must have the single input '{INPUT_NAME}', has inputs {[i.name for i in inputs]}"
        )
    height, width = meta.input_height, meta.input_width
    expected_shape = (1, height, width, 3) if meta.input_format == "uint8_rgb_nhwc" else (1, 3, height, width)
    image = inputs[0]
    if image.type != _ORT_ELEMENT_TYPES[meta.input_format] or not dims_match(image.shape, expected_shape):
        raise InvalidModelError(
            f"{source}: input '{INPUT_NAME}' is {image.type} {image.shape}, metadata declares "
            f"{meta.input_format} {list(expected_shape)}"
        )
    check_graph_outputs(session.get_outputs(), outputs, meta, source)


__all__ = ["check_graph", "open_session", "ort"]
