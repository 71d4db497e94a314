"""What training knows of one decoder: its head, its loss, and its graph outputs.

Each decoder's module (``seg2reg``, ``horizonnet``, ``led2``) defines one ``TrainingDecoder``,
``DECODER``; ``seg2reg.model.decoders`` registers them in ``DECODERS``. Its runtime twin of the
same name (``seg2reg.service.core.decoders.record.RuntimeDecoder``) names the graph outputs that
``runtime_outputs`` returns and post-processes them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Union

import torch
from torch import nn

from seg2reg.model import losses
from seg2reg.model.backbones.features import FeatureInfo

if TYPE_CHECKING:
    from seg2reg.model.network import DensityNetConfig

Outputs = Union[torch.Tensor, tuple[torch.Tensor, ...]]
"""A network's training outputs: Seg2Reg's (B, 1, H, W) logits, or a baseline's tuple."""


LossFunction = Callable[
    [Outputs, losses.LayoutTargets, losses.LossWeights, losses.RenderingSettings], losses.DecoderLosses
]
"""A decoder's training objective of a batch: outputs, targets, weights, rendering settings."""


def same_outputs(outputs: Outputs) -> Outputs:
    """The graph outputs of a decoder whose training outputs are them already."""
    return outputs


@dataclass(frozen=True)
class TrainingDecoder:
    """One decoder as training and export see it.

    Attributes:
        name: ``DensityNetConfig.decoder``, and the ``RuntimeDecoder`` of its graph outputs.
        build_head: the head on the backbone, sized by the config and the backbone's pyramid.
        losses: its training objective (``LossFunction``).
        runtime_outputs: its training outputs → its graph outputs, in the runtime record's order.
        secondary_cameras: its loss renders secondary cameras (the data pipeline draws none otherwise).
        corner_map: its loss reads ``LayoutTargets.corner_map``.
        any_input_height: it exports at any input height (else at its training height only).
        int8_export: ``export-onnx`` may quantise it to int8.
        names_exports: an export's default model name carries the decoder's name
            (``seg2reg-<decoder>-<backbone>-<H>x<W>``; Seg2Reg's keeps ``seg2reg-<backbone>-…``).
    """

    name: str
    build_head: Callable[["DensityNetConfig", FeatureInfo], nn.Module]
    losses: LossFunction
    runtime_outputs: Callable[[Outputs], Outputs] = same_outputs
    secondary_cameras: bool = False
    corner_map: bool = False
    any_input_height: bool = False
    int8_export: bool = False
    names_exports: bool = True
