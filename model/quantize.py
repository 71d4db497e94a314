"""Static int8 quantisation (QDQ, per-channel) of an exported seg2reg model.

``docs/measured-facts.md`` ("int8"): static QDQ int8 runs 2–3× faster than fp32 on CPUs with
VNNI/AMX; dynamic int8 (ConvInteger) is several times *slower*, so it is never used.
Activations are calibrated (min/max) on real panoramas from a folder, resized to the
model input with area interpolation exactly as the runtime does; activations are uint8,
weights int8 per output channel in 7 bits (``reduce_range``): onnxruntime's uint8 × int8 kernels
add pairs of products in 16 bits on x86 CPUs without VNNI (AVX2, AVX-512F), which overflows
with 8-bit weights, which moves the logits visibly on an AVX2-only CPU against the same graph
run without fused int8 kernels (measured in ``docs/measured-facts.md``, "int8"); the head's
last convolution and the logit upsample stay float (``logit_tail_nodes``). The report
compares int8 with fp32 logits (Pearson correlation) and layouts (2D IoU) on the calibration
images and the synthetic inputs.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import cv2
import numpy as np
import onnx
from numpy.typing import NDArray
from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quant_pre_process, quantize_static

from seg2reg.model.onnx_file import ort_logit_function, write_metadata
from seg2reg.model.parity import ParityCase, compare_models, synthetic_inputs
from seg2reg.service.core.decoders.seg2reg import OUTPUT_NAME
from seg2reg.service.core.errors import InvalidImageError, InvalidParameterError
from seg2reg.service.core.model_metadata import INPUT_NAME, ModelMetadata
from seg2reg.service.runtime.image_formats import IMAGE_SUFFIXES
from seg2reg.service.runtime.image_io import DEFAULT_ASPECT_TOLERANCE, check_aspect
from seg2reg.service.runtime.int8_kernels import SEVEN_BIT_WEIGHTS

MAX_CALIBRATION_IMAGES = 64
"""Calibration panoramas read at the most (sorted by name; the rest are skipped)."""
_COMPARED_CALIBRATION_IMAGES = 8
"""Calibration panoramas on which the report compares int8 with fp32, beside the synthetic inputs."""


@dataclass(frozen=True)
class CalibrationSet:
    """Calibration panoramas resized to the model input.

    Attributes:
        images: (H, W, 3) uint8 RGB arrays.
        names: file names, same order.
        skipped: ``"name: reason"`` for each file not used.
    """

    images: tuple[NDArray[np.uint8], ...]
    names: tuple[str, ...]
    skipped: tuple[str, ...]


@dataclass(frozen=True)
class Int8Report:
    """The int8 model and how it compares with fp32."""

    path: Path
    size_bytes: int
    calibration: CalibrationSet
    cases: tuple[ParityCase, ...]

    @property
    def min_correlation(self) -> float:
        return min(case.correlation for case in self.cases)

    @property
    def min_layout_iou(self) -> Optional[float]:
        ious = [case.layout_iou_2d for case in self.cases if case.layout_iou_2d is not None]
        return min(ious) if ious else None

    def format(self) -> str:
        lines = [
            f"int8 static QDQ: wrote {self.path} ({self.size_bytes / 1e6:.1f} MB), calibrated on "
            f"{len(self.calibration.images)} images ({len(self.calibration.skipped)} skipped)",
            f"  vs fp32: min logit correlation {self.min_correlation:.5f}, min layout 2D IoU "
            + (f"{self.min_layout_iou:.4f}" if self.min_layout_iou is not None else "n/a"),
        ]
        lines += ["  " + case.describe() for case in self.cases]
        lines += [f"  skipped {entry}" for entry in self.calibration.skipped]
        return "\n".join(lines)


def load_calibration_images(
    directory: Path, height: int, width: int, limit: int = MAX_CALIBRATION_IMAGES
) -> CalibrationSet:
    """Read up to ``limit`` 2:1 panoramas from ``directory`` (sorted by name), resized to H×W.

    A panorama is a file with one of the runtime's ``IMAGE_SUFFIXES`` that OpenCV decodes and that
    is 2:1 by the runtime's default rule (``check_aspect`` within ``DEFAULT_ASPECT_TOLERANCE``).

    Raises:
        InvalidParameterError: not a folder, or no usable image in it.
    """
    if not directory.is_dir():
        raise InvalidParameterError(f"{directory}: calibration folder not found")
    images, names, skipped = [], [], []
    for path in sorted(p for p in directory.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES):
        if len(images) >= limit:
            skipped.append(f"{path.name}: beyond the first {limit}")
            continue
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            skipped.append(f"{path.name}: not decodable")
            continue
        try:
            check_aspect(bgr.shape[1], bgr.shape[0], DEFAULT_ASPECT_TOLERANCE, path.name)
        except InvalidImageError as exc:
            skipped.append(str(exc))
            continue
        resized = cv2.resize(bgr, (width, height), interpolation=cv2.INTER_AREA)
        images.append(np.ascontiguousarray(cv2.cvtColor(resized, cv2.COLOR_BGR2RGB)))
        names.append(path.name)
    if not images:
        raise InvalidParameterError(f"{directory}: no usable 2:1 panorama ({', '.join(skipped) or 'empty folder'})")
    return CalibrationSet(tuple(images), tuple(names), tuple(skipped))


def logit_tail_nodes(model: onnx.ModelProto) -> list[str]:
    """Names of the nodes from the head's last convolution (D→1) to the ``logits`` output.

    They stay float: quantising the 1-channel logit map to 256 levels would coarsen the
    density the layout engine integrates, and these nodes cost almost nothing.
    """
    producers = {output: node for node in model.graph.node for output in node.output}
    names, tensor = [], OUTPUT_NAME
    while tensor in producers:
        node = producers[tensor]
        names.append(node.name)
        if node.op_type == "Conv":
            return names
        tensor = node.input[0]
    raise ValueError(f"no Conv node leads to {OUTPUT_NAME!r}")


class _ImageReader(CalibrationDataReader):
    """Feeds each calibration image as the model's uint8 (1, H, W, 3) input."""

    def __init__(self, images: tuple[NDArray[np.uint8], ...]) -> None:
        self._images = iter(images)

    def get_next(self) -> Optional[dict[str, NDArray[np.uint8]]]:
        image = next(self._images, None)
        return None if image is None else {INPUT_NAME: image[None]}


def quantize_int8(fp32_path: Path, out_path: Path, calibration: CalibrationSet, metadata: ModelMetadata) -> Int8Report:
    """Write the static int8 QDQ twin of ``fp32_path`` to ``out_path`` (atomically) and compare.

    Args:
        fp32_path: the exported fp32 model.
        out_path: the int8 ``.onnx`` to write.
        calibration: images from ``load_calibration_images`` at the model's input size.
        metadata: the fp32 model's metadata (the int8 copy gets ``-int8`` and a note).
    """

    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_path.parent, prefix=".int8-") as scratch:
        prepared, quantized = Path(scratch) / "prepared.onnx", Path(scratch) / "int8.onnx"
        quant_pre_process(str(fp32_path), str(prepared), skip_symbolic_shape=True)
        quantize_static(
            str(prepared),
            str(quantized),
            _ImageReader(calibration.images),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            reduce_range=True,  # 7-bit weights: U8S8 kernels do not saturate on AVX2 without VNNI
            nodes_to_exclude=logit_tail_nodes(onnx.load(str(prepared))),
        )
        training = {
            **metadata.training,
            "quantization": (
                f"int8 static QDQ per-channel, {SEVEN_BIT_WEIGHTS}, {len(calibration.images)} calibration images"
            ),
        }
        write_metadata(quantized, dataclasses.replace(metadata, name=f"{metadata.name}-int8", training=training))
        os.chmod(quantized, 0o644)
        os.replace(quantized, out_path)
    compared = dict(zip(calibration.names[:_COMPARED_CALIBRATION_IMAGES], calibration.images))
    compared.update(synthetic_inputs(metadata.input_height, metadata.input_width))
    cases = compare_models(ort_logit_function(fp32_path), ort_logit_function(out_path), compared)
    return Int8Report(out_path, out_path.stat().st_size, calibration, cases)


def _halve(values: onnx.TensorProto, scale: onnx.TensorProto, low: int, high: int) -> None:
    """Quantized ``values`` become round(values / 2) clipped to [low, high]; ``scale`` doubles."""
    array = onnx.numpy_helper.to_array(values)
    halved = np.clip(np.round(array.astype(np.float64) / 2), low, high).astype(array.dtype)
    values.CopyFrom(onnx.numpy_helper.from_array(halved, values.name))
    scale.CopyFrom(onnx.numpy_helper.from_array(onnx.numpy_helper.to_array(scale) * 2, scale.name))


def _halve_biases(model: onnx.ModelProto, tensors: dict[str, onnx.TensorProto], weight_names: set[str]) -> None:
    """Halve the int32 bias (and double its scale) of every Conv whose weights were halved."""
    dequantized_by = {node.output[0]: node for node in model.graph.node if node.op_type == "DequantizeLinear"}
    for node in model.graph.node:
        if node.op_type != "Conv" or len(node.input) < 3:
            continue
        weight_dq, bias_dq = dequantized_by.get(node.input[1]), dequantized_by.get(node.input[2])
        bias = tensors.get(bias_dq.input[0]) if bias_dq is not None else None
        halved_weights = weight_dq is not None and weight_dq.input[0] in weight_names
        if halved_weights and bias is not None and bias.data_type == onnx.TensorProto.INT32:
            _halve(bias, tensors[bias_dq.input[1]], np.iinfo(np.int32).min, np.iinfo(np.int32).max)


def requantize_seven_bit(source: Path, out_path: Path) -> int:
    """Write ``source``, an int8 QDQ model with 8-bit symmetric weights, with 7-bit weights instead.

    Each weight w becomes round(w / 2), clipped to [−64, 64], and its scale doubles: the weights
    move by at most half a new step, and the fused int8 kernels no longer overflow on CPUs
    without VNNI (module docstring). For a model quantized before 7-bit weights were the rule
    (the bundled model of earlier releases) whose fp32 original is gone; a new export quantizes
    with 7 bits directly. The metadata's ``quantization`` note gains ``SEVEN_BIT_WEIGHTS``.

    The int32 biases of the rewritten convolutions halve too, their scales doubling with the
    weights': onnxruntime fuses a QDQ convolution into its int8 kernel only while the bias scale is
    the input scale × the weight scale, and runs it in float otherwise (slower than unfused).

    Returns:
        The number of weight tensors rewritten.

    Raises:
        InvalidParameterError: ``source`` has no int8 weights, or weights with non-zero zero points.
    """
    model = onnx.load(str(source))
    tensors = {t.name: t for t in model.graph.initializer}
    done: set[str] = set()
    for node in model.graph.node:
        weights = tensors.get(node.input[0]) if node.op_type == "DequantizeLinear" else None
        if weights is None or weights.data_type != onnx.TensorProto.INT8 or weights.name in done:
            continue
        zero_point = tensors.get(node.input[2]) if len(node.input) > 2 else None
        if zero_point is not None and onnx.numpy_helper.to_array(zero_point).any():
            raise InvalidParameterError(f"{source}: weights {weights.name} are not symmetric (non-zero zero point)")
        _halve(weights, tensors[node.input[1]], -64, 64)
        done.update((weights.name, node.input[1]))
    if not done:
        raise InvalidParameterError(f"{source}: no int8 weights to requantize")
    _halve_biases(model, tensors, done)
    props = {p.key: p.value for p in model.metadata_props}
    metadata = ModelMetadata.from_metadata_props(props, source=str(source))
    note = f"{metadata.training.get('quantization', 'int8')}; {SEVEN_BIT_WEIGHTS} (re-rounded from 8 bits)"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_path.parent, prefix=".int8-") as scratch:
        written = Path(scratch) / "seven-bit.onnx"
        onnx.save(model, str(written))
        write_metadata(written, dataclasses.replace(metadata, training={**metadata.training, "quantization": note}))
        os.chmod(written, 0o644)
        os.replace(written, out_path)
    return len(done) // 2
