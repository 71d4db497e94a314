"""Swin-T (Liu et al. 2021) with timm's ``swin_tiny_patch4_window7_224`` parameter names.

A 4×4 patch embedding (96 channels), then four stages of (2, 2, 6, 2) Swin blocks with
3/6/12/24 heads; stages 2–4 open with 2×2 patch merging. Blocks alternate regular and
shifted (by ⌊7/2⌋ = 3) 7×7 windows. The pyramid is each stage's output in NCHW
(strides 4, 8, 16, 32), as timm's ``features_only`` gives it (the final ``norm`` of the
classifier is not applied and not built).

Window handling for H×2H panoramas (any H multiple of 32), chosen so pretrained
weights stay valid at every resolution:

* A stage smaller than the window along an axis uses a window equal to its size on
  that axis and no shift on that axis (what timm does for small inputs). Its relative
  position biases are the matching sub-block of the 13×13 table, so the bias for a
  given offset is the pretrained one.
* Otherwise the map is zero-padded at the bottom/right to a multiple of the window,
  and padded tokens are masked out as attention keys (value −100 before the softmax,
  the same constant as the shifted-window mask), so real tokens never attend to
  padding and the output does not depend on how much padding was added.
* Shifted windows use the usual cyclic roll and region mask, computed on the padded map.

Names follow timm ≥ 0.9 (``patch_embed.proj``, ``patch_embed.norm``,
``layers.1.downsample.norm``, ``layers.1.downsample.reduction``,
``layers.0.blocks.0.attn.qkv``, ``….attn.proj``, ``….attn.relative_position_bias_table``,
``….norm1``, ``….norm2``, ``….mlp.fc1``, ``….mlp.fc2``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from seg2reg.model.backbones.convnext import Mlp, truncated_normal_init
from seg2reg.model.backbones.features import FeatureInfo, stage_outputs

_MASK_VALUE = -100.0


@lru_cache(maxsize=32)
def relative_position_index(window: tuple[int, int], table_window: int) -> np.ndarray:
    """(N, N) int64 index into a (2·table_window − 1)² bias table for a window of ``window``.

    Cached as NumPy (not torch) so that tracing/export never caches a traced tensor.
    """
    rows, cols = np.meshgrid(np.arange(window[0]), np.arange(window[1]), indexing="ij")
    coords = np.stack((rows.ravel(), cols.ravel()))
    relative = coords[:, :, None] - coords[:, None, :] + (table_window - 1)
    return relative[0] * (2 * table_window - 1) + relative[1]


@lru_cache(maxsize=64)
def window_attention_mask(
    size: tuple[int, int], padded: tuple[int, int], window: tuple[int, int], shift: tuple[int, int]
) -> np.ndarray:
    """(num_windows, N, N) float32 additive mask: 0 where a query may attend a key, −100 elsewhere.

    Works in the rolled frame (the map after ``roll(-shift)``): keys are masked when
    they are padding, or (with a shift) when they lie in another region — the last
    ``shift`` rows/columns hold content wrapped around from the opposite border.
    """
    labels = []
    for axis in range(2):
        label = np.zeros(padded[axis], dtype=np.int64)
        if shift[axis]:
            label[padded[axis] - window[axis] :] = 1
            label[padded[axis] - shift[axis] :] = 2
        labels.append(label)
    regions = labels[0][:, None] * 3 + labels[1][None, :]
    valid = np.zeros(padded, dtype=bool)
    valid[: size[0], : size[1]] = True
    valid = np.roll(valid, shift=(-shift[0], -shift[1]), axis=(0, 1))
    regions, valid = (_partition_grid(grid, window) for grid in (regions, valid))
    allowed = (regions[:, None, :] == regions[:, :, None]) & valid[:, None, :]
    return np.where(allowed, 0.0, _MASK_VALUE).astype(np.float32)


def _partition_grid(grid: np.ndarray, window: tuple[int, int]) -> np.ndarray:
    """(H, W) → (nW, wh·ww) windows in row-major order (NumPy twin of ``_partition``)."""
    h, w = grid.shape
    blocks = grid.reshape(h // window[0], window[0], w // window[1], window[1]).transpose(0, 2, 1, 3)
    return blocks.reshape(-1, window[0] * window[1])


def _partition(x: torch.Tensor, window: tuple[int, int]) -> torch.Tensor:
    """(B, H, W, C) → (B·nW, wh·ww, C) windows in row-major order."""
    b, h, w, c = x.shape
    x = x.reshape(b, h // window[0], window[0], w // window[1], window[1], c)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(-1, window[0] * window[1], c)


def _reverse(windows: torch.Tensor, window: tuple[int, int], h: int, w: int) -> torch.Tensor:
    """Inverse of ``_partition``: (B·nW, N, C) → (B, H, W, C)."""
    c = windows.shape[-1]
    x = windows.reshape(-1, h // window[0], w // window[1], window[0], window[1], c)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(-1, h, w, c)


class WindowAttention(nn.Module):
    """Multi-head self-attention inside windows, with relative position biases (timm names)."""

    def __init__(self, dim: int, heads: int, window: int) -> None:
        super().__init__()
        self.heads = heads
        self.window = window
        self.scale = (dim // heads) ** -0.5
        self.relative_position_bias_table = nn.Parameter(torch.zeros((2 * window - 1) ** 2, heads))
        nn.init.trunc_normal_(self.relative_position_bias_table, std=0.02)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor, window: tuple[int, int], mask: torch.Tensor) -> torch.Tensor:
        """x: (B·nW, N, C); mask: (nW, N, N) additive. Returns (B·nW, N, C)."""
        windows, tokens, channels = x.shape
        qkv = self.qkv(x).reshape(windows, tokens, 3, self.heads, channels // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)
        attention = (q * self.scale) @ k.transpose(-2, -1)
        index = torch.as_tensor(relative_position_index(window, self.window), device=x.device)
        bias = self.relative_position_bias_table[index.reshape(-1)].reshape(tokens, tokens, self.heads)
        attention = attention + bias.permute(2, 0, 1).unsqueeze(0)
        num_windows = mask.shape[0]
        attention = attention.reshape(-1, num_windows, self.heads, tokens, tokens) + mask[None, :, None]
        attention = attention.reshape(windows, self.heads, tokens, tokens).softmax(dim=-1)
        out = (attention @ v).transpose(1, 2).reshape(windows, tokens, channels)
        return self.proj(out)


class SwinBlock(nn.Module):
    """LayerNorm → (shifted) window attention → residual; LayerNorm → MLP → residual."""

    def __init__(self, dim: int, heads: int, window: int, shifted: bool) -> None:
        super().__init__()
        self.window = window
        self.shifted = shifted
        self.norm1 = nn.LayerNorm(dim)
        self.attn = WindowAttention(dim, heads, window)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = Mlp(dim, 4 * dim)

    def window_geometry(self, h: int, w: int) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
        """(window, shift, padded size) per axis for an h×w map (rules of the module docstring)."""
        window = (min(self.window, h), min(self.window, w))
        shift = tuple(self.window // 2 if self.shifted and size > self.window else 0 for size in (h, w))
        padded = tuple(-(-size // win) * win for size, win in zip((h, w), window))
        return window, shift, padded

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x: (B, H, W, C) channels-last → same shape."""
        _, h, w, _ = x.shape
        window, shift, padded = self.window_geometry(h, w)
        y = F.pad(self.norm1(x), (0, 0, 0, padded[1] - w, 0, padded[0] - h))
        if any(shift):
            y = torch.roll(y, shifts=(-shift[0], -shift[1]), dims=(1, 2))
        mask = torch.as_tensor(window_attention_mask((h, w), padded, window, shift), dtype=x.dtype, device=x.device)
        y = _reverse(self.attn(_partition(y, window), window, mask), window, *padded)
        if any(shift):
            y = torch.roll(y, shifts=shift, dims=(1, 2))
        x = x + y[:, :h, :w]
        return x + self.mlp(self.norm2(x))


class PatchMerging(nn.Module):
    """2×2 neighbourhood concat (4C) → LayerNorm → Linear 4C→2C (timm ``PatchMerging``)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(4 * dim)
        self.reduction = nn.Linear(4 * dim, 2 * dim, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, h, w, c = x.shape
        x = x.reshape(b, h // 2, 2, w // 2, 2, c).permute(0, 1, 3, 4, 2, 5).flatten(3)
        return self.reduction(self.norm(x))


class SwinStage(nn.Module):
    """Optional patch merging, then ``depth`` blocks alternating plain/shifted windows."""

    def __init__(self, in_dim: int, dim: int, depth: int, heads: int, window: int, downsample: bool) -> None:
        super().__init__()
        self.downsample: nn.Module = PatchMerging(in_dim) if downsample else nn.Identity()
        self.blocks = nn.Sequential(*(SwinBlock(dim, heads, window, shifted=i % 2 == 1) for i in range(depth)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.blocks(self.downsample(x))


class PatchEmbed(nn.Module):
    """4×4 stride-4 convolution → LayerNorm, output channels-last (B, H/4, W/4, C)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, dim, 4, stride=4)
        self.norm = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(self.proj(x).permute(0, 2, 3, 1))


class SwinTransformer(nn.Module):
    """Swin trunk returning the four stage outputs (NCHW)."""

    def __init__(self, dim: int, depths: tuple[int, ...], heads: tuple[int, ...], window: int) -> None:
        super().__init__()
        self.patch_embed = PatchEmbed(dim)
        dims = tuple(dim * 2**i for i in range(len(depths)))
        self.layers = nn.Sequential(
            *(
                SwinStage(dims[max(i - 1, 0)], dims[i], depths[i], heads[i], window, downsample=i > 0)
                for i in range(len(depths))
            )
        )
        self.feature_info = FeatureInfo.from_channels(dims, tuple(f"layers.{i}" for i in range(len(dims))))
        truncated_normal_init(self, (nn.Linear,))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """(B, 3, H, W) normalised image → 4 maps (B, C_i, H/s_i, W/s_i), s_i = 4, 8, 16, 32."""
        return [x.permute(0, 3, 1, 2) for x in stage_outputs(self.patch_embed(x), self.layers)]


def swin_tiny() -> SwinTransformer:
    """Swin-T (``swin_tiny_patch4_window7_224``): depths (2, 2, 6, 2), heads (3, 6, 12, 24), window 7."""
    return SwinTransformer(96, (2, 2, 6, 2), (3, 6, 12, 24), 7)
