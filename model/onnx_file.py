"""The exported ONNX file, without torch: seg2reg metadata written into it, and an onnxruntime
function computing its logits (used by the export check and the int8 quantiser alike)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import onnx
from numpy.typing import NDArray

from seg2reg.service.core.decoders import DECODERS
from seg2reg.service.core.decoders.seg2reg import OUTPUT_NAME
from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.core.model_metadata import INPUT_NAME, ModelMetadata
from seg2reg.service.runtime.onnx_runtime import ort


class ExportError(InvalidModelError, code="export_failed"):
    """The exported graph is unusable: it failed to export, or failed the parity check."""


def write_metadata(path: Path, metadata: ModelMetadata) -> None:
    """Set the seg2reg ``metadata_props`` of the model at ``path`` (in place) and check it is one file."""
    model = onnx.load(str(path))
    external = [t.name for t in model.graph.initializer if t.data_location == onnx.TensorProto.EXTERNAL]
    if external:
        raise ExportError(f"{path}: weights were written as external data ({len(external)} tensors)")
    props = metadata.to_metadata_props()
    kept = [p for p in model.metadata_props if p.key not in props]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    onnx.helper.set_model_props(model, {**{p.key: p.value for p in kept}, **props})
    onnx.save(model, str(path))


def ort_logit_function(path: Path, threads: Optional[int] = None):
    """(H, W, 3) uint8 → (H, W) float32 logits with an onnxruntime CPU session on ``path``."""
    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])

    def run(image: NDArray[np.uint8]) -> NDArray[np.float32]:
        return session.run([OUTPUT_NAME], {INPUT_NAME: image[None]})[0][0, 0]

    return run


def ort_output_function(path: Path, decoder: str, threads: Optional[int] = None):
    """(H, W, 3) uint8 → ``decoder``'s outputs by name (batch axis dropped; a map also its channel)
    with an onnxruntime CPU session on ``path``."""
    options = ort.SessionOptions()
    if threads:
        options.intra_op_num_threads = threads
    session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    specs = DECODERS.lookup(decoder).outputs

    def run(image: NDArray[np.uint8]) -> dict[str, NDArray[np.float32]]:
        found = session.run([spec.name for spec in specs], {INPUT_NAME: image[None]})
        return {spec.name: spec.sample(value) for spec, value in zip(specs, found)}

    return run
