"""HRNet-V2 (Wang et al. 2021) W18/W32 trunks with timm's parameter names.

A faithful HRNet: a stride-4 stem (two strided 3×3 convolutions), stage 1 of four
bottlenecks, then stages 2–4 of high-resolution modules keeping 2, 3 and 4 parallel
branches (strides 4, 8, 16, 32) that exchange information in every module's fuse
layers (1×1 conv + nearest upsample from coarser branches; chains of strided 3×3
convolutions from finer ones). The pyramid is the four branch outputs of stage 4
(channels W, 2W, 4W, 8W), the HRNet-V2 representation before any head.

Names follow timm's ``hrnet_w18``/``hrnet_w32`` (``conv1``, ``layer1.0.conv3``,
``transition1.1.0.0``, ``stage2.0.branches.0.0.conv1``, ``stage3.0.fuse_layers.2.0.1.1``);
timm's classification/"incre" heads (``incre_modules``, ``downsamp_modules``,
``final_layer``, ``classifier``) are not built.
"""

from __future__ import annotations

import torch
from torch import nn

from seg2reg.model.backbones.features import FeatureInfo
from seg2reg.model.backbones.resnet import BasicBlock, Bottleneck

_BLOCKS_PER_BRANCH = 4
_MODULES_PER_STAGE = (1, 4, 3)
"""High-resolution modules in stages 2, 3 and 4 (timm / the HRNet paper)."""


def _conv_bn(in_channels: int, out_channels: int, kernel: int, stride: int, relu: bool) -> nn.Sequential:
    layers: list[nn.Module] = [
        nn.Conv2d(in_channels, out_channels, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(out_channels),
    ]
    if relu:
        layers.append(nn.ReLU(inplace=False))
    return nn.Sequential(*layers)


def _fuse_layer(widths: tuple[int, ...], target: int, source: int) -> nn.Module:
    """Map branch ``source`` to the resolution and width of branch ``target``."""
    if source == target:
        return nn.Identity()
    if source > target:
        return nn.Sequential(
            nn.Conv2d(widths[source], widths[target], 1, bias=False),
            nn.BatchNorm2d(widths[target]),
            nn.Upsample(scale_factor=2 ** (source - target), mode="nearest"),
        )
    steps = []
    for step in range(target - source):
        last = step == target - source - 1
        out_channels = widths[target] if last else widths[source]
        steps.append(_conv_bn(widths[source], out_channels, 3, 2, relu=not last))
    return nn.Sequential(*steps)


class HighResolutionModule(nn.Module):
    """Parallel BasicBlock branches followed by all-to-all fusion (timm ``HighResolutionModule``)."""

    def __init__(self, widths: tuple[int, ...]) -> None:
        super().__init__()
        self.branches = nn.ModuleList(
            nn.Sequential(*(BasicBlock(width, width) for _ in range(_BLOCKS_PER_BRANCH))) for width in widths
        )
        self.fuse_layers = nn.ModuleList(
            nn.ModuleList(_fuse_layer(widths, target, source) for source in range(len(widths)))
            for target in range(len(widths))
        )
        self.fuse_act = nn.ReLU(inplace=False)

    def forward(self, inputs: list[torch.Tensor]) -> list[torch.Tensor]:
        branch_outputs = [branch(x) for branch, x in zip(self.branches, inputs)]
        fused = []
        for fuse_row in self.fuse_layers:
            total = fuse_row[0](branch_outputs[0])
            for layer, x in zip(fuse_row[1:], branch_outputs[1:]):
                total = total + layer(x)
            fused.append(self.fuse_act(total))
        return fused


def _transition(previous: tuple[int, ...], widths: tuple[int, ...]) -> nn.ModuleList:
    """timm's ``_make_transition_layer``: adapt existing branches, add one strided branch."""
    layers: list[nn.Module] = []
    for index, width in enumerate(widths):
        if index < len(previous):
            same = previous[index] == width
            layers.append(nn.Identity() if same else _conv_bn(previous[index], width, 3, 1, relu=True))
        else:
            layers.append(nn.Sequential(_conv_bn(previous[-1], width, 3, 2, relu=True)))
    return nn.ModuleList(layers)


def _apply_transition(transition: nn.ModuleList, branches: list[torch.Tensor]) -> list[torch.Tensor]:
    return [layer(branches[min(index, len(branches) - 1)]) for index, layer in enumerate(transition)]


class HRNet(nn.Module):
    """HRNet-V2 trunk of base width ``width`` (18 for W18, 32 for W32)."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 3, stride=2, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.act1 = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(64, 64, 3, stride=2, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(64)
        self.act2 = nn.ReLU(inplace=True)
        self.layer1 = nn.Sequential(*(Bottleneck(64 if i == 0 else 256, 64) for i in range(_BLOCKS_PER_BRANCH)))
        previous: tuple[int, ...] = (256,)
        for stage, modules in zip((2, 3, 4), _MODULES_PER_STAGE):
            widths = tuple(width * 2**b for b in range(stage))
            self.add_module(f"transition{stage - 1}", _transition(previous, widths))
            self.add_module(f"stage{stage}", nn.Sequential(*(HighResolutionModule(widths) for _ in range(modules))))
            previous = widths
        self.feature_info = FeatureInfo.from_channels(
            previous, ("stage4.branch0", "stage4.branch1", "stage4.branch2", "stage4.branch3")
        )
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) normalised image → 4 maps (B, W·2^i, H/s_i, W/s_i), s_i = 4, 8, 16, 32."""
        x = self.act1(self.bn1(self.conv1(x)))
        x = self.act2(self.bn2(self.conv2(x)))
        branches = [self.layer1(x)]
        for transition, stage in (
            (self.transition1, self.stage2),
            (self.transition2, self.stage3),
            (self.transition3, self.stage4),
        ):
            branches = stage(_apply_transition(transition, branches))
        return branches


def hrnet_w18() -> HRNet:
    """HRNet-W18: branch channels 18/36/72/144."""
    return HRNet(18)


def hrnet_w32() -> HRNet:
    """HRNet-W32: branch channels 32/64/128/256."""
    return HRNet(32)
