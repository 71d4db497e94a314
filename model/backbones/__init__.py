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

from pathlib import Path
from typing import Callable, Optional

from torch import nn

from seg2reg.model.backbones.convnext import convnext_tiny
from seg2reg.model.backbones.efficientnet_lite import efficientnet_lite0, efficientnet_lite1, efficientnet_lite2
from seg2reg.model.backbones.features import FeatureInfo, FeatureLevel
from seg2reg.model.backbones.hrnet import hrnet_w18, hrnet_w32
from seg2reg.model.backbones.resnet import resnet18, resnet34, resnet50
from seg2reg.model.backbones.swin import swin_tiny
from seg2reg.model.backbones.weights import load_backbone_weights
from seg2reg.service.core.errors import InvalidParameterError

_FACTORIES: dict[str, Callable[[], nn.Module]] = {
    "resnet18": resnet18,
    "resnet34": resnet34,
    "resnet50": resnet50,
    "hrnet_w18": hrnet_w18,
    "hrnet_w32": hrnet_w32,
    "convnext_tiny": convnext_tiny,
    "swin_tiny": swin_tiny,
    "efficientnet_lite0": efficientnet_lite0,
    "efficientnet_lite1": efficientnet_lite1,
    "efficientnet_lite2": efficientnet_lite2,
}

__all__ = ["FeatureInfo", "FeatureLevel", "create_backbone", "list_backbones"]


def list_backbones() -> list[str]:
    """The registered backbone names, sorted."""
    return sorted(_FACTORIES)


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
    if name not in _FACTORIES:
        raise InvalidParameterError(f"unknown backbone {name!r}; valid names: {', '.join(list_backbones())}")
    backbone = _FACTORIES[name]()
    if weights_path is not None:
        load_backbone_weights(backbone, name, weights_path)
    return backbone
