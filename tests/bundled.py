"""Facts about the default model and example panorama that ship with seg2reg."""

from __future__ import annotations

from pathlib import Path

BUNDLED_MODEL_NAME = "seg2reg-default"
"""The ``name`` in the bundled model's metadata (``seg2reg export-onnx --name``)."""

EIGHT_BIT_MODEL = Path(__file__).resolve().parent / "assets" / "resnet18-int8-8bit.onnx"
"""The bundled model of earlier releases (ResNet-18, static int8 QDQ with 8-bit weights, 11.5 MB):
the kind of model whose fused int8 kernels overflow on x86 without VNNI (``int8_kernels``)."""

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_IMAGE = EXAMPLES / "synthetic_room.jpg"
EXAMPLE_LABEL = EXAMPLES / "synthetic_room.json"
"""A room rendered by ``seg2reg synth`` (seed outside the training seeds) and its exact label."""
