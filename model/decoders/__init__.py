"""The decoders a ``DensityNet`` can carry on its backbone, selected by ``DensityNetConfig.decoder``.

Every decoder is one module here defining its ``TrainingDecoder`` (``record``: head, loss, graph
outputs and what the data pipeline and the export must do for it), registered in ``DECODERS``
below; its post-processing is the runtime's record of the same name
(``seg2reg.service.core.decoders``):

* ``seg2reg`` — the paper's all-MLP density head (``seg2reg.model.head``) and its volume-rendering
  losses (``seg2reg.model.losses``); the default (``seg2reg``).
* ``horizonnet`` — per-column boundary latitudes and corners, HorizonNet's loss (``horizonnet``).
* ``led2`` — per-column horizon depth and one height, LED²-Net's layout-depth loss (``led2``).

Each decoder's network outputs ("training outputs": a tensor, or a tuple of them) are what the
trainer's loss reads; ``runtime_outputs`` turns them into the runtime record's graph outputs (the
export), ``numpy_outputs`` into one sample's ``NetworkOutputs`` for the runtime's
``decode_layout`` (validation, parity). The same data, the same augmentation and the same trainer
serve all of them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from seg2reg.model import losses
from seg2reg.model.backbones.features import FeatureInfo
from seg2reg.model.decoders import horizonnet, led2, seg2reg
from seg2reg.model.decoders.record import Outputs, TrainingDecoder
from seg2reg.service.core import decoders as runtime
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.registry import Registry

if TYPE_CHECKING:
    from seg2reg.model.network import DensityNetConfig

DECODERS: Registry[TrainingDecoder] = Registry(
    "decoder", (seg2reg.DECODER, horizonnet.DECODER, led2.DECODER), InvalidParameterError
)
"""The registry: every decoder a network can be trained with, by name (``lookup``:
``InvalidParameterError``)."""


def build_head(config: DensityNetConfig, feature_info: FeatureInfo) -> nn.Module:
    """The head ``config.decoder`` names, sized by the config (``head_dim``/``head_stride`` for
    Seg2Reg, ``column_dim`` and ``input_height`` for the baselines)."""
    return DECODERS.lookup(config.decoder).build_head(config, feature_info)


def float_outputs(outputs: Outputs) -> Outputs:
    """The outputs in float32 (after a bfloat16 autocast forward)."""
    return outputs.float() if isinstance(outputs, torch.Tensor) else tuple(o.float() for o in outputs)


def decoder_losses(
    decoder: str,
    outputs: Outputs,
    targets: losses.LayoutTargets,
    weights: losses.LossWeights = losses.LossWeights(),
    settings: losses.RenderingSettings = losses.RenderingSettings(),
) -> losses.DecoderLosses:
    """The decoder's training objective of a batch (``TrainingDecoder.losses``)."""
    return DECODERS.lookup(decoder).losses(outputs, targets, weights, settings)


def runtime_outputs(decoder: str, outputs: Outputs) -> Outputs:
    """The graph outputs (the runtime record's ``outputs``, in order) of the training outputs;
    Seg2Reg's logits unchanged, so its exported graph is what it always was."""
    return DECODERS.lookup(decoder).runtime_outputs(outputs)


def numpy_outputs(decoder: str, outputs: Outputs, index: int) -> dict[str, NDArray[np.float64]]:
    """Sample ``index``'s ``NetworkOutputs`` (float64, batch axis dropped: a map (h, w), columns
    (C, W), a scalar (C,)) of a batch's training outputs."""
    graph = runtime_outputs(decoder, outputs)
    tensors = (graph,) if isinstance(graph, torch.Tensor) else graph
    return {
        spec.name: spec.sample(tensor, index).detach().double().cpu().numpy()
        for spec, tensor in zip(runtime.DECODERS.lookup(decoder).outputs, tensors)
    }


__all__ = [
    "DECODERS",
    "Outputs",
    "TrainingDecoder",
    "build_head",
    "decoder_losses",
    "float_outputs",
    "numpy_outputs",
    "runtime_outputs",
]
