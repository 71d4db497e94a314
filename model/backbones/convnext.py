"""ConvNeXt-T (Liu et al. 2022) with timm's ``convnext_tiny`` parameter names.

A 4×4 stride-4 patch stem, then four stages of (3, 3, 9, 3) ConvNeXt blocks with
widths 96/192/384/768; stages 2–4 open with LayerNorm + 2×2 stride-2 convolution. Each
block: 7×7 depthwise conv → LayerNorm → Linear 4× → GELU → Linear → layer scale
``gamma`` → residual. The pyramid is the output of each stage (strides 4, 8, 16, 32).

Names follow timm (``stem.0``, ``stem.1``, ``stages.1.downsample.0``,
``stages.1.downsample.1``, ``stages.0.blocks.0.conv_dw``, ``….norm``, ``….mlp.fc1``,
``….mlp.fc2``, ``….gamma``); timm's classifier ``head.*`` is not built.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from seg2reg.model.backbones.features import FeatureInfo, stage_outputs

_LAYER_NORM_EPS = 1e-6
_LAYER_SCALE_INIT = 1e-6


def truncated_normal_init(model: nn.Module, layer_types: tuple[type[nn.Module], ...]) -> None:
    """timm's initialisation of ConvNeXt and Swin: the weight of every ``layer_types`` module of
    ``model`` drawn from N(0, 0.02²) truncated to [−2, 2], its bias (if any) 0."""
    for module in model.modules():
        if isinstance(module, layer_types):
            nn.init.trunc_normal_(module.weight, std=0.02)
            if module.bias is not None:
                nn.init.zeros_(module.bias)


class LayerNorm2d(nn.LayerNorm):
    """LayerNorm over the channels of a (B, C, H, W) map (timm ``LayerNorm2d``)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.permute(0, 2, 3, 1)
        x = F.layer_norm(x, self.normalized_shape, self.weight, self.bias, self.eps)
        return x.permute(0, 3, 1, 2)


class Mlp(nn.Module):
    """Linear → GELU → Linear on channels-last tokens (timm ``Mlp``)."""

    def __init__(self, channels: int, hidden: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(channels, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(self.act(self.fc1(x)))


class ConvNeXtBlock(nn.Module):
    """Depthwise 7×7 → LayerNorm → MLP (4×) → layer scale, with a residual connection."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.conv_dw = nn.Conv2d(channels, channels, 7, padding=3, groups=channels)
        self.norm = nn.LayerNorm(channels, eps=_LAYER_NORM_EPS)
        self.mlp = Mlp(channels, 4 * channels)
        self.gamma = nn.Parameter(torch.full((channels,), _LAYER_SCALE_INIT))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.conv_dw(x).permute(0, 2, 3, 1)
        y = self.mlp(self.norm(y)).permute(0, 3, 1, 2)
        return x + y * self.gamma.reshape(1, -1, 1, 1)


class ConvNeXtStage(nn.Module):
    """Optional LayerNorm + 2×2/2 downsampling, then ``depth`` blocks (timm ``ConvNeXtStage``)."""

    def __init__(self, in_channels: int, out_channels: int, depth: int, downsample: bool) -> None:
        super().__init__()
        self.downsample: nn.Module = (
            nn.Sequential(
                LayerNorm2d(in_channels, eps=_LAYER_NORM_EPS), nn.Conv2d(in_channels, out_channels, 2, stride=2)
            )
            if downsample
            else nn.Identity()
        )
        self.blocks = nn.Sequential(*(ConvNeXtBlock(out_channels) for _ in range(depth)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.blocks(self.downsample(x))


class ConvNeXt(nn.Module):
    """ConvNeXt trunk returning the four stage outputs."""

    def __init__(self, depths: tuple[int, ...], dims: tuple[int, ...]) -> None:
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, dims[0], 4, stride=4), LayerNorm2d(dims[0], eps=_LAYER_NORM_EPS))
        self.stages = nn.Sequential(
            *(ConvNeXtStage(dims[max(i - 1, 0)], dims[i], depths[i], downsample=i > 0) for i in range(len(depths)))
        )
        self.feature_info = FeatureInfo.from_channels(dims, tuple(f"stages.{i}" for i in range(len(dims))))
        truncated_normal_init(self, (nn.Conv2d, nn.Linear))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) normalised image → 4 maps (B, C_i, H/s_i, W/s_i), s_i = 4, 8, 16, 32."""
        return stage_outputs(self.stem(x), self.stages)


def convnext_tiny() -> ConvNeXt:
    """ConvNeXt-T: depths (3, 3, 9, 3), channels 96/192/384/768."""
    return ConvNeXt((3, 3, 9, 3), (96, 192, 384, 768))
