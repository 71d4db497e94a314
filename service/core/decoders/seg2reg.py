"""The Seg2Reg decoder on the runtime side: the density map, post-processed by the layout engine.

Its one graph output ``logits`` is the (1, 1, h, 2h) map of density logits (pre-softplus), h at
most the input height; ``seg2reg.service.core.layout.density_to_layout`` flattens it to a ``Layout``
by volume rendering from the primary and the secondary cameras (the paper's method).
"""

from __future__ import annotations

from typing import Optional

from seg2reg.service.core.decoders.record import NetworkOutputs, OutputSpec, RuntimeDecoder
from seg2reg.service.core.layout import Layout, density_to_layout
from seg2reg.service.core.options import LayoutOptions

OUTPUT_NAME = "logits"
"""The graph output of a Seg2Reg model, the density logits."""


def _decode(outputs: NetworkOutputs, options: Optional[LayoutOptions]) -> Layout:
    return density_to_layout(outputs[OUTPUT_NAME], options)


DECODER = RuntimeDecoder("seg2reg", (OutputSpec(OUTPUT_NAME, "map"),), _decode)
