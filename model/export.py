"""Export a ``DensityNet`` to the ONNX contract of ``seg2reg.service.core.model_metadata``.

The graph takes ``image``: uint8 (1, H, W, 3) RGB and returns ``logits``: float32
(1, 1, H, W), or a baseline decoder's outputs (``RuntimeDecoder.outputs``: ``boundaries`` and
``corners``, or ``horizon_depth`` and ``layout_height``), the decoder named in the metadata's
``decoder``; the conversion to float, the NHWC→NCHW transpose and the mean/std
normalisation run inside the graph (``docs/measured-facts.md``, "Normalisation inside the graph": in NumPy
they cost ~10 ms at 512×1024). The exporter is torch's ``dynamo=True`` path (opset 18), which gives a
static, shape-free graph (no ``Shape``/``Slice`` chains) with the weights embedded in the
one ``.onnx`` file.

After writing, the export is checked automatically (``ExportReport``): torch against
onnxruntime on a random, a smooth and a rendered-room panorama must agree to
|Δlogit| ≤ 1e-4 + 1e-5·max|logit|, and the layouts from both must agree to 2D IoU ≥ 0.999.
When an input exceeds the logit bound, the torch network is rerun in float64 and the bound
grows by twice torch's own float32 error on that input: some networks are
ill-conditioned in float32 (an untrained HRNet-W18 at 128×256, features ~200: torch
float32 is 2.4e-4 from float64, onnxruntime 1.6e-4), and an export cannot be more exact
than its reference. ResNets agree to ~3e-6 without it.

Likewise a layout can be ill-conditioned: the density a network predicts for a random image
is no room, and its layout may jump where logits move by far less than the tolerance (an
EfficientNet-Lite0 export within 8.6e-6 of torch, max |logit| 11, gave IoU 0.997 on the
random input). When a layout IoU is below 0.999, the reference logits are perturbed by ±
the export's own max |Δlogit| and by ± the logit tolerance (``parity.layout_stability``), and the
export need only keep the layout as close as such noise does: IoU ≥ min(0.999, stability). A
wrong graph still fails: it moves the logits beyond the tolerance.
A failing export is not written. ``--int8`` adds a static QDQ model (``seg2reg.model.quantize``).

A baseline's outputs are checked the same way, over all of them at once: |Δ| ≤ 1e-4 + 1e-5·max|output|
(radians and probabilities, or canonical depths and height), and the layouts of its own
post-processing (``seg2reg.service.core.decoders``) to 2D IoU ≥ 0.999, or to the stability of the
reference outputs under ± the tolerance. int8 is offered for Seg2Reg models only.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import logging
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Union

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from seg2reg.model.checkpoint import Checkpoint, load_checkpoint
from seg2reg.model.decoders import DECODERS, runtime_outputs
from seg2reg.model.network import DensityNet, check_input_size
from seg2reg.model.onnx_file import ExportError, ort_output_function, write_metadata
from seg2reg.model.parity import Outputs, ParityCase, compare_models, layout_stability, synthetic_inputs
from seg2reg.service.core import decoders as runtime
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.files import atomic_path
from seg2reg.service.core.model_metadata import INPUT_NAME, ModelMetadata

EXPORT_OPSET = 18
PARITY_ATOL = 1e-4
PARITY_RTOL = 1e-5
LAYOUT_IOU_MIN = 0.999

if TYPE_CHECKING:
    from seg2reg.model.quantize import Int8Report

ModelSource = Union[Checkpoint, DensityNet, str, "os.PathLike[str]"]


class UInt8DensityModel(nn.Module):
    """The exported computation: uint8 (B, H, W, 3) RGB → float32 (B, 1, H, W) logits (a
    baseline: its graph outputs, ``decoders.runtime_outputs``)."""

    def __init__(self, network: DensityNet) -> None:
        super().__init__()
        self.network = network
        self.decoder = network.config.decoder
        mean = torch.tensor(network.config.mean, dtype=torch.float32).view(1, 3, 1, 1)
        std = torch.tensor(network.config.std, dtype=torch.float32).view(1, 3, 1, 1)
        self.register_buffer("scale", 1.0 / (255.0 * std))
        self.register_buffer("offset", -mean / std)

    def forward(self, image: torch.Tensor) -> torch.Tensor | tuple[torch.Tensor, ...]:
        x = image.permute(0, 3, 1, 2).to(self.scale.dtype) * self.scale + self.offset
        return runtime_outputs(self.decoder, self.network(x))


@dataclass(frozen=True)
class ExportReport:
    """What ``export_onnx`` wrote and how it checked.

    Attributes:
        path: the fp32 ``.onnx`` file.
        metadata: the ``ModelMetadata`` written into it.
        size_bytes: its size.
        export_seconds: time spent in the torch exporter.
        parity: torch vs onnxruntime per input.
        int8: the int8 model's report, when ``--int8`` was asked for.
    """

    path: Path
    metadata: ModelMetadata
    size_bytes: int
    export_seconds: float
    parity: tuple[ParityCase, ...]
    int8: Optional["Int8Report"] = None

    @property
    def passed(self) -> bool:
        """Every parity case within tolerance (logits and, where defined, layout)."""
        return all(parity_case_passes(case) for case in self.parity)

    def format(self) -> str:
        """Human-readable report printed by ``seg2reg export-onnx``."""
        meta = self.metadata
        lines = [
            f"{self.path} ({self.size_bytes / 1e6:.1f} MB, opset {EXPORT_OPSET}, "
            f"exported in {self.export_seconds:.1f} s)",
            f"  model {meta.name}: backbone {meta.backbone}, decoder {meta.decoder}, head {meta.head}, "
            f"input uint8 1×{meta.input_height}×{meta.input_width}×3",
            f"parity torch vs onnxruntime fp32 (tolerance |Δ| ≤ {PARITY_ATOL:g} + {PARITY_RTOL:g}·max|output|, "
            f"layout 2D IoU ≥ {LAYOUT_IOU_MIN}): {'PASS' if self.passed else 'FAIL'}",
        ]
        lines += ["  " + case.describe() for case in self.parity]
        if self.int8 is not None:
            lines.append(self.int8.format())
        return "\n".join(lines)


def parity_case_passes(case: ParityCase) -> bool:
    """The fp32 acceptance rule of the module docstring."""
    logits_ok = case.max_abs_diff <= logit_tolerance(case)
    layout_min = LAYOUT_IOU_MIN if case.layout_stability is None else min(LAYOUT_IOU_MIN, case.layout_stability)
    layout_ok = case.layout_iou_2d is None or case.layout_iou_2d >= layout_min
    return logits_ok and layout_ok


def logit_tolerance(case: ParityCase) -> float:
    """The largest |Δlogit| the fp32 rule accepts on ``case``'s input."""
    noise = 2.0 * case.float32_noise if case.float32_noise is not None else 0.0
    return PARITY_ATOL + PARITY_RTOL * case.max_abs_logit + noise


def _plain(value: Any) -> Any:
    """JSON-safe copy (tensors and NumPy scalars become lists/floats, the rest strings)."""
    return json.loads(json.dumps(value, default=lambda v: v.tolist() if hasattr(v, "tolist") else str(v)))


def _without_folders(value: Any) -> Any:
    """``value`` with each absolute path reduced to its last part: a model is shared, the folders it
    was trained from on one machine (a user's home, a scratch folder) are not its business."""
    if isinstance(value, dict):
        return {key: _without_folders(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_without_folders(item) for item in value]
    if isinstance(value, str) and os.path.isabs(value):
        return Path(value).name
    return value


def _resolve_model(source: ModelSource, prefer_swa: bool) -> tuple[DensityNet, dict[str, Any]]:
    """The network in eval mode and the training summary recorded in the metadata."""
    if isinstance(source, DensityNet):
        return source.eval(), {"source": "in-memory DensityNet (no checkpoint)"}
    checkpoint = source if isinstance(source, Checkpoint) else load_checkpoint(source)
    used_swa = prefer_swa and checkpoint.swa_state_dict is not None
    summary = {
        "checkpoint": Path(checkpoint.source).name if checkpoint.source else "",
        "epoch": checkpoint.epoch,
        "step": checkpoint.step,
        "weights": "swa" if used_swa else "final",
        "metrics": _plain(dict(checkpoint.metrics)),
        "train_config": _without_folders(_plain(dict(checkpoint.train_config))),
    }
    return checkpoint.build_model(prefer_swa=prefer_swa), summary


def _export_graph(wrapper: UInt8DensityModel, path: Path, height: int, width: int) -> None:
    example = torch.zeros(1, height, width, 3, dtype=torch.uint8)
    registration_log = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration_log.level
    registration_log.setLevel(logging.ERROR)  # "torchvision is not installed" notices
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                wrapper,
                (example,),
                str(path),
                input_names=[INPUT_NAME],
                output_names=list(runtime.DECODERS.lookup(wrapper.decoder).output_names),
                opset_version=EXPORT_OPSET,
                dynamo=True,
                external_data=False,
                optimize=True,
                verbose=False,
            )
    except Exception as exc:  # the exporter raises many internal error types
        raise ExportError(f"torch.onnx.export failed: {type(exc).__name__}: {exc}") from exc
    finally:
        registration_log.setLevel(level)


def _torch_logit_function(wrapper: UInt8DensityModel):
    """(H, W, 3) uint8 → the wrapper's outputs by name, batch axis dropped (a map also its channel)."""
    specs = runtime.DECODERS.lookup(wrapper.decoder).outputs

    def run(image: NDArray[np.uint8]) -> dict[str, NDArray]:
        with torch.no_grad():
            found = wrapper(torch.from_numpy(np.ascontiguousarray(image))[None])
        tensors = (found,) if isinstance(found, torch.Tensor) else found
        return {spec.name: spec.sample(t).numpy() for spec, t in zip(specs, tensors)}

    return run


def _max_difference(a: dict[str, NDArray], b: dict[str, NDArray]) -> float:
    return max(float(np.abs(a[name] - b[name]).max()) for name in a)


def _with_float32_noise(
    cases: tuple[ParityCase, ...], wrapper: UInt8DensityModel, images: dict[str, NDArray[np.uint8]]
) -> tuple[ParityCase, ...]:
    """Measure torch's own float32 error (vs float64) on the inputs that exceed the plain bound."""
    failing = [case for case in cases if not parity_case_passes(case)]
    if not failing:
        return cases
    reference64 = _torch_logit_function(copy.deepcopy(wrapper).double())
    reference32 = _torch_logit_function(wrapper)
    noise = {
        case.name: _max_difference(reference32(images[case.name]), reference64(images[case.name])) for case in failing
    }
    return tuple(
        dataclasses.replace(case, float32_noise=noise[case.name]) if case.name in noise else case for case in cases
    )


def _with_layout_stability(
    cases: tuple[ParityCase, ...], wrapper: UInt8DensityModel, images: dict[str, NDArray[np.uint8]]
) -> tuple[ParityCase, ...]:
    """Measure how far noise moves the reference layout where the layouts disagree."""
    reference = _torch_logit_function(wrapper)
    return tuple(
        with_layout_stability(case, reference(images[case.name]), wrapper.decoder)
        if case.layout_iou_2d is not None and case.layout_iou_2d < LAYOUT_IOU_MIN
        else case
        for case in cases
    )


def with_layout_stability(case: ParityCase, reference: Outputs, decoder: str = "seg2reg") -> ParityCase:
    """``case`` with the ``layout_stability`` of its ``reference`` outputs under noise of the
    export's own max |Δlogit| and of the logit tolerance."""
    amplitudes = (case.max_abs_diff, logit_tolerance(case))
    return dataclasses.replace(case, layout_stability=layout_stability(reference, amplitudes, decoder=decoder))


def _input_size(network: DensityNet, height: Optional[int], width: Optional[int]) -> tuple[int, int]:
    height = network.config.input_height if height is None else height
    width = 2 * height if width is None else width
    try:
        check_input_size(height, width)
    except ValueError as exc:
        raise InvalidParameterError(str(exc)) from exc
    if not DECODERS.lookup(network.config.decoder).any_input_height and height != network.config.input_height:
        raise InvalidParameterError(
            f"a {network.config.decoder} network takes its training height {network.config.input_height} only, "
            f"not {height}"
        )
    return height, width


def _write_checked(wrapper: UInt8DensityModel, out_path: Path, metadata: ModelMetadata) -> ExportReport:
    """Export to a temporary file beside ``out_path``, check parity, then rename into place."""
    height, width = metadata.input_height, metadata.input_width
    with atomic_path(out_path) as temporary:
        start = time.perf_counter()
        _export_graph(wrapper, temporary, height, width)
        export_seconds = time.perf_counter() - start
        write_metadata(temporary, metadata)
        images = synthetic_inputs(height, width)
        ort_outputs = ort_output_function(temporary, wrapper.decoder)
        parity = compare_models(_torch_logit_function(wrapper), ort_outputs, images, wrapper.decoder)
        parity = _with_layout_stability(_with_float32_noise(parity, wrapper, images), wrapper, images)
        report = ExportReport(out_path, metadata, temporary.stat().st_size, export_seconds, parity)
        if not report.passed:
            raise ExportError("parity check failed, nothing written:\n" + report.format())
    return report


def _metadata(
    network: DensityNet, height: int, width: int, name: Optional[str], training: dict[str, Any]
) -> ModelMetadata:
    """The ``ModelMetadata`` of an export (default name ``seg2reg-[<decoder>-]<backbone>-<H>x<W>``)."""
    config = network.config
    tag = f"{config.decoder}-" if DECODERS.lookup(config.decoder).names_exports else ""
    return ModelMetadata(
        name=name or f"seg2reg-{tag}{config.backbone}-{height}x{width}",
        input_height=height,
        input_width=width,
        input_format="uint8_rgb_nhwc",
        mean=config.mean,
        std=config.std,
        backbone=config.backbone,
        head=network.head.describe(),
        training=training,
        decoder=config.decoder,
    )


def export_onnx(
    checkpoint_or_model: ModelSource,
    out_path: Union[str, "os.PathLike[str]"],
    height: Optional[int] = None,
    width: Optional[int] = None,
    int8_calibration_dir: Optional[Union[str, "os.PathLike[str]"]] = None,
    *,
    int8_out_path: Optional[Union[str, "os.PathLike[str]"]] = None,
    name: Optional[str] = None,
    prefer_swa: bool = True,
) -> ExportReport:
    """Export, check parity, and write ``out_path`` atomically (only if the check passes).

    Args:
        checkpoint_or_model: a checkpoint path, a loaded ``Checkpoint``, or a ``DensityNet``.
        out_path: the fp32 ``.onnx`` file to write.
        height: input H in pixels (default: the training size); W defaults to 2H.
        width: input W in pixels; must equal 2H.
        int8_calibration_dir: folder of 2:1 panoramas for static int8 quantisation (read
            before exporting, so a bad folder fails fast).
        int8_out_path: where the int8 model goes (default ``<out stem>.int8.onnx``).
        name: model name in the metadata (default ``seg2reg-<backbone>-<H>x<W>``, a baseline
            ``seg2reg-<decoder>-<backbone>-<H>x<W>``).
        prefer_swa: export the SWA weights when the checkpoint has them.

    Raises:
        InvalidCheckpointError, InvalidParameterError: bad checkpoint or size, or int8 asked of a
            baseline.
        ExportError: export failed or the parity check failed (nothing is written).
    """
    out_path = Path(out_path)
    int8_path = Path(int8_out_path) if int8_out_path else out_path.with_suffix(".int8.onnx")
    _check_int8_path(int8_path, out_path, checkpoint_or_model, int8_calibration_dir is not None)
    network, training = _resolve_model(checkpoint_or_model, prefer_swa)
    height, width = _input_size(network, height, width)
    if int8_calibration_dir is not None and not DECODERS.lookup(network.config.decoder).int8_export:
        quantisable = ", ".join(name for name, decoder in DECODERS.items() if decoder.int8_export)
        raise InvalidParameterError(
            f"int8 export is for {quantisable} models only, this one is {network.config.decoder}"
        )
    metadata = _metadata(network, height, width, name, training)
    calibration = None
    if int8_calibration_dir is not None:
        from seg2reg.model.quantize import load_calibration_images, quantize_int8

        calibration = load_calibration_images(Path(int8_calibration_dir), height, width)
    report = _write_checked(UInt8DensityModel(network).eval(), out_path, metadata)
    if calibration is None:
        return report
    int8 = quantize_int8(out_path, int8_path, calibration, metadata)
    return dataclasses.replace(report, int8=int8)


def _check_int8_path(int8_path: Path, out_path: Path, source: ModelSource, asked: bool) -> None:
    """The int8 model's path is a ``.onnx`` file apart from the fp32 model and the checkpoint (it
    replaced either without a word); checked only when an int8 model is asked for (``asked``)."""
    if not asked:
        return
    if int8_path.suffix.lower() != ".onnx" or int8_path.is_dir():
        raise InvalidParameterError(f"the int8 model's path {int8_path}: name the .onnx file to write")
    taken = [out_path] + ([Path(source)] if isinstance(source, (str, os.PathLike)) else [])
    if any(int8_path.resolve() == path.resolve() for path in taken):
        raise InvalidParameterError(
            f"the int8 model's path {int8_path} is the fp32 model's or the checkpoint's: it would overwrite it"
        )
