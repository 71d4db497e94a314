"""The column trunk of the baseline decoders: backbone pyramid → one feature vector per image column.

Both baselines (``horizonnet``, ``led2``) read the pyramid HorizonNet's way (Sun et al., CVPR
2019): every level is squeezed over its height into channels, brought to W/4 columns and
concatenated, and a 1-D network over the columns predicts a few values per column.

``ColumnFeatures`` — level i (C_i channels, H/s_i × W/s_i) goes through a learned convolution of
kernel and stride (32/s_i, 1), C_i → d (BatchNorm, ReLU): every level then has R = H/32 rows,
each holding the features of 32/s_i rows of its level in its own weights (HorizonNet's strided
height convolutions, in one step). The R rows are flattened into channels (vertical position
stays in the channel index, which the boundary latitudes need), each level is upsampled
circularly to W/4 columns, and the four are concatenated: (B, 4·d·R, W/4). The channel count
depends on H, so a baseline network takes only its configured input height (as HorizonNet does).

``ColumnDecoder`` — a 1-D convolutional equivalent of HorizonNet's bi-LSTM over the W/4 columns:
a 1×1 projection to D channels, five residual blocks of 3-tap convolutions dilated 1, 2, 4, 8
and 16 (BatchNorm, ReLU) with circular padding, plus the mean over all columns added back as
global context, then a 1×1 layer giving ``step`` = 4 columns of outputs per position (HorizonNet
predicts 4 columns per LSTM step too). Why not the bi-LSTM itself:

* the receptive field of the dilated stack is 63 positions (252 columns: the whole panorama at
  128×256, half of it at 256×512) and the global mean reaches the rest, as the LSTM's state does;
* circular padding joins the panorama's two ends, which a bi-LSTM over the unrolled columns
  never sees as neighbours;
* convolutions export to plain ONNX Conv/ReduceMean nodes that onnxruntime runs in parallel over
  the columns and that static int8 quantisation handles, where an LSTM is sequential over the
  W/4 steps and quantises poorly.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any, ClassVar

import torch
import torch.nn.functional as F
from torch import nn

from seg2reg.model import losses
from seg2reg.model.backbones.features import PYRAMID_STRIDES, FeatureInfo
from seg2reg.model.decoders.record import Outputs, TrainingDecoder

if TYPE_CHECKING:
    from seg2reg.model.network import DensityNetConfig

COLUMN_STEP = 4
"""Image columns per position of the 1-D decoder (the finest level's stride)."""

DILATIONS = (1, 2, 4, 8, 16)
"""Dilations of the residual blocks of ``ColumnDecoder``."""

COARSEST_STRIDE = PYRAMID_STRIDES[-1]


def circular_pad(x: torch.Tensor, pad: int) -> torch.Tensor:
    """(B, C, w) → (B, C, w + 2·pad), the last ``pad`` columns before, the first after (pad ≤ w)."""
    return torch.cat([x[..., -pad:], x, x[..., :pad]], dim=-1)


def circular_upsample(x: torch.Tensor, factor: int) -> torch.Tensor:
    """(B, C, w) → (B, C, w·factor) linear interpolation between column centres, wrapping around."""
    if factor == 1:
        return x
    width = x.shape[-1]
    up = F.interpolate(circular_pad(x, 1), size=(width + 2) * factor, mode="linear", align_corners=False)
    return up[..., factor : factor + width * factor]


class ColumnFeatures(nn.Module):
    """Pyramid → (B, 4·d·R, W/4) column features, R = H/32 (module docstring).

    Args:
        feature_info: the backbone's pyramid (channels, strides 4…32).
        input_height: H of the network input, pixels (a multiple of 32).
        level_dim: d, channels of each level after the height squeeze.
    """

    def __init__(self, feature_info: FeatureInfo, input_height: int, level_dim: int) -> None:
        super().__init__()
        self.rows = input_height // COARSEST_STRIDE
        self.levels = nn.ModuleList()
        for channels, stride in zip(feature_info.channels(), feature_info.strides()):
            pool = COARSEST_STRIDE // stride
            self.levels.append(
                nn.Sequential(
                    nn.Conv2d(channels, level_dim, kernel_size=(pool, 1), stride=(pool, 1), bias=False),
                    nn.BatchNorm2d(level_dim),
                    nn.ReLU(inplace=True),
                )
            )
        self.out_channels = len(feature_info) * level_dim * self.rows

    def forward(self, features: list[torch.Tensor], width: int) -> torch.Tensor:
        """4 maps (B, C_i, H/s_i, W/s_i) → (B, out_channels, W/4)."""
        columns = width // COLUMN_STEP
        sequences = []
        for level, feature in zip(self.levels, features):
            squeezed = level(feature)  # (B, d, R, W/s_i)
            flat = squeezed.reshape(squeezed.shape[0], -1, squeezed.shape[-1])
            sequences.append(circular_upsample(flat, columns // flat.shape[-1]))
        return torch.cat(sequences, dim=1)


class _Block(nn.Module):
    """Circularly padded 3-tap dilated convolution, BatchNorm, ReLU (added to its input)."""

    def __init__(self, dim: int, dilation: int) -> None:
        super().__init__()
        self.dilation = dilation
        self.conv = nn.Conv1d(dim, dim, kernel_size=3, dilation=dilation, bias=False)
        self.norm = nn.BatchNorm1d(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + F.relu(self.norm(self.conv(circular_pad(x, self.dilation))))


class ColumnDecoder(nn.Module):
    """(B, C_in, W/4) column features → (B, out_channels, W) per-column outputs (module docstring).

    Args:
        in_channels: C_in.
        dim: D, the width of the 1-D network.
        out_channels: values predicted per image column.
    """

    def __init__(self, in_channels: int, dim: int, out_channels: int) -> None:
        super().__init__()
        self.out_channels = out_channels
        self.project = nn.Sequential(nn.Conv1d(in_channels, dim, 1, bias=False), nn.BatchNorm1d(dim), nn.ReLU())
        self.blocks = nn.ModuleList(_Block(dim, d) for d in DILATIONS)
        self.context = nn.Conv1d(dim, dim, 1)
        self.out = nn.Conv1d(dim, out_channels * COLUMN_STEP, 1)

    def set_output_bias(self, bias: tuple[float, ...]) -> None:
        """Start output channel c at ``bias[c]`` in every column (a sensible initial room)."""
        with torch.no_grad():
            self.out.bias.copy_(torch.tensor(bias, dtype=torch.float32).repeat_interleave(COLUMN_STEP))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.project(x)
        for block in self.blocks:
            x = block(x)
        x = x + self.context(x.mean(dim=-1, keepdim=True))
        y = self.out(x)  # (B, C·step, w): channel c·step + k is column step·p + k
        batch, _, positions = y.shape
        y = y.reshape(batch, self.out_channels, COLUMN_STEP, positions).transpose(2, 3)
        return y.reshape(batch, self.out_channels, positions * COLUMN_STEP)


class ColumnHead(nn.Module):
    """``ColumnFeatures`` then ``ColumnDecoder``: pyramid → (B, out_channels, W), the trunk of a
    baseline's head. A subclass names itself (``NAME``) and gives each output channel's initial
    value per column (``OUTPUT_BIAS``, one per channel: a sensible initial room).

    Args:
        feature_info: the backbone's pyramid.
        input_height: the only input height H it takes, pixels.
        dim: D of the 1-D network; each level is squeezed to D/8 channels.
    """

    NAME: ClassVar[str]
    OUTPUT_BIAS: ClassVar[tuple[float, ...]]

    def __init__(self, feature_info: FeatureInfo, input_height: int, dim: int = 256) -> None:
        super().__init__()
        self.input_height, self.dim = input_height, dim
        self.features = ColumnFeatures(feature_info, input_height, max(1, dim // 8))
        self.decoder = ColumnDecoder(self.features.out_channels, dim, len(self.OUTPUT_BIAS))
        self.decoder.set_output_bias(self.OUTPUT_BIAS)

    def describe(self) -> str:
        """Short name recorded in exported models, e.g. ``"horizonnet_conv1d_d256"``."""
        return f"{self.NAME}_conv1d_d{self.dim}"

    def columns(self, features: list[torch.Tensor], output_size: tuple[int, int]) -> torch.Tensor:
        """(B, out_channels, W) raw per-column values.

        Raises:
            ValueError: the input height is not the configured one.
        """
        height, width = output_size
        if height != self.input_height:
            raise ValueError(f"this column decoder takes {self.input_height}-row inputs only, got {height}")
        return self.decoder(self.features(features, width))


def column_decoder(
    name: str,
    head: Callable[[FeatureInfo, int, int], ColumnHead],
    loss: Callable[[Any, losses.LayoutTargets, losses.LossWeights], losses.DecoderLosses],
    **flags: Any,
) -> TrainingDecoder:
    """The ``TrainingDecoder`` of a baseline: its ``head`` class sized by the config's
    ``input_height`` and ``column_dim``, its ``loss`` (which renders nothing, so it takes no
    ``RenderingSettings``), and the record's other fields (``flags``)."""

    def build(config: DensityNetConfig, feature_info: FeatureInfo) -> nn.Module:
        return head(feature_info, config.input_height, config.column_dim)

    def objective(
        outputs: Outputs,
        targets: losses.LayoutTargets,
        weights: losses.LossWeights,
        settings: losses.RenderingSettings,
    ) -> losses.DecoderLosses:
        return loss(outputs, targets, weights)

    return TrainingDecoder(name, build, objective, **flags)
