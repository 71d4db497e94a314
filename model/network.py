"""``DensityNet``: backbone + a decoder head, normalised image → density logits (paper §3.2).

The head is the Seg2Reg density head unless ``DensityNetConfig.decoder`` names a baseline
(``seg2reg.model.decoders``: ``horizonnet``, ``led2``), whose forward returns its per-column
outputs instead, on the same backbone.

Example:
    >>> net = build_network(DensityNetConfig(backbone="resnet18", input_height=64, input_width=128))
    >>> net(torch.zeros(1, 3, 64, 128)).shape
    torch.Size([1, 1, 64, 128])
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
from torch import nn

from seg2reg.model.backbones import create_backbone, list_backbones, load_weights
from seg2reg.model.decoders import DECODERS, build_head
from seg2reg.model.head import HEAD_STRIDES

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
SIZE_MULTIPLE = 32
"""H and W must be multiples of the coarsest pyramid stride."""


@dataclass(frozen=True)
class DensityNetConfig:
    """Everything needed to rebuild a ``DensityNet`` (stored in every checkpoint).

    Attributes:
        backbone: registry name (``seg2reg.model.backbones.list_backbones()``).
        head_dim: latent width D of the head.
        head_stride: resolution of the head's D-channel computation, 1, 2 or 4
            (``seg2reg.model.head``); the logits are always at the input resolution.
        input_height: H of the training/export input, pixels (multiple of 32).
        input_width: W = 2H, pixels.
        mean: RGB mean on the 0–1 scale used to normalise the input.
        std: RGB std on the 0–1 scale.
        decoder: the head on the backbone (``seg2reg.model.decoders``): ``seg2reg`` (the paper's;
            ``head_dim`` and ``head_stride`` size it), or a baseline, ``horizonnet`` or ``led2``,
            sized by ``column_dim`` (``head_dim``/``head_stride`` unused). A baseline network takes
            only its ``input_height`` (its column features flatten the rows: no export at another
            size, no warm start from another resolution).
        column_dim: width D of a baseline's 1-D column decoder (a multiple of 8; each pyramid
            level is squeezed to D/8 channels).
    """

    backbone: str = "resnet34"
    head_dim: int = 64
    head_stride: int = 4
    input_height: int = 256
    input_width: int = 512
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    decoder: str = "seg2reg"
    column_dim: int = 256

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", tuple(float(m) for m in self.mean))
        object.__setattr__(self, "std", tuple(float(s) for s in self.std))
        if self.backbone not in list_backbones():
            raise ValueError(f"unknown backbone {self.backbone!r}; valid names: {', '.join(list_backbones())}")
        if self.head_stride not in HEAD_STRIDES:
            raise ValueError(f"head_stride must be one of {HEAD_STRIDES}, got {self.head_stride}")
        if self.head_dim <= 0:
            raise ValueError(f"head_dim must be positive, got {self.head_dim}")
        if self.decoder not in DECODERS:
            raise ValueError(f"unknown decoder {self.decoder!r}; valid: {', '.join(DECODERS)}")
        if self.column_dim <= 0 or self.column_dim % 8:
            raise ValueError(f"column_dim must be a positive multiple of 8, got {self.column_dim}")
        check_input_size(self.input_height, self.input_width)
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ValueError(f"mean/std must be 3 values with std > 0, got {self.mean}, {self.std}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-type dict (lists for mean/std) for checkpoints and YAML."""
        data = asdict(self)
        data["mean"], data["std"] = list(self.mean), list(self.std)
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "DensityNetConfig":
        """Inverse of ``to_dict``; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown DensityNetConfig keys: {', '.join(unknown)}")
        return cls(**data)


def check_input_size(height: int, width: int) -> None:
    """Raise ``ValueError`` unless (height, width) is H×2H with H a positive multiple of 32."""
    if height <= 0 or height % SIZE_MULTIPLE or width != 2 * height:
        raise ValueError(f"input must be H×2H with H a positive multiple of {SIZE_MULTIPLE}, got {height}×{width}")


class DensityNet(nn.Module):
    """Backbone pyramid → the configured head → density logits (or a baseline's column outputs).

    With the Seg2Reg head any H×2H input with H a multiple of 32 works, not only the configured
    size; a baseline head takes its configured height only.
    """

    def __init__(self, config: DensityNetConfig) -> None:
        super().__init__()
        self.config = config
        self.backbone = create_backbone(config.backbone)
        self.head = build_head(config, self.backbone.feature_info)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) float32 normalised RGB → (B, 1, H, W) float32 logits (pre-softplus); a
        baseline's tuple of per-column outputs instead (``seg2reg.model.decoders``).

        Raises:
            ValueError: not (B, 3, H, 2H) with H a multiple of 32 (a baseline: not its height).
        """
        if x.ndim != 4 or x.shape[1] != 3:
            raise ValueError(f"expected a (B, 3, H, W) image batch, got shape {tuple(x.shape)}")
        height, width = int(x.shape[-2]), int(x.shape[-1])
        check_input_size(height, width)
        return self.head(self.backbone(x), (height, width))

    def normalize(self, images_uint8: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 RGB → (B, 3, H, W) float32 normalised with the config's mean/std, same device."""
        device = images_uint8.device
        mean = torch.tensor(self.config.mean, dtype=torch.float32, device=device).view(1, 3, 1, 1)
        std = torch.tensor(self.config.std, dtype=torch.float32, device=device).view(1, 3, 1, 1)
        x = images_uint8.permute(0, 3, 1, 2).to(torch.float32) / 255.0
        return (x - mean) / std


def build_network(config: DensityNetConfig, weights_path: Optional[str | Path] = None) -> DensityNet:
    """A fresh ``DensityNet``; ``weights_path`` loads pretrained backbone weights (timm/torchvision names)."""
    network = DensityNet(config)
    if weights_path is not None:
        load_weights(network.backbone, config.backbone, weights_path)
    return network
