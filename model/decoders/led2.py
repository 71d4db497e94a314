"""The LED²-Net-style baseline decoder (Wang et al., "LED²-Net", CVPR 2021) on the shared backbone.

Per image column it predicts the horizon depth r, the horizontal distance from the camera to the
wall in canonical units (the camera 1.6 above the floor, ``equirect``; LED²-Net fixes the camera
height at 1.6 likewise), and for the whole panorama one floor-to-ceiling height h (the
representation the Seg2Reg paper's supplementary attributes to LGT-Net). The runtime turns them
into a layout (``seg2reg.service.core.decoders.led2``).

Network: ``columns.ColumnHead`` with 2 values per column: r = softplus(a) + ``MIN_DEPTH``, and
h = 1.6 + softplus(mean over the columns of b) + ``MIN_DEPTH`` (the camera always below the
ceiling). The initial biases give r ≈ 2.6 and h ≈ 2.6.

Loss — LED²-Net's layout depth: the room the prediction describes (walls at r, floor at z = 1.6,
ceiling at z = 1.6 − h) is rendered along the ray of every image row of every column
(``render.column_layout_depth``: the distance to the first of the three surfaces) and compared,
L1, with the same rendering of the true room::

    L = w_d · mean over rows, columns | d(v; r̂, ĥ) − d(v; r*, h*) |

r* and h* come from the same ``LayoutTargets`` as Seg2Reg's (the floor depths, clamped to
``FAR_CANONICAL`` where a column sees no wall, and the layout height). The gradient reaches r
through the wall rows and h through the ceiling rows; the floor rows depend on neither. The
latitude error of the boundaries that r̂ and ĥ render (``render.boundary_latitudes``) is reported
beside it (``loss_boundary``, not part of the loss).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from seg2reg.model import render
from seg2reg.model.decoders.columns import ColumnHead, column_decoder
from seg2reg.model.decoders.horizonnet import target_latitudes
from seg2reg.model.losses import DecoderLosses, LayoutTargets, LossWeights
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.raymarch import FAR_CANONICAL

MIN_DEPTH = 1e-3
"""Smallest horizon depth and camera-to-ceiling distance the head can output, canonical units."""

DEPTH_BIAS = 2.5
"""Initial depth pre-activation: softplus(2.5) ≈ 2.58."""

HEIGHT_BIAS = 0.54
"""Initial height pre-activation: 1.6 + softplus(0.54) ≈ 2.6."""


class Led2Head(ColumnHead):
    """Pyramid → (horizon depth (B, 1, W), layout height (B, 1)), canonical units; ``ColumnHead``'s
    arguments."""

    NAME = "led2"
    OUTPUT_BIAS = (DEPTH_BIAS, HEIGHT_BIAS)

    def forward(self, features: list[torch.Tensor], output_size: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
        """4 pyramid maps and (H, W) → ((B, 1, W) horizon depth, (B, 1) layout height)."""
        values = self.columns(features, output_size)
        depth = F.softplus(values[:, :1]) + MIN_DEPTH
        height = equirect.CANONICAL_CAMERA_HEIGHT + F.softplus(values[:, 1].mean(dim=-1, keepdim=True)) + MIN_DEPTH
        return depth, height


@dataclass(frozen=True)
class Led2Losses(DecoderLosses):
    """The total loss, its one term and the diagnostic boundary error (scalar tensors)."""

    layout_depth: torch.Tensor
    boundary: torch.Tensor


def row_latitudes(height: int, *, dtype: torch.dtype, device: torch.device | str) -> torch.Tensor:
    """(H,) elevation v of every image row's centre, radians (``equirect.row_to_v``)."""
    return torch.as_tensor(equirect.row_to_v(np.arange(height), height), dtype=dtype, device=device)


def led2_losses(
    outputs: tuple[torch.Tensor, torch.Tensor], targets: LayoutTargets, weights: LossWeights = LossWeights()
) -> Led2Losses:
    """LED²-Net's layout-depth loss of a batch (module docstring); ``weights.layout_depth``.

    The rays are the W/2 rows of the W-wide panorama (the network input's rows).
    """
    depth, height = outputs
    true_latitudes = target_latitudes(targets)  # checks the layout height
    true_depth = targets.floor_depth.clamp(max=FAR_CANONICAL).to(depth.dtype)
    true_height = targets.layout_height.to(depth.dtype)
    v = row_latitudes(depth.shape[-1] // 2, dtype=depth.dtype, device=depth.device)
    rendered = render.column_layout_depth(depth[:, 0], height[:, 0], v)
    truth = render.column_layout_depth(true_depth, true_height, v)
    layout_depth = F.l1_loss(rendered, truth)
    with torch.no_grad():
        boundary = F.l1_loss(torch.stack(render.boundary_latitudes(depth[:, 0], height[:, 0]), 1), true_latitudes)
    return Led2Losses(weights.layout_depth * layout_depth, layout_depth, boundary)


DECODER = column_decoder("led2", Led2Head, led2_losses)
