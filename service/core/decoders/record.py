"""What the runtime knows of one decoder: its graph outputs and its post-processing to a ``Layout``.

Each decoder's module (``seg2reg``, ``horizonnet``, ``led2``) defines one ``RuntimeDecoder``,
``DECODER``; ``seg2reg.service.core.decoders`` registers them in ``DECODERS``. Its training twin is
``seg2reg.model.decoders.record.TrainingDecoder``, of the same name.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal, Optional

import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions

NetworkOutputs = Mapping[str, NDArray[np.float32]]
"""Output name → float32 array without the batch axis (``seg2reg.service.core.decoders.outputs``)."""

OutputKind = Literal["map", "columns", "scalar"]
"""An output's layout: ``map`` (1, 1, h, 2h); ``columns`` (1, C, W), W the input width; ``scalar`` (1, C)."""


@dataclass(frozen=True)
class OutputSpec:
    """One graph output of a decoder: its name, layout (``OutputKind``) and channels C."""

    name: str
    kind: OutputKind
    channels: int = 1

    def sample(self, batch: Any, index: int = 0) -> Any:
        """Sample ``index`` of a batched value (NumPy or torch) as ``NetworkOutputs`` holds it:
        the batch axis dropped, and a map's single channel too."""
        return batch[index, 0] if self.kind == "map" else batch[index]


@dataclass(frozen=True)
class RuntimeDecoder:
    """One decoder as the runtime sees it.

    Attributes:
        name: the name a model's metadata gives (``ModelMetadata.decoder``) and ``Layout.decoder``.
        outputs: its graph outputs, in the graph's order.
        decode: one panorama's ``NetworkOutputs`` and ``LayoutOptions`` (None: the defaults) →
            its ``Layout``; a missing output name raises ``KeyError``.
    """

    name: str
    outputs: tuple[OutputSpec, ...]
    decode: Callable[[NetworkOutputs, Optional[LayoutOptions]], Layout]

    @property
    def output_names(self) -> tuple[str, ...]:
        """The names of ``outputs``, in order."""
        return tuple(spec.name for spec in self.outputs)
