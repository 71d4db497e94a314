"""Compare two density models on the same panoramas: logits and the layouts derived from them.

Used by ``seg2reg export-onnx`` to check torch against onnxruntime (fp32) and fp32 against
int8. Layouts come from the runtime's own engine (``seg2reg.service.layout``) and are
compared by floor-plan 2D IoU (``seg2reg.service.metrics.iou_2d``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
from numpy.typing import NDArray

from seg2reg.evaluation.evaluate import SCORING_OPTIONS
from seg2reg.service.errors import NoValidLayoutError
from seg2reg.service.layout import density_to_layout
from seg2reg.service.metrics import InvalidPolygonError, iou_2d

LogitFunction = Callable[[NDArray[np.uint8]], NDArray[np.float32]]
"""(H, W, 3) uint8 RGB → (h, w) float32 logits."""


@dataclass(frozen=True)
class ParityCase:
    """One input compared between a reference and a candidate model.

    Attributes:
        name: input name (``"random"``, ``"smooth"``, ``"synthetic_room"``, a file stem).
        max_abs_diff: max |candidate − reference| over the logit map.
        max_abs_logit: max |reference| (the scale the difference is relative to).
        correlation: Pearson correlation of the two logit maps.
        layout_iou_2d: floor-plan IoU of the two layouts; ``None`` when the reference
            logits describe no valid room (see ``layout_note``).
        layout_note: why the layout was not compared, else ``""``.
        float32_noise: max |float32 − float64| of the reference itself on this input, when
            measured (the export check does so when the plain tolerance is exceeded).
        layout_stability: the lowest 2D IoU between the reference's layout and the layouts
            of the reference logits plus ± tolerance-sized noise, when measured (the export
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
            layout += f" (reference under tolerance-sized noise: {self.layout_stability:.5f})"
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


def _layout_iou(reference: NDArray[np.float32], candidate: NDArray[np.float32]) -> tuple[Optional[float], str]:
    try:
        reference_layout = density_to_layout(reference, SCORING_OPTIONS)
    except NoValidLayoutError as exc:
        return None, f"layout n/a (reference logits give no room: {exc.message})"
    try:
        candidate_layout = density_to_layout(candidate, SCORING_OPTIONS)
    except NoValidLayoutError:
        return 0.0, "candidate logits give no room"
    try:
        return iou_2d(candidate_layout.floor_polygon, reference_layout.floor_polygon), ""
    except InvalidPolygonError as exc:
        return 0.0, f"invalid polygon: {exc}"


STABILITY_DRAWS = 3
"""Noise draws per input in ``layout_stability`` (the lowest IoU over them is kept)."""


def layout_stability(reference: NDArray[np.float32], amplitude: float, seed: int = 0) -> Optional[float]:
    """The lowest 2D IoU between the layout of ``reference`` (h, w) logits and those of
    ``reference + amplitude · s``, s a random ±1 map, over ``STABILITY_DRAWS`` draws.

    Returns:
        The IoU, or None when ``reference`` gives no room.
    """
    try:
        base = density_to_layout(reference, SCORING_OPTIONS).floor_polygon
    except NoValidLayoutError:
        return None
    rng = np.random.default_rng(seed)
    ious = []
    for _ in range(STABILITY_DRAWS):
        signs = rng.choice(np.array([-1.0, 1.0], dtype=np.float32), size=reference.shape)
        try:
            moved = density_to_layout((reference + amplitude * signs).astype(np.float32), SCORING_OPTIONS).floor_polygon
            ious.append(iou_2d(moved, base))
        except (NoValidLayoutError, InvalidPolygonError):
            ious.append(0.0)
    return float(min(ious))


def compare(name: str, reference: NDArray[np.float32], candidate: NDArray[np.float32]) -> ParityCase:
    """Compare two (h, w) logit maps of the same input."""
    reference = np.asarray(reference, dtype=np.float64)
    candidate = np.asarray(candidate, dtype=np.float64)
    if reference.shape != candidate.shape:
        raise ValueError(f"{name}: logit shapes differ: {reference.shape} vs {candidate.shape}")
    if reference.std() > 0 and candidate.std() > 0:
        correlation = float(np.corrcoef(reference.ravel(), candidate.ravel())[0, 1])
    else:
        correlation = 1.0 if np.array_equal(reference, candidate) else 0.0
    iou, note = _layout_iou(reference.astype(np.float32), candidate.astype(np.float32))
    return ParityCase(
        name=name,
        max_abs_diff=float(np.abs(candidate - reference).max()),
        max_abs_logit=float(np.abs(reference).max()),
        correlation=correlation,
        layout_iou_2d=iou,
        layout_note=note,
    )


def compare_models(
    reference: LogitFunction, candidate: LogitFunction, images: dict[str, NDArray[np.uint8]]
) -> tuple[ParityCase, ...]:
    """Run both models on every image and compare (see ``compare``)."""
    return tuple(compare(name, reference(image), candidate(image)) for name, image in images.items())
