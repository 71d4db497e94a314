"""Validation: the Seg2Reg losses and the layout metrics of the NumPy engine on held-out rooms.

Each validation image goes through the production path: float64 logits →
``seg2reg.service.layout.density_to_layout`` (primary + secondary cameras + merge, canonical
units) → ``seg2reg.service.metrics.score_layout`` against the ground truth. A prediction
that yields no valid layout scores 0 in the IoU means and is counted in ``val_invalid``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Callable

import numpy as np
import torch

from seg2reg.data.sample import LayoutSample
from seg2reg.evaluation.evaluate import SCORING_OPTIONS
from seg2reg.model import losses
from seg2reg.model.training.data import Batch
from seg2reg.service.errors import NoValidLayoutError
from seg2reg.service.layout import density_to_layout
from seg2reg.service.metrics import score_layout

Normalizer = Callable[[torch.Tensor], torch.Tensor]


def layout_scores(logits: np.ndarray, sample: LayoutSample) -> tuple[float, float, bool]:
    """(2D IoU, 3D IoU, valid) of one (H, W) logit map against its sample's layout."""
    try:
        layout = density_to_layout(logits.astype(np.float64), SCORING_OPTIONS)
    except NoValidLayoutError:
        return 0.0, 0.0, False
    score = score_layout(layout.floor_polygon, layout.layout_height, sample.floor_polygon, sample.layout_height)
    if not score.valid:
        return 0.0, 0.0, False
    return float(score.iou_2d), float(score.iou_3d), True


@torch.no_grad()
def validate(
    model: torch.nn.Module,
    normalize: Normalizer,
    batches: Iterable[Batch],
    weights: losses.LossWeights,
    settings: losses.RenderingSettings,
    device: torch.device,
) -> dict[str, float]:
    """Mean losses and layout metrics over ``batches`` (the model is left in eval mode).

    Returns:
        ``val_loss``, ``val_loss_primary``, ``val_loss_secondary``, ``val_loss_segmentation``,
        ``val_iou_2d``, ``val_iou_3d`` (invalid layouts count 0), ``val_invalid`` (count) and
        ``val_images``.
    """
    model.eval()
    totals: dict[str, float] = {}
    ious_2d: list[float] = []
    ious_3d: list[float] = []
    invalid = 0
    for batch in batches:
        logits = model(normalize(batch.images.to(device)))
        result = losses.seg2reg_losses(logits, batch.targets.to(device), weights, settings)
        for name, value in result.as_floats().items():
            totals[name] = totals.get(name, 0.0) + value * len(batch.samples)
        for sample_logits, sample in zip(logits[:, 0].double().cpu().numpy(), batch.samples):
            iou_2d, iou_3d, valid = layout_scores(sample_logits, sample)
            ious_2d.append(iou_2d)
            ious_3d.append(iou_3d)
            invalid += not valid
    n = len(ious_2d)
    if n == 0:
        return {}
    metrics = {f"val_{name}": value / n for name, value in totals.items()}
    metrics.update(
        val_iou_2d=float(np.mean(ious_2d)),
        val_iou_3d=float(np.mean(ious_3d)),
        val_invalid=float(invalid),
        val_images=float(n),
    )
    return metrics
