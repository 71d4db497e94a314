"""When the predictor runs a quantized model unfused (``seg2reg.service.runtime.int8_kernels``): 8-bit
weights on x86 without VNNI, where the fused kernels' 16-bit pair sums overflow."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.service.core.model_metadata import INPUT_NAME
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.runtime import int8_kernels
from seg2reg.service.runtime.int8_kernels import SEVEN_BIT_WEIGHTS, cpu_flags, fused_int8_overflows
from seg2reg.service.runtime.onnx_runtime import ort
from seg2reg.service.runtime.predictor import LayoutPredictor
from tests.bundled import EIGHT_BIT_MODEL

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "synthetic_room.jpg"

EIGHT_BIT = "int8 static QDQ per-channel, 32 calibration images"  # the earlier bundled model's note
SEVEN_BIT = f"int8 static QDQ per-channel, {SEVEN_BIT_WEIGHTS}, 32 calibration images"
AVX2 = frozenset({"sse4_2", "avx", "avx2", "fma"})
VNNI = AVX2 | {"avx512f", "avx512_vnni"}


@pytest.mark.parametrize(
    ("quantization", "machine", "flags", "overflows"),
    [
        (EIGHT_BIT, "x86_64", AVX2, True),
        (EIGHT_BIT, "x86_64", VNNI, False),
        (EIGHT_BIT, "x86_64", AVX2 | {"avx_vnni"}, False),  # AVX-VNNI (Alder Lake and later)
        (EIGHT_BIT, "AMD64", AVX2, True),  # Windows spells it so
        (EIGHT_BIT, "aarch64", frozenset(), False),  # Arm's int8 dot products accumulate in 32 bits
        (SEVEN_BIT, "x86_64", AVX2, False),
        ("", "x86_64", AVX2, False),  # a float model
    ],
)
def test_only_8_bit_weights_on_x86_without_vnni_overflow(
    quantization: str, machine: str, flags: frozenset[str], overflows: bool
) -> None:
    assert fused_int8_overflows(quantization, machine, flags) is overflows


def test_flags_are_read_from_cpuinfo(tmp_path: Path) -> None:
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: Test CPU\nflags\t\t: fpu sse2 avx2 avx512_vnni\n")
    assert cpu_flags(cpuinfo) == {"fpu", "sse2", "avx2", "avx512_vnni"}
    assert cpu_flags(tmp_path / "absent") is None


def _fusion_disabled(predictor: LayoutPredictor) -> bool:
    options = predictor._session.get_session_options()
    try:
        return options.get_session_config_entry("session.disable_quant_qdq") == "1"
    except RuntimeError:  # never set
        return False


@pytest.mark.parametrize(("flags", "fused"), [(AVX2, False), (VNNI, True)])
def test_the_earlier_8_bit_model_runs_unfused_without_vnni(
    monkeypatch: pytest.MonkeyPatch, flags: frozenset[str], fused: bool
) -> None:
    monkeypatch.setattr(int8_kernels, "cpu_flags", lambda: flags)
    monkeypatch.setattr(int8_kernels.platform, "machine", lambda: "x86_64")
    predictor = LayoutPredictor(EIGHT_BIT_MODEL, intra_op_threads=1)
    assert SEVEN_BIT_WEIGHTS not in predictor.metadata.training["quantization"]
    assert _fusion_disabled(predictor) is not fused
    if fused:
        return
    unfused = ort.SessionOptions()
    unfused.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    reference = ort.InferenceSession(str(predictor.model_path), unfused, providers=["CPUExecutionProvider"])
    image = cv2.resize(cv2.imread(str(EXAMPLE))[:, :, ::-1], predictor.input_size[::-1], interpolation=cv2.INTER_AREA)
    expected = reference.run(None, {INPUT_NAME: np.ascontiguousarray(image)[None]})[0][0, 0]
    logits = predictor.predict_logits(image, LayoutOptions(align="off")).logits
    assert np.abs(logits - expected).max() < 0.05 * np.abs(expected).max()  # the graph as quantized
