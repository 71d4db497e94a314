"""On-the-fly synthetic rooms as a map-style sequence of ``LayoutSample`` (what a torch ``DataLoader`` reads)."""

from __future__ import annotations

from typing import Optional

from seg2reg.data.sample import LayoutSample
from seg2reg.data.synth.config import SynthConfig
from seg2reg.data.synth.generator import generate_sample
from seg2reg.service.core.errors import InvalidParameterError


class SyntheticRoomDataset:
    """Item ``i`` is ``generate_sample(seed_offset + i, height, width, config)``: deterministic, no storage.

    Args:
        length: number of items.
        height, width: image size, width = 2 · height.
        seed_offset: first seed (use disjoint ranges for train / validation).
        config: generator ranges.
    """

    def __init__(
        self,
        length: int,
        height: int = 512,
        width: int = 1024,
        seed_offset: int = 0,
        config: Optional[SynthConfig] = None,
    ) -> None:
        if length < 0 or seed_offset < 0:
            raise InvalidParameterError(f"length and seed_offset must be ≥ 0, got {length}, {seed_offset}")
        if height < 8 or width != 2 * height:
            raise InvalidParameterError(f"image size must be H × 2H, got {height}×{width}")
        self.length = length
        self.height = height
        self.width = width
        self.seed_offset = seed_offset
        self.config = config or SynthConfig()

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> LayoutSample:
        if not -self.length <= index < self.length:
            raise IndexError(f"index {index} out of range for {self.length} samples")
        return generate_sample(self.seed_offset + index % self.length, self.height, self.width, self.config)
