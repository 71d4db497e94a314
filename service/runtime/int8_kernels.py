"""Whether onnxruntime's fused int8 kernels compute a quantized model exactly on this CPU.

onnxruntime fuses a static QDQ model's int8 convolutions into uint8 × int8 kernels. On x86 CPUs
without VNNI (AVX2, AVX-512F) those kernels add pairs of products in 16 bits (``vpmaddubsw``),
which overflows with 8-bit weights: 255 · 127 · 2 > 2¹⁵. A model quantized with 7-bit weights
(``model/quantize.py``; |w| ≤ 64, so 255 · 64 · 2 < 2¹⁵) is exact everywhere. For an 8-bit model
on such a CPU the predictor opens its session with the fusion off (``session.disable_quant_qdq``):
each convolution then runs in float between its quantize and dequantize steps, which is exactly
the quantized graph, at about 1.8× the fused time (``docs/measured-facts.md``, "int8 without
VNNI overflows"). The int8 model bundled until the float32 Lite2 default has 8-bit weights
(``tests/assets/resnet18-int8-8bit.onnx``); on an AVX2-only AMD EPYC the fused kernels cost it
1.4 points of 2D IoU on the synthetic test.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Optional

SEVEN_BIT_WEIGHTS = "7-bit weights"
"""Said by the ``quantization`` note of a model's training metadata when its weights use 7 bits."""

VNNI_FLAGS = frozenset({"avx512_vnni", "avx_vnni", "amx_int8"})
"""/proc/cpuinfo flags of x86 CPUs whose int8 dot products accumulate in 32 bits."""

_X86 = frozenset({"x86_64", "amd64", "i386", "i686", "x86"})


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> Optional[frozenset[str]]:
    """The CPU's feature flags from ``cpuinfo``, or None where that cannot be read (not Linux)."""
    try:
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("flags"):
                return frozenset(line.split(":", 1)[1].split())
    except OSError:
        return None
    return None


def fused_int8_overflows(
    quantization: str, machine: Optional[str] = None, flags: Optional[frozenset[str]] = None
) -> bool:
    """Whether the fused int8 kernels would overflow on a model with this ``quantization`` note.

    Args:
        quantization: the model metadata's ``training["quantization"]`` ("" for a float model).
        machine: ``platform.machine()`` (default: this one's).
        flags: the CPU flags (default: ``cpu_flags()``; unknown flags on x86 count as no VNNI).

    Returns:
        True for an int8 model with 8-bit weights on an x86 CPU without VNNI; False for float or
        7-bit models, VNNI CPUs and other architectures (whose int8 kernels accumulate in 32 bits).
    """
    if "int8" not in quantization or SEVEN_BIT_WEIGHTS in quantization:
        return False
    if (machine or platform.machine()).lower() not in _X86:
        return False
    flags = cpu_flags() if flags is None else flags
    return flags is None or not flags & VNNI_FLAGS
