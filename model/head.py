"""The Seg2Reg all-MLP density head (paper §3.2, eq. 9).

    F̂_i = Upsample_(H,W)(Linear_{C_i→D}(F_i)),   logits = Linear_{D→1}(GELU(Σ_i F̂_i))

Each ``Linear`` is a 1×1 convolution (the same map applied per pixel). ``out_stride``
chooses where the sum, GELU and last linear run:

* ``out_stride=1`` is eq. 9 exactly: the D-channel features are bilinearly upsampled to
  the full H×W.
* ``out_stride=2`` or ``4`` runs them at H/s × W/s and bilinearly upsamples the
  *1-channel* logits to H×W. It departs from eq. 9 in two ways: GELU acts before the
  last interpolation rather than after it, and the logits are interpolated from the
  coarser grid. At stride 4 the finest level needs no interpolation at all. On CPU this roughly halves
  the network's latency (``docs/measured-facts.md``, "Head resolution": upsampling D-channel
  features to H×W is the costly step; the logit upsample is free).

Either way the output is (B, 1, H, W). With the HRNet-W18 pyramid (18+36+72+144
channels) and D = 64 the head has 17,601 parameters, the paper's 0.015–0.020 M.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from seg2reg.model.backbones.features import FeatureInfo

HEAD_STRIDES = (1, 2, 4)


class Seg2RegHead(nn.Module):
    """All-MLP decoder from a 4-level pyramid to density logits at the input resolution.

    Args:
        feature_info: the backbone's pyramid description (channels C_i, strides).
        dim: latent width D.
        out_stride: resolution of the head's D-channel computation (1, 2 or 4; see the
            module docstring).
    """

    def __init__(self, feature_info: FeatureInfo, dim: int = 64, out_stride: int = 4) -> None:
        super().__init__()
        if out_stride not in HEAD_STRIDES:
            raise ValueError(f"out_stride must be one of {HEAD_STRIDES}, got {out_stride}")
        if dim <= 0:
            raise ValueError(f"dim must be positive, got {dim}")
        self.dim = dim
        self.out_stride = out_stride
        self.strides = feature_info.strides()
        self.projections = nn.ModuleList(nn.Conv2d(c, dim, 1) for c in feature_info.channels())
        self.act = nn.GELU()
        self.classifier = nn.Conv2d(dim, 1, 1)

    def forward(self, features: list[torch.Tensor], output_size: tuple[int, int]) -> torch.Tensor:
        """Pyramid → logits.

        Args:
            features: 4 maps (B, C_i, H/s_i, W/s_i).
            output_size: (H, W) of the network input, pixels.

        Returns:
            (B, 1, H, W) float density logits (pre-softplus).
        """
        height, width = output_size
        head_size = (height // self.out_stride, width // self.out_stride)
        fused = None
        for projection, feature in zip(self.projections, features):
            projected = projection(feature)
            if tuple(projected.shape[-2:]) != head_size:
                projected = F.interpolate(projected, size=head_size, mode="bilinear", align_corners=False)
            fused = projected if fused is None else fused + projected
        logits = self.classifier(self.act(fused))
        if head_size != (height, width):
            logits = F.interpolate(logits, size=(height, width), mode="bilinear", align_corners=False)
        return logits

    def describe(self) -> str:
        """Short name recorded in exported models, e.g. ``"seg2reg_mlp_d64_s4"``."""
        return f"seg2reg_mlp_d{self.dim}_s{self.out_stride}"


def count_parameters(module: nn.Module) -> int:
    """Number of scalar parameters of ``module``."""
    return sum(p.numel() for p in module.parameters())
