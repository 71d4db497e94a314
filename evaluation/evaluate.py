"""``seg2reg evaluate``: score an ONNX model on a labelled dataset (2D/3D IoU, height error,
corner count, corner and pixel error).

Every prediction is made at the canonical camera height 1.6, so predicted and
ground-truth layouts share units. Each image is scored twice from one network pass:
primary polygon only, and merged with secondary cameras (the default pipeline). The polygon
scored is the raw merged one by default (``SCORING_OPTIONS``, the paper's evaluation) or, with
``polygon="walls"``, its wall-line regularisation (``service.core.geometry.walls``).

Besides the IoUs: the corner count (``service.metrics.corner_count``) against the truth's —
the share of images with exactly the true count and within ±1 — and HorizonNet's corner error
(CE) and pixel error (PE) in the 512 × 1024 panorama (``service.metrics_image``, after
LayoutNet, Zou et al. CVPR 2018, and HorizonNet, Sun et al. CVPR 2019).

A prediction the engine cannot turn into a valid polygon is **reported** (``n_invalid``
and the per-sample ``invalid_reason``) and scores 0 in the means — never silently.
Buckets follow HorizonNet's evaluation: ground-truth corner count 4, 6, 8, 10+, odd; a
second breakdown groups images by how much of the room the camera sees past its walls
(``service.metrics.visible_iou_2d``, the score of a prediction that recovers exactly the
visible walls): "whole" (≥ 0.999), "most" (0.9–0.999), "part" (< 0.9), "unknown" (camera
outside the ground-truth polygon).

Each mode's summary also says how well ``Layout.confidence`` (the estimated IoU) ranks and
predicts the true 2D IoU (``evaluation.reliability``): Spearman's ρ, the AUROC of "IoU < 0.7"
and a reliability table (confidence bins against mean true IoU), over the valid layouts.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

from seg2reg.data.registry import build_dataset, list_datasets
from seg2reg.data.sample import LayoutSample
from seg2reg.evaluation.reliability import confidence_report
from seg2reg.service.core.errors import InvalidParameterError, NoValidLayoutError
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.metrics import corner_count, score_layout, visible_iou_2d
from seg2reg.service.core.metrics_image import image_errors_pct
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.runtime.predictor import LayoutPredictor


def dataset_kinds() -> list[str]:
    """The registry kinds read from a folder or file that ``seg2reg evaluate --root`` names
    (``DatasetKind.reads_root``), those registered with ``register_dataset`` included."""
    return list_datasets(reads_root=True)


MODES = ("primary", "secondary")
"""Scoring modes: the primary polygon alone, and merged with secondary cameras."""

VISIBILITY_BUCKETS = ("whole", "most", "part", "unknown")
_WHOLE_VISIBLE = 0.999
_MOST_VISIBLE = 0.9


@dataclass(frozen=True)
class ModeResult:
    """One layout of one image, scored.

    Attributes:
        iou_2d, iou_3d: in [0, 1]; 0 when the prediction is invalid.
        height_error: h_pred − h_true, canonical units (metres at a 1.6 m camera); positive
            when the predicted room is too tall.
        height_abs_error: |h_pred − h_true|, canonical units.
        height_rel_error: |h_pred − h_true| / h_true.
        invalid_reason: why no valid polygon came out, else None.
        plan_source: the plane the plan was traced from ("ceiling" or "floor"); None when the
            engine found no room.
        plane_agreement: the layout's IoU of its floor and ceiling reads, None likewise (and for a
            decoder with one read, ``led2``).
        corners: the predicted polygon's corner count (``corner_count``), None when invalid.
        corner_count_error: predicted − true corner count, None when invalid.
        corner_error_pct: CE, % of the image diagonal (``metrics_image``), None when invalid.
        pixel_error_pct: PE, % of the pixels (``metrics_image``), None when invalid.
        confidence: the layout's ``confidence`` (estimated 2D IoU), None when invalid or for a
            baseline decoder.
    """

    iou_2d: float
    iou_3d: float
    height_error: Optional[float]
    height_abs_error: Optional[float]
    height_rel_error: Optional[float]
    invalid_reason: Optional[str] = None
    plan_source: Optional[str] = None
    plane_agreement: Optional[float] = None
    corners: Optional[int] = None
    corner_count_error: Optional[int] = None
    corner_error_pct: Optional[float] = None
    pixel_error_pct: Optional[float] = None
    confidence: Optional[float] = None


@dataclass(frozen=True)
class SampleResult:
    """The scores of one image in both modes, and its predicted layouts (canonical units).

    ``visible_iou_2d`` is the ground truth's visible IoU (None: camera outside its polygon).
    """

    name: str
    true_corners: int
    visible_iou_2d: Optional[float]
    primary: ModeResult
    secondary: ModeResult
    layouts: dict[str, Optional[Layout]]


def corner_bucket(n_corners: int) -> str:
    """HorizonNet's corner-count bucket: "4", "6", "8", "10+" or "odd"."""
    if n_corners % 2:
        return "odd"
    return "10+" if n_corners >= 10 else str(n_corners)


def visibility_bucket(visible_iou: Optional[float]) -> str:
    """One of ``VISIBILITY_BUCKETS`` for a ground-truth visible IoU (module docstring)."""
    if visible_iou is None:
        return "unknown"
    if visible_iou >= _WHOLE_VISIBLE:
        return "whole"
    return "most" if visible_iou >= _MOST_VISIBLE else "part"


def load_dataset(
    kind: str, root: Path, *, zind_layout: str = "raw", zind_all_panos: bool = False, image_height: Optional[int] = None
) -> Sequence[LayoutSample]:
    """Samples of a labelled dataset folder (or one MatterportLayout JSON file for ``mp3d-json``),
    through the dataset registry (``seg2reg.data.registry``).

    Args:
        kind: one of ``dataset_kinds()``.
        root: dataset folder (``synthetic``: a ``seg2reg synth`` output; ``zind``: a tour or
            dataset folder; ``horizonnet``: ``img/`` + ``label_cor/``; ``mp3d-json``: a
            ``.json`` label, a folder of labels with images beside them, or ``image/`` +
            ``label/``).
        zind_layout: ZInD polygon: "raw", "complete" or "visible".
        zind_all_panos: ZInD: secondary panos too (default: primary panos only); always
            panos inside their room.
        image_height: resize images to ``image_height`` × 2·``image_height`` on load.
    """
    if kind not in dataset_kinds():
        raise InvalidParameterError(f"unknown dataset kind {kind!r}; choose one of {', '.join(dataset_kinds())}")
    options: dict[str, object] = {"root": root}
    if kind == "zind":
        options.update(layout=zind_layout, primary_only=not zind_all_panos, inside_only=True)
    return build_dataset(kind, options, image_height)


def score_mode(layout: Optional[Layout], sample: LayoutSample, invalid: Optional[str]) -> ModeResult:
    """Score one predicted layout (None when the engine found no room) against ``sample``."""
    if layout is None:
        return ModeResult(0.0, 0.0, None, None, None, invalid)
    score = score_layout(layout.floor_polygon, layout.layout_height, sample.floor_polygon, sample.layout_height)
    error = layout.layout_height - sample.layout_height
    heights = (error, abs(error), abs(error) / sample.layout_height)
    agreement = None if layout.plane_agreement is None else float(layout.plane_agreement)
    plan = {"plan_source": layout.plan_source, "plane_agreement": agreement}
    if not score.valid:
        return ModeResult(0.0, 0.0, *heights, score.invalid_reason, **plan)
    errors = image_errors_pct(layout.floor_polygon, layout.layout_height, sample.floor_polygon, sample.layout_height)
    image = {
        "corners": score.corner_count_pred,
        "corner_count_error": int(score.corner_count_pred) - score.corner_count_true,
        "corner_error_pct": errors.corner_error_pct,
        "pixel_error_pct": errors.pixel_error_pct,
        "confidence": layout.confidence,
    }
    return ModeResult(float(score.iou_2d), float(score.iou_3d), *heights, **plan, **image)


SCORING_OPTIONS = LayoutOptions(simplify_m=0.0, polygon="raw", align="off")
"""How layouts are scored: the raw merged polygon with every rendered vertex kept, as the paper
evaluates, at the canonical 1.6 m camera (labels are in canonical units), on the image as given
(no upright alignment: the labels are in the image's own frame). Training validation and the ONNX
parity check score with it too; ``replace(polygon="walls")`` scores the walls."""


def evaluate_sample(
    predictor: LayoutPredictor, sample: LayoutSample, options: LayoutOptions = SCORING_OPTIONS
) -> SampleResult:
    """Run the network once (``options.test_time_views`` views) and score the primary-only and
    secondary-camera layouts (``options`` with ``secondary`` off and on). A baseline decoder
    (``seg2reg.service.core.decoders``) has no secondary cameras: its two modes are the same layout."""
    outputs = predictor.predict_outputs(sample.image, options).outputs
    results: dict[str, ModeResult] = {}
    layouts: dict[str, Optional[Layout]] = {}
    for mode in MODES:
        try:
            layout: Optional[Layout] = predictor.layout_from_outputs(
                outputs, options.replace(secondary=mode == "secondary")
            )
            reason = None
        except NoValidLayoutError as exc:
            layout, reason = None, f"no_valid_layout: {exc.message}"
        layouts[mode] = layout
        results[mode] = score_mode(layout, sample, reason)
    return SampleResult(
        sample.name,
        corner_count(sample.floor_polygon),
        visible_iou_2d(sample.floor_polygon),
        results["primary"],
        results["secondary"],
        layouts,
    )


def _means(results: Sequence[ModeResult]) -> dict[str, object]:
    signed = [r.height_error for r in results if r.height_error is not None]
    heights = [r.height_abs_error for r in results if r.height_abs_error is not None]
    relative = [r.height_rel_error for r in results if r.height_rel_error is not None]
    agreements = [r.plane_agreement for r in results if r.plane_agreement is not None]
    count_errors = [r.corner_count_error for r in results]
    return {
        "n": len(results),
        "n_invalid": sum(r.invalid_reason is not None for r in results),
        "iou_2d": float(np.mean([r.iou_2d for r in results])) if results else None,
        "iou_3d": float(np.mean([r.iou_3d for r in results])) if results else None,
        "height_bias": float(np.mean(signed)) if signed else None,
        "height_abs_error": float(np.mean(heights)) if heights else None,
        "height_rel_error": float(np.mean(relative)) if relative else None,
        "plane_agreement": float(np.mean(agreements)) if agreements else None,
        "n_ceiling_plans": sum(r.plan_source == "ceiling" for r in results),
        # Invalid predictions count as wrong corner counts; CE and PE average the valid ones.
        "corners_exact": float(np.mean([e == 0 for e in count_errors])) if results else None,
        "corners_within_1": float(np.mean([e is not None and abs(e) <= 1 for e in count_errors])) if results else None,
        "corner_error_pct": _mean_of([r.corner_error_pct for r in results]),
        "pixel_error_pct": _mean_of([r.pixel_error_pct for r in results]),
        "confidence": _mean_of([r.confidence for r in results]),
    }


def _mean_of(values: Sequence[Optional[float]]) -> Optional[float]:
    known = [v for v in values if v is not None]
    return float(np.mean(known)) if known else None


def _mean_visible(samples: Sequence[SampleResult]) -> Optional[float]:
    known = [s.visible_iou_2d for s in samples if s.visible_iou_2d is not None]
    return float(np.mean(known)) if known else None


def _mode_summary(samples: Sequence[SampleResult], mode: str) -> dict[str, object]:
    buckets = sorted({corner_bucket(s.true_corners) for s in samples})
    by_visibility = {
        name: [s for s in samples if visibility_bucket(s.visible_iou_2d) == name] for name in VISIBILITY_BUCKETS
    }
    results = [getattr(s, mode) for s in samples]
    return {
        **_means(results),
        "confidence_quality": confidence_report([r.confidence for r in results], [r.iou_2d for r in results]),
        "by_corners": {
            bucket: _means([getattr(s, mode) for s in samples if corner_bucket(s.true_corners) == bucket])
            for bucket in buckets
        },
        "by_visibility": {
            name: {**_means([getattr(s, mode) for s in chosen]), "visible_iou_2d": _mean_visible(chosen)}
            for name, chosen in by_visibility.items()
            if chosen
        },
    }


def summarise(samples: Sequence[SampleResult], header: dict[str, object]) -> dict[str, object]:
    """The report: top-level ``n``, ``iou_2d``, ``iou_3d``, corner-count accuracy, CE and PE
    (secondary mode), the mean ground-truth ``visible_iou_2d``, the confidence's quality
    (``confidence_quality``: Spearman ρ, AUROC of IoU < 0.7, reliability table), plus breakdowns by
    corner count and by visibility in both modes."""
    primary, secondary = _mode_summary(samples, "primary"), _mode_summary(samples, "secondary")
    return {
        **header,
        "n": len(samples),
        "iou_2d": secondary["iou_2d"],
        "iou_3d": secondary["iou_3d"],
        "height_abs_error": secondary["height_abs_error"],
        **{key: secondary[key] for key in ("corners_exact", "corners_within_1", "corner_error_pct", "pixel_error_pct")},
        "visible_iou_2d": _mean_visible(samples),
        "confidence_quality": secondary["confidence_quality"],
        "modes": {"primary": primary, "secondary": secondary},
        "samples": [
            {
                "name": s.name,
                "true_corners": s.true_corners,
                "visible_iou_2d": s.visible_iou_2d,
                "primary": asdict(s.primary),
                "secondary": asdict(s.secondary),
            }
            for s in samples
        ],
    }


def evaluate(
    predictor: LayoutPredictor,
    samples: Iterable[LayoutSample],
    on_sample: Callable[[LayoutSample, SampleResult], None] = lambda sample, result: None,
    limit: Optional[int] = None,
    options: LayoutOptions = SCORING_OPTIONS,
) -> list[SampleResult]:
    """Score every sample (at most ``limit``) with ``options`` (``SCORING_OPTIONS`` with the
    caller's plan source and views; its camera height must stay the canonical 1.6 m);
    ``on_sample`` sees each result (visualisation, progress)."""
    results = []
    for index, sample in enumerate(samples):
        if limit is not None and index >= limit:
            break
        result = evaluate_sample(predictor, sample, options)
        on_sample(sample, result)
        results.append(result)
    return results
