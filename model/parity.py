"""Compare two models on the same panoramas: their outputs and the layouts derived from them.

Used by ``seg2reg export-onnx`` to check torch against onnxruntime (fp32) and fp32 against
int8. A model's outputs are a Seg2Reg logit map, or any decoder's ``NetworkOutputs`` (a mapping
of its output names, ``seg2reg.service.core.decoders.outputs``); the differences are taken over all
of them. Layouts come from the runtime's own post-processing of the decoder
(``seg2reg.service.core.decoders.decode_layout``) and are compared by floor-plan 2D IoU
(``seg2reg.service.core.metrics.iou_2d``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Optional, Sequence, Union

import numpy as np
from numpy.typing import NDArray

from seg2reg.evaluation.evaluate import SCORING_OPTIONS
from seg2reg.service.core.decoders import decode_layout
from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.metrics import InvalidPolygonError, iou_2d

Outputs = Union[NDArray[np.float32], Mapping[str, NDArray[np.float32]]]
"""A Seg2Reg (h, w) logit map, or a decoder's ``NetworkOutputs``."""

LogitFunction = Callable[[NDArray[np.uint8]], Outputs]
"""(H, W, 3) uint8 RGB → the model's ``Outputs`` (a Seg2Reg model: (h, w) float32 logits)."""


@dataclass(frozen=True)
class ParityCase:
    """One input compared between a reference and a candidate model.

    Attributes:
        name: input name (``"random"``, ``"smooth"``, ``"synthetic_room"``, a file stem).
        max_abs_diff: max |candidate − reference| over the logit map (over every output).
        max_abs_logit: max |reference| (the scale the difference is relative to).
        correlation: Pearson correlation of the two logit maps (of all outputs, concatenated).
        layout_iou_2d: floor-plan IoU of the two layouts; ``None`` when the reference
            logits describe no valid room (see ``layout_note``).
        layout_note: why the layout was not compared, else ``""``.
        float32_noise: max |float32 − float64| of the reference itself on this input, when
            measured (the export check does so when the plain tolerance is exceeded).
        layout_stability: the lowest 2D IoU between the reference's layout and the layouts
            of the reference logits plus noise up to the tolerance, when measured (the export
            check does so when ``layout_iou_2d`` is below its bound): how far an exact export
            could move this input's layout. An ill-conditioned density (a random image's)
            moves its layout under noise far below the logit tolerance.
    """

    name: str
    max_abs_diff: float
    max_abs_logit: float
    correlation: float
    layout_iou_2d: Optional[float]
    layout_note: str = ""
    float32_noise: Optional[float] = None
    layout_stability: Optional[float] = None

    def describe(self) -> str:
        """One line for the CLI report."""
        layout = f"layout 2D IoU {self.layout_iou_2d:.5f}" if self.layout_iou_2d is not None else self.layout_note
        if self.layout_stability is not None:
            layout += f" (reference under noise up to the tolerance: {self.layout_stability:.5f})"
        noise = "" if self.float32_noise is None else f", reference float32 vs float64 {self.float32_noise:.2e}"
        return (
            f"{self.name:>16}: max |Δlogit| {self.max_abs_diff:.2e} (max |logit| {self.max_abs_logit:.3g}{noise}), "
            f"corr {self.correlation:.6f}, {layout}"
        )


def synthetic_inputs(height: int, width: int, seed: int = 0) -> dict[str, NDArray[np.uint8]]:
    """The standard parity inputs, each (H, W, 3) uint8 RGB.

    * ``random``: uniform noise.
    * ``smooth``: low-frequency colour waves (no high frequencies at all).
    * ``synthetic_room``: a rendered room panorama (``seg2reg.data.synth``).
    """
    from seg2reg.data.synth import generate_sample

    rng = np.random.default_rng(seed)
    rows, cols = np.meshgrid(np.linspace(0, np.pi, height), np.linspace(0, 2 * np.pi, width), indexing="ij")
    smooth = np.stack([np.sin(rows + phase) * np.cos(2 * cols + phase) for phase in (0.0, 1.0, 2.0)], axis=-1)
    return {
        "random": rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8),
        "smooth": np.round(127.5 + 120 * smooth).astype(np.uint8),
        "synthetic_room": generate_sample(seed, height, width).image,
    }


def as_outputs(outputs: Outputs) -> dict[str, NDArray[np.float32]]:
    """``outputs`` as a mapping (a bare logit map becomes ``{"logits": map}``)."""
    return {"logits": outputs} if isinstance(outputs, np.ndarray) else dict(outputs)


def _layout_iou(
    reference: Mapping[str, NDArray[np.float32]], candidate: Mapping[str, NDArray[np.float32]], decoder: str
) -> tuple[Optional[float], str]:
    try:
        reference_layout = decode_layout(decoder, reference, SCORING_OPTIONS)
    except NoValidLayoutError as exc:
        return None, f"layout n/a (reference outputs give no room: {exc.message})"
    try:
        candidate_layout = decode_layout(decoder, candidate, SCORING_OPTIONS)
    except NoValidLayoutError:
        return 0.0, "candidate logits give no room"
    try:
        return iou_2d(candidate_layout.floor_polygon, reference_layout.floor_polygon), ""
    except InvalidPolygonError as exc:
        return 0.0, f"invalid polygon: {exc}"


STABILITY_DRAWS = 8
"""Noise draws per amplitude in ``layout_stability`` (the lowest IoU over all of them is kept)."""


def layout_stability(
    reference: Outputs, amplitudes: Sequence[float], seed: int = 0, decoder: str = "seg2reg"
) -> Optional[float]:
    """The lowest 2D IoU between the layout of the ``reference`` outputs (a Seg2Reg (h, w) logit
    map) and those of ``reference + a · s``, s random ±1 values on every output, over
    ``STABILITY_DRAWS`` draws at each amplitude ``a``.

    An ill-conditioned layout flips on noise of any size, so the export's own |Δlogit| is one of
    the amplitudes: three draws at the tolerance alone once missed a flip that half the draws at
    the export's |Δlogit| showed, and a fine-tuned model that matched torch was not written.

    Returns:
        The IoU, or None when ``reference`` gives no room.
    """
    outputs = as_outputs(reference)
    try:
        base = decode_layout(decoder, outputs, SCORING_OPTIONS).floor_polygon
    except NoValidLayoutError:
        return None
    rng = np.random.default_rng(seed)
    signs = np.array([-1.0, 1.0], dtype=np.float32)
    ious = []
    for amplitude in np.repeat(np.asarray(amplitudes, dtype=np.float32), STABILITY_DRAWS):
        moved_outputs = {
            name: (value + amplitude * rng.choice(signs, size=value.shape)).astype(np.float32)
            for name, value in outputs.items()
        }
        try:
            moved = decode_layout(decoder, moved_outputs, SCORING_OPTIONS).floor_polygon
            ious.append(iou_2d(moved, base))
        except (NoValidLayoutError, InvalidPolygonError):
            ious.append(0.0)
    return float(min(ious))


def compare(name: str, reference: Outputs, candidate: Outputs, decoder: str = "seg2reg") -> ParityCase:
    """Compare two models' outputs of the same input: (h, w) logit maps, or ``decoder``'s outputs."""
    reference_outputs, candidate_outputs = as_outputs(reference), as_outputs(candidate)
    if reference_outputs.keys() != candidate_outputs.keys():
        raise ValueError(f"{name}: output names differ: {sorted(reference_outputs)} vs {sorted(candidate_outputs)}")
    for key, value in reference_outputs.items():
        if value.shape != candidate_outputs[key].shape:
            raise ValueError(f"{name}: {key} shapes differ: {value.shape} vs {candidate_outputs[key].shape}")
    flat_reference = np.concatenate([np.asarray(v, np.float64).ravel() for v in reference_outputs.values()])
    flat_candidate = np.concatenate([np.asarray(candidate_outputs[k], np.float64).ravel() for k in reference_outputs])
    if flat_reference.std() > 0 and flat_candidate.std() > 0:
        correlation = float(np.corrcoef(flat_reference, flat_candidate)[0, 1])
    else:
        correlation = 1.0 if np.array_equal(flat_reference, flat_candidate) else 0.0

    def float32(outputs: Mapping[str, NDArray]) -> dict[str, NDArray[np.float32]]:
        return {k: np.asarray(v, dtype=np.float32) for k, v in outputs.items()}

    iou, note = _layout_iou(float32(reference_outputs), float32(candidate_outputs), decoder)
    return ParityCase(
        name=name,
        max_abs_diff=float(np.abs(flat_candidate - flat_reference).max()),
        max_abs_logit=float(np.abs(flat_reference).max()),
        correlation=correlation,
        layout_iou_2d=iou,
        layout_note=note,
    )


def compare_models(
    reference: LogitFunction, candidate: LogitFunction, images: dict[str, NDArray[np.uint8]], decoder: str = "seg2reg"
) -> tuple[ParityCase, ...]:
    """Run both models on every image and compare (see ``compare``)."""
    return tuple(compare(name, reference(image), candidate(image), decoder) for name, image in images.items())
