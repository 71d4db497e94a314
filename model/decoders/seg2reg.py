"""The Seg2Reg decoder on the training side: the paper's all-MLP density head and its
volume-rendering losses; the default decoder, so every config and checkpoint from before the
baselines is unchanged.

Its training output is the (B, 1, H, W) logit map, which is its graph output ``logits`` as it is;
only it renders secondary cameras, and only it exports at any input height and to int8.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from torch import nn

from seg2reg.model import losses
from seg2reg.model.backbones.features import FeatureInfo
from seg2reg.model.decoders.record import TrainingDecoder
from seg2reg.model.head import Seg2RegHead

if TYPE_CHECKING:
    from seg2reg.model.network import DensityNetConfig


def build_head(config: DensityNetConfig, feature_info: FeatureInfo) -> nn.Module:
    """The density head of ``config.head_dim`` channels at ``config.head_stride``."""
    return Seg2RegHead(feature_info, dim=config.head_dim, out_stride=config.head_stride)


DECODER = TrainingDecoder(
    "seg2reg",
    build_head,
    losses.seg2reg_losses,  # type: ignore[arg-type]
    secondary_cameras=True,
    any_input_height=True,
    int8_export=True,
    names_exports=False,
)
