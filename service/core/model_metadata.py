"""The contract between an exported ONNX density model and the runtime.

``seg2reg export-onnx`` writes these keys into the model's ``metadata_props``;
``LayoutPredictor`` reads and validates them and refuses a model without them.

Graph interface (both fixed by this contract):
    input  ``image``  — see ``input_format``:
        ``"uint8_rgb_nhwc"``: uint8 (1, H, W, 3) RGB; normalisation happens inside the
        graph, so the runtime only resizes.
        ``"float32_rgb_nchw"``: float32 (1, 3, H, W) RGB, the runtime computes
        (pixel / 255 − mean) / std with the recorded ``mean``/``std``.
    outputs — those of the ``decoder`` the model declares, in order: ``RuntimeDecoder.outputs`` of
        its record in ``seg2reg.service.core.decoders.DECODERS`` (each decoder's module documents
        them). ``"seg2reg"``, the default and every model exported before decoders existed, has
        one: ``logits`` float32 (1, 1, h, w), the density logits (pre-softplus) with w = 2h
        (h may be below H when the head runs at lower resolution). The runtime turns them into a
        ``Layout`` with ``seg2reg.service.core.decoders.decode_layout``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping

from seg2reg.service.core.decoders import DECODERS
from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.core.geometry.equirect import CONVENTION_VERSION
from seg2reg.service.core.json_text import parse_json

INPUT_NAME = "image"
INPUT_FORMATS = ("uint8_rgb_nhwc", "float32_rgb_nchw")
DEFAULT_DECODER = "seg2reg"
METADATA_KEY = "seg2reg"
"""All metadata lives as one JSON object under this ``metadata_props`` key."""


@dataclass(frozen=True)
class ModelMetadata:
    """What a seg2reg ONNX model declares about itself.

    Attributes:
        name: model name shown in API responses.
        input_height: H of the network input, pixels.
        input_width: W of the network input, pixels (= 2H).
        input_format: one of ``INPUT_FORMATS``.
        mean: per-channel RGB mean on the 0–1 scale.
        std: per-channel RGB std on the 0–1 scale.
        convention_version: ``equirect.CONVENTION_VERSION`` at export time.
        backbone: backbone registry name.
        head: head description (e.g. ``"seg2reg_mlp_d64"``).
        training: free-form training summary (data, epochs, metrics).
        decoder: which decoder's outputs the graph returns (``DECODERS``); absent from models
            exported before the baselines existed, which are all ``"seg2reg"``.
    """

    name: str
    input_height: int
    input_width: int
    input_format: str = "uint8_rgb_nhwc"
    mean: tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: tuple[float, float, float] = (0.229, 0.224, 0.225)
    convention_version: str = CONVENTION_VERSION
    backbone: str = ""
    head: str = ""
    training: Mapping[str, Any] = field(default_factory=dict)
    decoder: str = DEFAULT_DECODER

    def to_metadata_props(self) -> dict[str, str]:
        """Serialise for ``onnx.helper.set_model_props`` / ``model.metadata_props``.

        A Seg2Reg model's entry leaves ``decoder`` out, so it is what it was before the baselines
        and seg2reg versions without them still read it; a baseline's names its decoder."""
        fields = asdict(self)
        if fields["decoder"] == DEFAULT_DECODER:
            del fields["decoder"]
        return {METADATA_KEY: json.dumps(fields, sort_keys=True)}

    @classmethod
    def from_metadata_props(cls, props: Mapping[str, str], source: str) -> "ModelMetadata":
        """Parse and validate; raise ``InvalidModelError`` naming ``source`` on any problem."""
        if METADATA_KEY not in props:
            raise InvalidModelError(
                f"{source}: not a seg2reg model (no '{METADATA_KEY}' metadata); export it with `seg2reg export-onnx`"
            )
        try:
            raw = parse_json(props[METADATA_KEY])
            meta = cls(**{**raw, "mean": tuple(raw["mean"]), "std": tuple(raw["std"])})
        except KeyError as exc:
            raise InvalidModelError(f"{source}: malformed seg2reg metadata: no {exc.args[0]!r}") from exc
        except (ValueError, TypeError) as exc:
            raise InvalidModelError(f"{source}: malformed seg2reg metadata: {exc}") from exc
        try:
            meta.validate(source)
        except TypeError as exc:  # a field of the wrong type ("input_height": "256")
            raise InvalidModelError(f"{source}: malformed seg2reg metadata: a field of the wrong type ({exc})") from exc
        return meta

    def validate(self, source: str) -> None:
        """Raise ``InvalidModelError`` if the declared interface is unusable."""
        if self.convention_version != CONVENTION_VERSION:
            raise InvalidModelError(
                f"{source}: model uses coordinate convention {self.convention_version!r}, "
                f"this seg2reg expects {CONVENTION_VERSION!r}"
            )
        if self.decoder not in DECODERS:
            raise InvalidModelError(
                f"{source}: unknown decoder {self.decoder!r}; this seg2reg knows {', '.join(DECODERS)}"
            )
        if self.input_format not in INPUT_FORMATS:
            raise InvalidModelError(f"{source}: unknown input_format {self.input_format!r}")
        if self.input_height <= 0 or self.input_width != 2 * self.input_height:
            raise InvalidModelError(f"{source}: input must be H×2H, got {self.input_height}×{self.input_width}")
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise InvalidModelError(f"{source}: mean/std must be 3 values with std > 0")
