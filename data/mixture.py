"""Real samples mixed with rendered rooms at a set fraction, so fine-tuning does not forget.

``MixedSamples`` interleaves two sequences deterministically: of every run of items, the share
``synthetic_fraction`` comes from the rendered set, spread evenly (item i is rendered when
⌊(i + 1)·f⌋ > ⌊i·f⌋). Each side is read in order and wraps round, so a small real set is seen
again and again while the rendered rooms keep changing. The trainer shuffles the indices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Optional

from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidParameterError


class MixedSamples(Sequence[LayoutSample]):
    """``n`` items, the fraction ``synthetic_fraction`` of them from ``synthetic``, the rest from ``real``.

    Args:
        real: the labelled samples (at least one).
        synthetic: rendered rooms (at least one when the fraction is above 0).
        synthetic_fraction: in [0, 1).
        n: the length; default one pass over ``real`` plus its share of rendered rooms.
    """

    def __init__(
        self,
        real: Sequence[LayoutSample],
        synthetic: Sequence[LayoutSample],
        synthetic_fraction: float,
        n: Optional[int] = None,
    ) -> None:
        if not 0.0 <= synthetic_fraction < 1.0:
            raise InvalidParameterError(f"synthetic_fraction must be in [0, 1), got {synthetic_fraction}")
        if len(real) == 0 or (synthetic_fraction > 0 and len(synthetic) == 0):
            raise InvalidParameterError("a mixture needs at least one real and one synthetic sample")
        self.real, self.synthetic, self.fraction = real, synthetic, synthetic_fraction
        self.n = int(n) if n is not None else math.ceil(len(real) / (1.0 - synthetic_fraction))
        if self.n <= 0:
            raise InvalidParameterError(f"a mixture needs n > 0, got {self.n}")

    def __len__(self) -> int:
        return self.n

    def is_synthetic(self, index: int) -> bool:
        """Whether item ``index`` comes from the rendered set."""
        return math.floor((index + 1) * self.fraction) > math.floor(index * self.fraction)

    def __getitem__(self, index: int) -> LayoutSample:  # type: ignore[override]
        if not 0 <= index < self.n:
            raise IndexError(index)
        rendered_before = math.floor(index * self.fraction)
        if self.is_synthetic(index):
            return self.synthetic[rendered_before % len(self.synthetic)]
        return self.real[(index - rendered_before) % len(self.real)]
