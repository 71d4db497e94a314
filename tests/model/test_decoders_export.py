"""Baseline decoders exported to ONNX: the CLI, the graph contract and metadata, torch against
onnxruntime, and ``LayoutPredictor`` and ``seg2reg evaluate`` on the exported files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")
from typer.testing import CliRunner

from seg2reg.cli.main import app
from seg2reg.data.synth import generate_sample
from seg2reg.model import decoders
from seg2reg.model.checkpoint import save_checkpoint
from seg2reg.model.export import export_onnx
from seg2reg.model.network import DensityNet, DensityNetConfig
from seg2reg.service.core.decoders import decode_layout
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.metrics import iou_2d
from seg2reg.service.core.model_metadata import ModelMetadata
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.runtime.onnx_runtime import ort
from seg2reg.service.runtime.predictor import LayoutPredictor

pytestmark = pytest.mark.torch

BASELINES = ("horizonnet", "led2")
OUTPUT_SHAPES = {
    "horizonnet": {"boundaries": [1, 2, 128], "corners": [1, 1, 128]},
    "led2": {"horizon_depth": [1, 1, 128], "layout_height": [1, 1]},
}
OPTIONS = LayoutOptions(align="off", polygon="raw", simplify_m=0.0)


def _trained_a_little(decoder: str) -> DensityNet:
    """A tiny net whose BatchNorm statistics come from a few batches (an untrained one is all noise)."""
    torch.manual_seed(0)
    config = DensityNetConfig(backbone="resnet18", input_height=64, input_width=128, decoder=decoder, column_dim=32)
    model = DensityNet(config).train()
    with torch.no_grad():
        for _ in range(3):
            model(torch.randn(2, 3, 64, 128))
    return model.eval()


@pytest.fixture(scope="module", params=BASELINES)
def exported(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> dict:
    decoder = request.param
    root = tmp_path_factory.mktemp(decoder)
    model = _trained_a_little(decoder)
    checkpoint = save_checkpoint(
        root / "last.pt",
        model_config=model.config,
        state_dict=model.state_dict(),
        train_config={"epochs": 1},
        epoch=1,
        step=3,
        metrics={},
    )
    out = root / f"{decoder}.onnx"
    result = CliRunner().invoke(app, ["export-onnx", str(checkpoint), "--out", str(out)])
    return {"decoder": decoder, "model": model, "checkpoint": checkpoint, "out": out, "result": result}


def test_the_cli_exports_a_passing_baseline_with_its_decoder_in_the_metadata(exported: dict) -> None:
    result, decoder = exported["result"], exported["decoder"]
    assert result.exit_code == 0, result.output
    assert "PASS" in result.output and f"decoder {decoder}" in result.output
    model = onnx.load(str(exported["out"]))
    outputs = {o.name: [d.dim_value for d in o.type.tensor_type.shape.dim] for o in model.graph.output}
    assert outputs == OUTPUT_SHAPES[decoder]
    meta = ModelMetadata.from_metadata_props({p.key: p.value for p in model.metadata_props}, "test")
    assert (meta.decoder, meta.head) == (decoder, f"{decoder}_conv1d_d32")
    assert meta.name == f"seg2reg-{decoder}-resnet18-64x128"


def test_onnxruntime_computes_what_torch_computes(exported: dict) -> None:
    decoder, model = exported["decoder"], exported["model"]
    session = ort.InferenceSession(str(exported["out"]), providers=["CPUExecutionProvider"])
    image = generate_sample(11, 64, 128).image
    names = list(OUTPUT_SHAPES[decoder])
    found = dict(zip(names, session.run(names, {"image": image[None]})))
    normalised = model.normalize(torch.from_numpy(image)[None])
    with torch.no_grad():
        expected = decoders.runtime_outputs(decoder, model(normalised))
    for name, reference in zip(names, expected):
        np.testing.assert_allclose(found[name], reference.numpy(), atol=1e-4, rtol=1e-5)
    if decoder == "horizonnet":
        assert 0.0 <= found["corners"].min() and found["corners"].max() <= 1.0


def test_the_predictor_runs_the_exported_baseline_end_to_end(exported: dict) -> None:
    decoder, model = exported["decoder"], exported["model"]
    predictor = LayoutPredictor(exported["out"], intra_op_threads=1)
    assert predictor.decoder == decoder
    image = generate_sample(11, 64, 128).image
    layout = predictor.predict(image, OPTIONS)
    assert layout.decoder == decoder and layout.n_vertices >= 3 and layout.layout_height > 1.6
    assert (layout.plane_agreement is None) == (decoder == "led2")
    with torch.no_grad():
        outputs = model(model.normalize(torch.from_numpy(image)[None]))
    reference = decode_layout(decoder, decoders.numpy_outputs(decoder, outputs, 0), OPTIONS)
    assert iou_2d(layout.floor_polygon, reference.floor_polygon) > 0.999
    assert layout.layout_height == pytest.approx(reference.layout_height, rel=1e-4)


def test_seg2reg_evaluate_scores_an_exported_baseline(exported: dict, tmp_path: Path) -> None:
    dataset = tmp_path / "rooms"
    assert CliRunner().invoke(app, ["synth", "--out", str(dataset), "--n", "2", "--size", "64x128"]).exit_code == 0
    report = tmp_path / "report.json"
    result = CliRunner().invoke(
        app,
        ["evaluate", "--dataset", "synthetic", "--root", str(dataset), "--model", str(exported["out"]),
         "--json", str(report)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    document = json.loads(report.read_text())
    assert document["n"] == 2 and 0.0 <= document["iou_2d"] <= 1.0
    primary, secondary = document["modes"]["primary"], document["modes"]["secondary"]
    assert primary["iou_2d"] == secondary["iou_2d"]  # no secondary cameras: one layout, scored twice


def test_a_baseline_exports_at_its_training_size_only_and_without_int8(exported: dict, tmp_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match="training height 64 only"):
        export_onnx(exported["checkpoint"], tmp_path / "big.onnx", height=96)
    with pytest.raises(InvalidParameterError, match="int8 export is for seg2reg models only"):
        export_onnx(exported["checkpoint"], tmp_path / "q.onnx", int8_calibration_dir=tmp_path)
