"""The HorizonNet-style baseline decoder (Sun et al., "HorizonNet", CVPR 2019) on the shared backbone.

Per image column it predicts the latitude of the ceiling–wall boundary v_c and of the floor–wall
boundary v_f (radians, ``equirect``: positive downward) and a corner logit; the runtime turns them
into a layout (``seg2reg.service.core.decoders.horizonnet``).

Network: ``columns.ColumnHead`` (the pyramid squeezed over its height, a 1-D convolutional
decoder in place of HorizonNet's bi-LSTM) with 3 outputs per column, the boundaries regressed
directly (their initial bias −0.5 / +0.5 rad, a room around the camera), the corner as a logit
(initial bias ``CORNER_BIAS``, about HorizonNet's target mean).

Loss (HorizonNet's): L = w_b · L1(v̂, v*) + w_c · BCE(ĉ, c*), the means over columns and both
boundaries, resp. columns. The targets come from the same ``LayoutTargets`` as Seg2Reg's:
v* = ``render.boundary_latitudes`` of the floor depths and the layout height, c* the corner map
of the data pipeline (``geometry.boundary.corner_probability_map``: 0.96^d at the seen corners).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from seg2reg.model import render
from seg2reg.model.decoders.columns import ColumnHead, column_decoder
from seg2reg.model.losses import DecoderLosses, LayoutTargets, LossWeights
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL

BOUNDARY_BIAS = (-0.5, 0.5)
"""Initial ceiling and floor latitudes, radians."""

CORNER_BIAS = -2.0
"""Initial corner logit (probability 0.12)."""


class HorizonNetHead(ColumnHead):
    """Pyramid → (boundaries (B, 2, W) radians, corner logits (B, 1, W)); ``ColumnHead``'s arguments."""

    NAME = "horizonnet"
    OUTPUT_BIAS = (*BOUNDARY_BIAS, CORNER_BIAS)

    def forward(self, features: list[torch.Tensor], output_size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """4 pyramid maps and (H, W) → ((B, 2, W) ceiling/floor latitudes, (B, 1, W) corner logits)."""
        values = self.columns(features, output_size)
        return values[:, :2], values[:, 2:]


def runtime_outputs(outputs: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """The graph outputs ``boundaries`` and ``corners`` (probabilities) of the training outputs."""
    boundaries, corner_logits = outputs
    return boundaries, torch.sigmoid(corner_logits)


@dataclass(frozen=True)
class HorizonNetLosses(DecoderLosses):
    """The total loss and its terms (scalar tensors; only ``total`` is weighted)."""

    boundary: torch.Tensor
    corner: torch.Tensor


def target_latitudes(targets: LayoutTargets) -> torch.Tensor:
    """(B, 2, W) true ceiling and floor latitudes of a batch (columns that see no wall: at far)."""
    if targets.layout_height is None:
        raise InvalidParameterError("the HorizonNet loss needs LayoutTargets.layout_height")
    depth = targets.floor_depth.clamp(max=FAR_CANONICAL)
    return torch.stack(render.boundary_latitudes(depth, targets.layout_height), dim=1)


def horizonnet_losses(
    outputs: tuple[torch.Tensor, torch.Tensor], targets: LayoutTargets, weights: LossWeights = LossWeights()
) -> HorizonNetLosses:
    """HorizonNet's loss of a batch (module docstring); ``weights.boundary`` and ``weights.corner``.

    Raises:
        InvalidParameterError: the targets lack the layout height or the corner map.
    """
    boundaries, corner_logits = outputs
    if targets.corner_map is None:
        raise InvalidParameterError("the HorizonNet loss needs LayoutTargets.corner_map")
    boundary = F.l1_loss(boundaries, target_latitudes(targets).to(boundaries.dtype))
    corner = F.binary_cross_entropy_with_logits(corner_logits[:, 0], targets.corner_map.to(corner_logits.dtype))
    return HorizonNetLosses(weights.boundary * boundary + weights.corner * corner, boundary, corner)


DECODER = column_decoder(
    "horizonnet", HorizonNetHead, horizonnet_losses, runtime_outputs=runtime_outputs, corner_map=True
)
