"""ONNX export: the CLI end to end (fp32 + int8), the graph contract, independent parity,
the runtime predictor on the exported file, and the refusal paths."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")
import cv2  # noqa: E402
from onnx import numpy_helper  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from seg2reg.cli.main import app  # noqa: E402
from seg2reg.data.synth import generate_sample  # noqa: E402
from seg2reg.model import export as export_module  # noqa: E402
from seg2reg.model.checkpoint import load_checkpoint, save_checkpoint  # noqa: E402
from seg2reg.model.export import ExportError, export_onnx, parity_case_passes  # noqa: E402
from seg2reg.model.network import DensityNet, DensityNetConfig  # noqa: E402
from seg2reg.model.parity import ParityCase  # noqa: E402
from seg2reg.service.core.model_metadata import ModelMetadata  # noqa: E402
from seg2reg.service.core.options import LayoutOptions  # noqa: E402
from seg2reg.service.runtime.onnx_runtime import ort  # noqa: E402

pytestmark = pytest.mark.torch

CONFIG = DensityNetConfig(backbone="resnet18", head_dim=16, head_stride=4, input_height=64, input_width=128)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A checkpoint of a tiny resnet18 net (BatchNorm statistics from a few batches), exported by the CLI."""
    root = tmp_path_factory.mktemp("export")
    torch.manual_seed(0)
    model = DensityNet(CONFIG).train()
    with torch.no_grad():
        for _ in range(3):
            model(torch.randn(2, 3, 64, 128))
    checkpoint = save_checkpoint(
        root / "last.pt",
        model_config=CONFIG,
        state_dict=model.state_dict(),
        train_config={"epochs": 1},
        epoch=1,
        step=10,
        metrics={"val_iou_2d": 0.42},
    )
    calibration = root / "calibration"
    calibration.mkdir()
    for seed in range(3):
        image = generate_sample(seed + 5, 96, 192).image
        cv2.imwrite(str(calibration / f"room{seed}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    (calibration / "notes.txt").write_text("ignored: not an image")
    out = root / "models" / "tiny.onnx"
    result = CliRunner().invoke(app, ["export-onnx", str(checkpoint), "--out", str(out), "--int8", str(calibration)])
    return {"root": root, "checkpoint": checkpoint, "out": out, "result": result}


def test_cli_exports_both_models_and_prints_a_passing_report(exported: dict) -> None:
    result = exported["result"]
    assert result.exit_code == 0, result.output
    assert "PASS" in result.output and "synthetic_room" in result.output and "int8 static QDQ" in result.output
    assert sorted(p.name for p in exported["out"].parent.iterdir()) == ["tiny.int8.onnx", "tiny.onnx"]


def test_graph_contract_metadata_and_single_file(exported: dict) -> None:
    model = onnx.load(str(exported["out"]))
    assert all(t.data_location != onnx.TensorProto.EXTERNAL for t in model.graph.initializer)
    assert model.opset_import[0].version >= 17
    (graph_input,), (graph_output,) = model.graph.input, model.graph.output
    assert graph_input.name == "image" and graph_input.type.tensor_type.elem_type == onnx.TensorProto.UINT8
    assert [d.dim_value for d in graph_input.type.tensor_type.shape.dim] == [1, 64, 128, 3]
    assert graph_output.name == "logits" and graph_output.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
    assert [d.dim_value for d in graph_output.type.tensor_type.shape.dim] == [1, 1, 64, 128]
    meta = ModelMetadata.from_metadata_props({p.key: p.value for p in model.metadata_props}, "test")
    assert (meta.name, meta.backbone, meta.head) == ("seg2reg-resnet18-64x128", "resnet18", "seg2reg_mlp_d16_s4")
    assert meta.input_format == "uint8_rgb_nhwc" and meta.mean == CONFIG.mean and meta.std == CONFIG.std
    assert meta.training["epoch"] == 1 and meta.training["metrics"] == {"val_iou_2d": 0.42}
    assert meta.training["weights"] == "final"


def test_onnx_matches_the_checkpoint_network_on_its_own_normalisation(exported: dict) -> None:
    """Independent of the export wrapper: NumPy normalisation + the rebuilt torch network."""
    network = load_checkpoint(exported["checkpoint"]).build_model()
    session = ort.InferenceSession(str(exported["out"]), providers=["CPUExecutionProvider"])
    image = generate_sample(11, 64, 128).image
    normalised = (image.astype(np.float32) / 255 - np.array(CONFIG.mean, np.float32)) / np.array(CONFIG.std, np.float32)
    with torch.no_grad():
        expected = network(torch.from_numpy(normalised.transpose(2, 0, 1)[None].copy()))[0, 0].numpy()
    (logits,) = session.run(["logits"], {"image": image[None]})
    assert np.abs(logits[0, 0] - expected).max() <= 1e-4


def test_int8_model_is_static_qdq_and_tracks_fp32(exported: dict) -> None:
    int8_path = exported["out"].with_suffix(".int8.onnx")
    ops = {node.op_type for node in onnx.load(str(int8_path)).graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= ops and "ConvInteger" not in ops
    graph = onnx.load(str(int8_path)).graph
    producers = {output: node for node in graph.node for output in node.output}
    upsample = producers["logits"]
    classifier = producers[upsample.input[0]]
    assert (upsample.op_type, classifier.op_type) == ("Resize", "Conv")  # float, not QDQ-wrapped
    float_weights = {t.name for t in graph.initializer if t.data_type == onnx.TensorProto.FLOAT}
    assert classifier.input[1] in float_weights and classifier.input[1] not in producers
    assert int8_path.stat().st_size < 0.4 * exported["out"].stat().st_size
    fp32 = ort.InferenceSession(str(exported["out"]), providers=["CPUExecutionProvider"])
    int8 = ort.InferenceSession(str(int8_path), providers=["CPUExecutionProvider"])
    image = generate_sample(6, 64, 128).image[None]
    a, b = (s.run(["logits"], {"image": image})[0].ravel() for s in (fp32, int8))
    assert np.corrcoef(a, b)[0, 1] > 0.95


def test_int8_kernels_compute_the_quantized_graph_on_this_cpu(exported: dict) -> None:
    """Fused int8 kernels (the runtime's) against the same QDQ graph run op by op in float: with
    7-bit weights no 16-bit sum overflows, on CPUs with VNNI or without."""
    int8_path = exported["out"].with_suffix(".int8.onnx")
    graph = onnx.load(str(int8_path)).graph
    weights = [numpy_helper.to_array(t) for t in graph.initializer if t.data_type == onnx.TensorProto.INT8]
    assert weights and all(np.abs(w.astype(np.int16)).max() <= 64 for w in weights)  # 255 · 64 · 2 < 2¹⁵
    unfused = ort.SessionOptions()
    unfused.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    fused = ort.InferenceSession(str(int8_path), providers=["CPUExecutionProvider"])
    reference = ort.InferenceSession(str(int8_path), sess_options=unfused, providers=["CPUExecutionProvider"])
    for seed in (6, 7):
        image = generate_sample(seed, 64, 128).image[None]
        a, b = (s.run(["logits"], {"image": image})[0] for s in (fused, reference))
        assert np.abs(a - b).max() <= 0.02 * np.abs(b).max() + 1e-3


def test_int8_export_fuses_its_convolutions(exported: dict, tmp_path: Path) -> None:
    """Each quantized convolution becomes one fused int8 kernel (none is left to run in float)."""
    int8_path = exported["out"].with_suffix(".int8.onnx")
    quantized_convs = sum(
        node.op_type == "Conv" and any(i.endswith("_DequantizeLinear_Output") for i in node.input[1:2])
        for node in onnx.load(str(int8_path)).graph.node
    )
    assert quantized_convs > 0 and _fused_convolutions(int8_path, tmp_path) == quantized_convs


def test_layout_predictor_runs_the_exported_model(exported: dict) -> None:
    predictor_module = pytest.importorskip("seg2reg.service.runtime.predictor")
    predictor = predictor_module.LayoutPredictor(exported["out"], intra_op_threads=1)
    assert predictor.input_size == (64, 128)
    image = generate_sample(3, 128, 256).image
    prediction = predictor.predict_logits(image)
    session = ort.InferenceSession(str(exported["out"]), providers=["CPUExecutionProvider"])
    resized = cv2.resize(image, (128, 64), interpolation=cv2.INTER_AREA)
    (direct,) = session.run(["logits"], {"image": resized[None]})
    assert prediction.logits.shape == (64, 128)
    assert np.abs(prediction.logits - direct[0, 0]).max() <= 1e-3
    layout = predictor.predict(image, LayoutOptions(camera_height_m=1.5))
    assert layout.floor_polygon.shape[1] == 2 and layout.layout_height > 0


def test_failed_parity_writes_nothing(exported: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def copy_graph(wrapper, path: Path, height: int, width: int) -> None:
        shutil.copyfile(exported["out"], path)

    bad = ParityCase("random", max_abs_diff=1e-2, max_abs_logit=1.0, correlation=0.99, layout_iou_2d=1.0)
    monkeypatch.setattr(export_module, "_export_graph", copy_graph)
    monkeypatch.setattr(export_module, "compare_models", lambda *args: (bad,))
    with pytest.raises(ExportError, match="parity check failed") as failure:
        export_onnx(load_checkpoint(exported["checkpoint"]), tmp_path / "bad.onnx")
    # the over-bound input was re-run in float64: this tiny ResNet's own float32 error is ~1e-6
    noise = float(failure.value.message.split("reference float32 vs float64 ")[1].split(")")[0])
    assert 0 < noise < 1e-4
    assert list(tmp_path.iterdir()) == []


def test_parity_rule() -> None:
    def case(diff: float, scale: float, iou) -> ParityCase:
        return ParityCase("x", max_abs_diff=diff, max_abs_logit=scale, correlation=1.0, layout_iou_2d=iou)

    assert parity_case_passes(case(9e-5, 0.5, 0.9995))
    assert not parity_case_passes(case(2.5e-4, 10.0, 1.0))  # bound 1e-4 + 1e-5·10 = 2e-4
    assert parity_case_passes(case(1e-3, 1e3, None))  # bound 1e-4 + 1e-5·1000 = 1.01e-2
    assert not parity_case_passes(case(1e-5, 10.0, 0.998))
    noisy = ParityCase(
        "x", max_abs_diff=5e-4, max_abs_logit=20.0, correlation=1.0, layout_iou_2d=None, float32_noise=2e-4
    )
    assert parity_case_passes(noisy)  # bound 1e-4 + 2e-4 + 2·2e-4 = 7e-4
    assert not parity_case_passes(dataclasses.replace(noisy, float32_noise=5e-5))  # bound 4e-4


def test_cli_errors_go_to_stderr_with_non_zero_exit(exported: dict, tmp_path: Path) -> None:
    runner = CliRunner()
    missing = runner.invoke(app, ["export-onnx", str(tmp_path / "none.pt"), "--out", str(tmp_path / "m.onnx")])
    assert missing.exit_code == 2 and "checkpoint not found" in missing.stderr
    size = runner.invoke(
        app, ["export-onnx", str(exported["checkpoint"]), "--out", str(tmp_path / "m.onnx"), "--height", "50"]
    )
    assert size.exit_code == 2 and "multiple of 32" in size.stderr
    empty = tmp_path / "empty"
    empty.mkdir()
    calib = runner.invoke(
        app, ["export-onnx", str(exported["checkpoint"]), "--out", str(tmp_path / "m.onnx"), "--int8", str(empty)]
    )
    assert calib.exit_code == 2 and "no usable 2:1 panorama" in calib.stderr
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    bad = runner.invoke(app, ["export-onnx", str(garbage), "--out", str(tmp_path / "m.onnx")])
    assert bad.exit_code == 2 and "not a torch checkpoint (torch.save writes a zip archive" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1  # one line, not torch's advice on weights_only
    folder = runner.invoke(app, ["export-onnx", str(tmp_path), "--out", str(tmp_path / "m.onnx")])
    assert folder.exit_code == 2 and "a folder, not a checkpoint file" in folder.stderr
    text = runner.invoke(app, ["export-onnx", str(exported["checkpoint"]), "--out", str(tmp_path / "m.txt")])
    assert text.exit_code == 2 and "name the .onnx file to write" in text.stderr
    assert not (tmp_path / "m.onnx").exists() and not (tmp_path / "m.txt").exists()


def test_a_graph_with_one_weight_tensor_off_by_one_percent_is_refused(
    exported: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The head's classifier weights scaled by 1.01 inside the ONNX file: torch and the file
    now compute different logits, and the export must say so and write nothing."""
    real_export = export_module._export_graph

    def perturbed_export(wrapper, path: Path, height: int, width: int) -> None:
        real_export(wrapper, path, height, width)
        model = onnx.load(str(path))
        classifier = wrapper.network.head.classifier.weight.detach().numpy()
        (tensor,) = [t for t in model.graph.initializer if tuple(t.dims) == classifier.shape]
        weights = onnx.numpy_helper.to_array(tensor)
        tensor.CopyFrom(onnx.numpy_helper.from_array(weights * np.float32(1.01), tensor.name))
        onnx.save(model, str(path))

    monkeypatch.setattr(export_module, "_export_graph", perturbed_export)
    with pytest.raises(ExportError, match="parity check failed"):
        export_onnx(load_checkpoint(exported["checkpoint"]), tmp_path / "perturbed.onnx")
    assert list(tmp_path.iterdir()) == []


def test_an_ill_conditioned_layout_is_judged_against_its_own_stability() -> None:
    exact_logits = ParityCase("random", max_abs_diff=8.6e-6, max_abs_logit=11.0, correlation=1.0, layout_iou_2d=0.997)
    assert not parity_case_passes(exact_logits)  # not measured: the plain 0.999 applies
    assert parity_case_passes(dataclasses.replace(exact_logits, layout_stability=0.99))
    assert not parity_case_passes(dataclasses.replace(exact_logits, layout_stability=0.998))
    wrong_logits = dataclasses.replace(exact_logits, max_abs_diff=1e-3, layout_stability=0.5)
    assert not parity_case_passes(wrong_logits)  # bound 1e-4 + 1e-5·11 = 2.1e-4


def test_an_exact_export_of_a_layout_that_flips_on_tiny_noise_passes() -> None:
    """A reference whose layout moves under noise of the export's own size (3e-5, far inside the
    tolerance): three draws at the tolerance alone kept IoU 0.99998 and failed this export."""
    from seg2reg.model.export import with_layout_stability
    from seg2reg.model.parity import compare
    from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout

    box = np.array([[-2.0, -1.5], [2.5, -1.5], [2.5, 2.0], [-2.0, 2.0]])
    room = density_logits_from_layout(box, 2.8, 64, 128)
    reference = (room + np.random.default_rng(1).normal(0.0, 3.0, size=room.shape)).astype(np.float32)
    signs = np.random.default_rng(100).choice([-1.0, 1.0], size=room.shape)
    exact = compare("ill-conditioned", reference, (reference + 3e-5 * signs).astype(np.float32))
    assert exact.layout_iou_2d is not None and exact.layout_iou_2d < 0.999
    assert parity_case_passes(with_layout_stability(exact, reference))
    wrong = compare("ill-conditioned", reference, (reference + 1e-3 * signs).astype(np.float32))
    assert not parity_case_passes(with_layout_stability(wrong, reference))


def test_layout_stability_separates_a_room_from_noise() -> None:
    from seg2reg.model.parity import layout_stability
    from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout

    box = np.array([[-2.0, -1.5], [2.5, -1.5], [2.5, 2.0], [-2.0, 2.0]])
    room = density_logits_from_layout(box, 2.8, 64, 128).astype(np.float32)
    assert layout_stability(room, (2e-4,)) > 0.9999
    noise = np.random.default_rng(3).normal(0.0, 3.0, size=(64, 128)).astype(np.float32)
    assert layout_stability(noise, (2e-4,)) < 0.999


def test_an_8_bit_model_requantized_to_7_bits_keeps_its_weights_and_runs_exactly(tmp_path: Path) -> None:
    from seg2reg.model.quantize import requantize_seven_bit
    from seg2reg.service.runtime.int8_kernels import SEVEN_BIT_WEIGHTS, fused_int8_overflows
    from seg2reg.service.runtime.predictor import LayoutPredictor
    from tests.bundled import EIGHT_BIT_MODEL

    out = tmp_path / "seven.onnx"
    assert requantize_seven_bit(EIGHT_BIT_MODEL, out) > 0
    source = {t.name: t for t in onnx.load(str(EIGHT_BIT_MODEL)).graph.initializer}
    graph = onnx.load(str(out)).graph
    for node in (n for n in graph.node if n.op_type == "DequantizeLinear"):
        tensor = next((t for t in graph.initializer if t.name == node.input[0]), None)
        if tensor is None or tensor.data_type != onnx.TensorProto.INT8:
            continue
        new = numpy_helper.to_array(tensor).astype(np.float32)
        scale = numpy_helper.to_array(next(t for t in graph.initializer if t.name == node.input[1]))
        old = numpy_helper.to_array(source[tensor.name]).astype(np.float32)
        old_scale = numpy_helper.to_array(source[node.input[1]])
        assert np.abs(new).max() <= 64
        axis = [1] * new.ndim
        axis[0] = -1
        shape = axis if scale.ndim else []
        dequantized, original = new * scale.reshape(shape), old * old_scale.reshape(shape)
        assert np.all(np.abs(dequantized - original) <= scale.reshape(shape) / 2 + 1e-7)
    predictor = LayoutPredictor(out, intra_op_threads=1)
    assert SEVEN_BIT_WEIGHTS in predictor.metadata.training["quantization"]
    assert not fused_int8_overflows(predictor.metadata.training["quantization"], "x86_64", frozenset({"avx2"}))
    unfused = ort.SessionOptions()
    unfused.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    fused = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    reference = ort.InferenceSession(str(out), sess_options=unfused, providers=["CPUExecutionProvider"])
    image = generate_sample(11, 256, 512).image[None]
    a, b = (s.run(["logits"], {"image": image})[0] for s in (fused, reference))
    assert np.abs(a - b).max() <= 0.05 * np.abs(b).max()
    # onnxruntime fuses a convolution only while its bias scale is input × weight scale: the
    # requantized model must fuse as many as the source does (else it runs them in float).
    assert _fused_convolutions(out, tmp_path) == _fused_convolutions(EIGHT_BIT_MODEL, tmp_path) > 0


def _fused_convolutions(model: Path, scratch: Path) -> int:
    """QLinearConv nodes in onnxruntime's optimised graph of ``model`` (fused int8 convolutions)."""
    options = ort.SessionOptions()
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED
    options.optimized_model_filepath = str(scratch / f"optimised-{model.name}")
    ort.InferenceSession(str(model), sess_options=options, providers=["CPUExecutionProvider"])
    return sum(node.op_type == "QLinearConv" for node in onnx.load(options.optimized_model_filepath).graph.node)


def test_the_int8_path_may_not_overwrite_the_checkpoint_or_the_fp32_model(exported: dict, tmp_path: Path) -> None:
    """``--int8-out ck.pt`` replaced the 179 MB checkpoint with the int8 model, ``--int8-out`` equal to
    ``--out`` the fp32 model; ``--int8-out q.txt`` was accepted and ``--int8-out`` alone ignored."""
    runner = CliRunner()
    checkpoint = tmp_path / "ck.onnx"  # a checkpoint of any name: the suffix alone would not catch it
    checkpoint.write_bytes(exported["checkpoint"].read_bytes())
    before = checkpoint.read_bytes()
    out = tmp_path / "m.onnx"
    calibration = str(exported["root"] / "calibration")
    base = ["export-onnx", str(checkpoint), "--out", str(out)]
    for int8_out, message in (
        (checkpoint, "is the fp32 model's or the checkpoint's"),
        (out, "is the fp32 model's or the checkpoint's"),
        (tmp_path / "q.txt", "name the .onnx file to write"),
    ):
        result = runner.invoke(app, [*base, "--int8", calibration, "--int8-out", str(int8_out)])
        assert result.exit_code == 2 and message in result.stderr, result.output
    alone = runner.invoke(app, [*base, "--int8-out", str(tmp_path / "q.onnx")])
    assert alone.exit_code == 2 and "give --int8 CALIBRATION_DIR too" in alone.stderr
    assert checkpoint.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ck.onnx"]
