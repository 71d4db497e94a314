"""Backbone registry: every entry returns a 4-level pyramid at strides 4, 8, 16, 32.

Example:
    >>> backbone = create_backbone("resnet34")
    >>> backbone.feature_info.channels()
    (64, 128, 256, 512)
    >>> [f.shape[-1] for f in backbone(torch.zeros(1, 3, 64, 128))]
    [32, 16, 8, 4]

Each backbone is a plain ``nn.Module`` whose ``forward`` maps a normalised
(B, 3, H, W) float32 image to a list of 4 feature maps and whose ``feature_info``
(``FeatureInfo``) gives their channels and strides. H and W must be multiples of 32.
Parameter names follow torchvision (ResNets), timm (HRNet, ConvNeXt, Swin) or the
``efficientnet-lite-pytorch`` package (EfficientNet-Lite) so that their pretrained
``state_dict`` files load directly (see ``weights``); ``weights.resolve_weights(name,
"imagenet")`` finds the ImageNet file of a backbone whose weights ship in a Python package.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from torch import nn

from seg2reg.model.backbones.convnext import convnext_tiny
from seg2reg.model.backbones.efficientnet_lite import efficientnet_lite0, efficientnet_lite1, efficientnet_lite2
from seg2reg.model.backbones.features import FeatureInfo, FeatureLevel
from seg2reg.model.backbones.hrnet import hrnet_w18, hrnet_w32
from seg2reg.model.backbones.resnet import resnet18, resnet34, resnet50
from seg2reg.model.backbones.swin import swin_tiny
from seg2reg.model.backbones.weights import (
    CONVNEXT_WEIGHTS,
    EFFICIENTNET_LITE_WEIGHTS,
    HRNET_WEIGHTS,
    RESNET_WEIGHTS,
    SWIN_WEIGHTS,
    WeightMapping,
    load_backbone_weights,
)
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.registry import Registry


@dataclass(frozen=True)
class BackboneEntry:
    """One registered backbone: its name, the factory of the module, and how a reference weights
    file of its family maps onto it (``weights.WeightMapping``)."""

    name: str
    factory: Callable[[], nn.Module]
    weights: WeightMapping


BACKBONES: Registry[BackboneEntry] = Registry(
    "backbone",
    (
        BackboneEntry("resnet18", resnet18, RESNET_WEIGHTS),
        BackboneEntry("resnet34", resnet34, RESNET_WEIGHTS),
        BackboneEntry("resnet50", resnet50, RESNET_WEIGHTS),
        BackboneEntry("hrnet_w18", hrnet_w18, HRNET_WEIGHTS),
        BackboneEntry("hrnet_w32", hrnet_w32, HRNET_WEIGHTS),
        BackboneEntry("convnext_tiny", convnext_tiny, CONVNEXT_WEIGHTS),
        BackboneEntry("swin_tiny", swin_tiny, SWIN_WEIGHTS),
        BackboneEntry("efficientnet_lite0", efficientnet_lite0, EFFICIENTNET_LITE_WEIGHTS),
        BackboneEntry("efficientnet_lite1", efficientnet_lite1, EFFICIENTNET_LITE_WEIGHTS),
        BackboneEntry("efficientnet_lite2", efficientnet_lite2, EFFICIENTNET_LITE_WEIGHTS),
    ),
    InvalidParameterError,
)

__all__ = [
    "BACKBONES",
    "BackboneEntry",
    "FeatureInfo",
    "FeatureLevel",
    "create_backbone",
    "list_backbones",
    "load_weights",
]


def list_backbones() -> list[str]:
    """The registered backbone names, sorted."""
    return sorted(BACKBONES)


def create_backbone(name: str, weights_path: Optional[str | Path] = None) -> nn.Module:
    """Build backbone ``name``, optionally loading a pretrained ``state_dict`` file.

    Args:
        name: one of ``list_backbones()``.
        weights_path: a ``torch.save``d state_dict with the reference parameter names
            (classifier keys are dropped; see ``weights.load_backbone_weights``), or
            ``"imagenet"`` for the packaged ImageNet weights (``weights.resolve_weights``).

    Raises:
        InvalidParameterError: unknown ``name`` (the message lists the valid names).
        seg2reg.model.backbones.weights.BackboneWeightsError: the file does not match.
    """
    backbone = BACKBONES.lookup(name).factory()
    if weights_path is not None:
        load_weights(backbone, name, weights_path)
    return backbone


def load_weights(backbone: nn.Module, name: str, weights_path: str | Path) -> None:
    """Load a reference weights file (or ``"imagenet"``) into ``backbone``, registered as ``name``,
    through its record's ``WeightMapping`` (``weights.load_backbone_weights``)."""
    load_backbone_weights(backbone, name, BACKBONES.lookup(name).weights, weights_path)
