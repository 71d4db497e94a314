"""From a model's outputs to a ``Layout``, whichever decoder the model declares.

Every decoder is one module here defining its ``RuntimeDecoder`` (``record``: graph outputs and
post-processing), registered in ``DECODERS`` below:

* ``seg2reg`` — the density map and its flattened volume rendering, the paper's method
  (``seg2reg.service.core.layout.density_to_layout``).
* ``horizonnet`` — the HorizonNet-style baseline: per column the ceiling and floor boundary
  latitudes and a corner probability (``horizonnet``).
* ``led2`` — the LED²-Net-style baseline: per column the horizon depth, and one room height
  (``led2``).

All return the same ``Layout`` (``Layout.decoder`` names the one used), so the predictor, the
CLI, the REST service and the evaluation take any of them alike. The baselines have no secondary
cameras and report what only they can (``Layout.plane_agreement`` is None for ``led2``); each
module's docstring says what it reads of ``LayoutOptions``.
"""

from __future__ import annotations

from typing import Optional

from seg2reg.service.core.decoders import horizonnet, led2, seg2reg
from seg2reg.service.core.decoders.record import NetworkOutputs, OutputSpec, RuntimeDecoder
from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.core.registry import Registry

DECODERS: Registry[RuntimeDecoder] = Registry(
    "decoder", (seg2reg.DECODER, horizonnet.DECODER, led2.DECODER), InvalidModelError
)
"""The registry: every decoder the runtime knows, by name (``lookup``: ``InvalidModelError``)."""


def decode_layout(decoder: str, outputs: NetworkOutputs, options: Optional[LayoutOptions] = None) -> Layout:
    """The layout of one panorama's network outputs.

    Args:
        decoder: one of ``DECODERS``.
        outputs: ``NetworkOutputs`` of that decoder (``decoders.outputs``): ``logits`` (h, 2h);
            ``boundaries`` (2, W) and ``corners`` (1, W); or ``horizon_depth`` (1, W) and
            ``layout_height`` (1,).
        options: ``LayoutOptions`` (default: its defaults).

    Raises:
        InvalidModelError: an unknown decoder, or outputs lacking one of its names.
        InvalidDensityError: malformed outputs.
        NoValidLayoutError: the outputs describe no room around the camera.
    """
    record = DECODERS.lookup(decoder)
    try:
        return record.decode(outputs, options)
    except KeyError as exc:
        raise InvalidModelError(f"the {decoder} outputs lack {exc.args[0]!r}") from exc


__all__ = ["DECODERS", "NetworkOutputs", "OutputSpec", "RuntimeDecoder", "decode_layout"]
