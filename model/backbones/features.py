"""``FeatureInfo``: what a backbone's feature pyramid looks like, so a head can size itself.

Modelled on timm's ``model.feature_info``: one entry per pyramid level giving the channel
count, the stride (reduction) relative to the input and the name of the module whose
output it is. ``stage_outputs`` runs a backbone's stages and collects that pyramid.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import torch
from torch import nn

PYRAMID_STRIDES = (4, 8, 16, 32)
"""The four strides every seg2reg backbone outputs (paper §3.2: H_i = H / 2^(i+1))."""


@dataclass(frozen=True)
class FeatureLevel:
    """One pyramid level.

    Attributes:
        channels: number of channels C_i of the feature map.
        stride: input pixels per feature pixel (4, 8, 16 or 32).
        module: dotted name of the module that produces it (e.g. ``"layer1"``).
    """

    channels: int
    stride: int
    module: str


@dataclass(frozen=True)
class FeatureInfo:
    """The pyramid of a backbone: ``levels`` ordered from the finest (stride 4) to stride 32."""

    levels: tuple[FeatureLevel, ...]

    def __post_init__(self) -> None:
        strides = tuple(level.stride for level in self.levels)
        if strides != PYRAMID_STRIDES:
            raise ValueError(f"feature strides must be {PYRAMID_STRIDES}, got {strides}")
        if min(level.channels for level in self.levels) <= 0:
            raise ValueError("feature channels must be positive")

    @classmethod
    def from_channels(cls, channels: tuple[int, ...], modules: tuple[str, ...]) -> "FeatureInfo":
        """Build the standard stride-4…32 pyramid from per-level channels and module names."""
        if len(channels) != len(PYRAMID_STRIDES) or len(modules) != len(PYRAMID_STRIDES):
            raise ValueError(f"need {len(PYRAMID_STRIDES)} channels and modules, got {channels}, {modules}")
        return cls(tuple(FeatureLevel(c, s, m) for c, s, m in zip(channels, PYRAMID_STRIDES, modules)))

    def channels(self) -> tuple[int, ...]:
        """Channels per level, finest first."""
        return tuple(level.channels for level in self.levels)

    def strides(self) -> tuple[int, ...]:
        """Strides per level, finest first (timm calls this ``reduction``)."""
        return tuple(level.stride for level in self.levels)

    def __len__(self) -> int:
        return len(self.levels)


def stage_outputs(x: torch.Tensor, stages: Iterable[nn.Module]) -> list[torch.Tensor]:
    """Run ``stages`` in turn on ``x``: every stage's output, in order (a pyramid, finest first)."""
    features = []
    for stage in stages:
        x = stage(x)
        features.append(x)
    return features
