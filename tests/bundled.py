"""Facts about the default model and example panorama that ship with seg2reg."""

from __future__ import annotations

from pathlib import Path

BUNDLED_MODEL_NAME = "seg2reg-default-int8"
"""The ``name`` in the bundled model's metadata (``seg2reg export-onnx --name``)."""

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_IMAGE = EXAMPLES / "synthetic_room.jpg"
EXAMPLE_LABEL = EXAMPLES / "synthetic_room.json"
"""A room rendered by ``seg2reg synth`` (seed outside the training seeds) and its exact label."""
