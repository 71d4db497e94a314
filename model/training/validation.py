"""Validation: the decoder's losses and the layout metrics of the NumPy runtime on held-out rooms.

Each validation image goes through the production path: the float64 outputs (Seg2Reg: the
logits) → ``seg2reg.service.core.decoders.decode_layout`` (Seg2Reg: ``density_to_layout``, primary +
secondary cameras + merge; a baseline: its own post-processing; canonical units) →
``seg2reg.service.core.metrics.score_layout`` against the ground truth, with ``SCORING_OPTIONS``. A
prediction that yields no valid layout scores 0 in the IoU means and is counted in ``val_invalid``.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Callable

import numpy as np
import torch

from seg2reg.data.sample import LayoutSample
from seg2reg.evaluation.evaluate import SCORING_OPTIONS
from seg2reg.model import decoders, losses
from seg2reg.model.training.data import Batch
from seg2reg.service.core.decoders import NetworkOutputs, decode_layout
from seg2reg.service.core.errors import NoValidLayoutError
from seg2reg.service.core.metrics import score_layout

Normalizer = Callable[[torch.Tensor], torch.Tensor]


def layout_scores(
    outputs: np.ndarray | NetworkOutputs, sample: LayoutSample, decoder: str = "seg2reg"
) -> tuple[float, float, bool]:
    """(2D IoU, 3D IoU, valid) of one image's outputs against its sample's layout: a Seg2Reg (H, W)
    logit map, or any decoder's ``NetworkOutputs``."""
    if isinstance(outputs, np.ndarray):
        outputs = {"logits": outputs}
    try:
        layout = decode_layout(decoder, {k: v.astype(np.float64) for k, v in outputs.items()}, SCORING_OPTIONS)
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
    decoder: str = "seg2reg",
) -> dict[str, float]:
    """Mean losses and layout metrics over ``batches`` (the model is left in eval mode).

    Returns:
        ``val_loss`` and the decoder's terms (Seg2Reg: ``val_loss_primary``,
        ``val_loss_secondary``, ``val_loss_segmentation``), ``val_iou_2d``, ``val_iou_3d``
        (invalid layouts count 0), ``val_invalid`` (count) and ``val_images``.
    """
    model.eval()
    totals: dict[str, float] = {}
    ious_2d: list[float] = []
    ious_3d: list[float] = []
    invalid = 0
    for batch in batches:
        outputs = model(normalize(batch.images.to(device)))
        result = decoders.decoder_losses(decoder, outputs, batch.targets.to(device), weights, settings)
        for name, value in result.as_floats().items():
            totals[name] = totals.get(name, 0.0) + value * len(batch.samples)
        for index, sample in enumerate(batch.samples):
            iou_2d, iou_3d, valid = layout_scores(decoders.numpy_outputs(decoder, outputs, index), sample, decoder)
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
