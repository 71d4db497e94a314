"""onnxruntime, imported with its telemetry off: every seg2reg module takes ``ort`` from here.

onnxruntime 1.32 opens an offline telemetry store at import time: it writes ``$TMPDIR/.ses``
(the first launch time and a random device id) unless ``ORT_DISABLE_TELEMETRY`` is set *before*
the import, and its session events go to ``~/.cache/Microsoft`` unless
``disable_telemetry_events()`` is called. Both are done here, so the service, the CLI and the
exporter leave no files behind. A user's own ``ORT_DISABLE_TELEMETRY`` setting is kept.
Importing onnxruntime elsewhere first is the one thing this cannot undo.
"""

from __future__ import annotations

import os

os.environ.setdefault("ORT_DISABLE_TELEMETRY", "1")

import onnxruntime as ort  # noqa: E402

ort.disable_telemetry_events()

__all__ = ["ort"]
