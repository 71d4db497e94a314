"""The decoders a ``DensityNet`` can carry on its backbone, selected by ``DensityNetConfig.decoder``.

* ``seg2reg`` — the paper's all-MLP density head (``seg2reg.model.head``) and its volume-rendering
  losses (``seg2reg.model.losses``); the default, so every config and checkpoint from before the
  baselines is unchanged.
* ``horizonnet`` — per-column boundary latitudes and corners, HorizonNet's loss (``horizonnet``).
* ``led2`` — per-column horizon depth and one height, LED²-Net's layout-depth loss (``led2``).

Each decoder's network outputs ("training outputs": a tensor, or a tuple of them) are what the
trainer's loss reads; ``runtime_outputs`` turns them into the graph outputs of
``model_metadata.DECODER_OUTPUTS`` (the export), ``numpy_outputs`` into one sample's
``NetworkOutputs`` for the runtime's ``decode_layout`` (validation, parity). The same data, the
same augmentation and the same trainer serve all three; only Seg2Reg renders secondary cameras
(``uses_secondary_cameras``) and only HorizonNet needs the corner map (``needs_corner_map``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, Union

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from seg2reg.model import losses
from seg2reg.model.backbones.features import FeatureInfo
from seg2reg.model.decoders import horizonnet, led2
from seg2reg.model.head import Seg2RegHead
from seg2reg.service.errors import InvalidParameterError
from seg2reg.service.model_metadata import DECODER_OUTPUTS, DECODERS

if TYPE_CHECKING:
    from seg2reg.model.network import DensityNetConfig

Outputs = Union[torch.Tensor, tuple[torch.Tensor, ...]]
"""A network's training outputs: Seg2Reg's (B, 1, H, W) logits, or a baseline's tuple."""


class DecoderLosses(Protocol):
    """What every decoder's loss returns: the weighted total and its terms as floats."""

    total: torch.Tensor

    def as_floats(self) -> dict[str, float]: ...


def _check(decoder: str) -> None:
    if decoder not in DECODERS:
        raise InvalidParameterError(f"unknown decoder {decoder!r}; valid: {', '.join(DECODERS)}")


def build_head(config: "DensityNetConfig", feature_info: FeatureInfo) -> nn.Module:
    """The head ``config.decoder`` names, sized by the config (``head_dim``/``head_stride`` for
    Seg2Reg, ``column_dim`` and ``input_height`` for the baselines)."""
    _check(config.decoder)
    if config.decoder == "horizonnet":
        return horizonnet.HorizonNetHead(feature_info, config.input_height, config.column_dim)
    if config.decoder == "led2":
        return led2.Led2Head(feature_info, config.input_height, config.column_dim)
    return Seg2RegHead(feature_info, dim=config.head_dim, out_stride=config.head_stride)


def uses_secondary_cameras(decoder: str) -> bool:
    """Whether the decoder's loss renders secondary cameras (the data pipeline draws none otherwise)."""
    return decoder == "seg2reg"


def needs_corner_map(decoder: str) -> bool:
    """Whether the decoder's loss reads ``LayoutTargets.corner_map``."""
    return decoder == "horizonnet"


def float_outputs(outputs: Outputs) -> Outputs:
    """The outputs in float32 (after a bfloat16 autocast forward)."""
    return outputs.float() if isinstance(outputs, torch.Tensor) else tuple(o.float() for o in outputs)


def decoder_losses(
    decoder: str,
    outputs: Outputs,
    targets: losses.LayoutTargets,
    weights: losses.LossWeights = losses.LossWeights(),
    settings: losses.RenderingSettings = losses.RenderingSettings(),
) -> DecoderLosses:
    """The decoder's training objective of a batch (``seg2reg_losses``, ``horizonnet_losses``, ``led2_losses``)."""
    _check(decoder)
    if decoder == "horizonnet":
        return horizonnet.horizonnet_losses(outputs, targets, weights)  # type: ignore[arg-type]
    if decoder == "led2":
        return led2.led2_losses(outputs, targets, weights)  # type: ignore[arg-type]
    return losses.seg2reg_losses(outputs, targets, weights, settings)  # type: ignore[arg-type]


def runtime_outputs(decoder: str, outputs: Outputs) -> Outputs:
    """The graph outputs (``DECODER_OUTPUTS[decoder]``, in order) of the training outputs;
    Seg2Reg's logits unchanged, so its exported graph is what it always was."""
    _check(decoder)
    if decoder == "horizonnet":
        return horizonnet.runtime_outputs(outputs)  # type: ignore[arg-type]
    return outputs


def numpy_outputs(decoder: str, outputs: Outputs, index: int) -> dict[str, NDArray[np.float64]]:
    """Sample ``index``'s ``NetworkOutputs`` (float64, batch axis dropped: a map (h, w), columns
    (C, W), a scalar (C,)) of a batch's training outputs."""
    graph = runtime_outputs(decoder, outputs)
    tensors = (graph,) if isinstance(graph, torch.Tensor) else graph
    found = {}
    for spec, tensor in zip(DECODER_OUTPUTS[decoder], tensors):
        value = tensor[index].detach().double().cpu().numpy()
        found[spec.name] = value[0] if spec.kind == "map" else value
    return found
