"""Backbone registry, pyramid shapes, reference parameter names and weight loading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from seg2reg.model.backbones import BACKBONES, create_backbone, list_backbones  # noqa: E402
from seg2reg.model.backbones.swin import SwinBlock, window_attention_mask  # noqa: E402
from seg2reg.model.backbones.weights import BackboneWeightsError  # noqa: E402
from seg2reg.service.core.errors import InvalidParameterError  # noqa: E402

pytestmark = pytest.mark.torch

EXPECTED_CHANNELS = {
    "resnet18": (64, 128, 256, 512),
    "resnet34": (64, 128, 256, 512),
    "resnet50": (256, 512, 1024, 2048),
    "hrnet_w18": (18, 36, 72, 144),
    "hrnet_w32": (32, 64, 128, 256),
    "convnext_tiny": (96, 192, 384, 768),
    "swin_tiny": (96, 192, 384, 768),
    "efficientnet_lite0": (24, 40, 112, 320),
    "efficientnet_lite1": (24, 40, 112, 320),
    "efficientnet_lite2": (24, 48, 120, 352),
}
# Published totals (torchvision / timm model cards) minus their classifiers:
# resnet fc 512·1000+1000 (2048·1000+1000 for resnet50); convnext/swin head 768·1000+1000 + norm 2·768.
EXPECTED_PARAMETERS = {
    "resnet18": 11_689_512 - 513_000,
    "resnet34": 21_797_672 - 513_000,
    "resnet50": 25_557_032 - 2_049_000,
    "convnext_tiny": 28_589_128 - 770_536,
    "swin_tiny": 28_288_354 - 770_536,
}
# (key, shape) pairs from the reference implementations; None shape = dropped (classifier/buffer).
REFERENCE_KEYS = {
    "resnet18": [
        ("layer1.0.conv1.weight", (64, 64, 3, 3)),
        ("layer2.0.downsample.0.weight", (128, 64, 1, 1)),
        ("bn1.running_var", (64,)),
        ("fc.weight", None),
    ],
    "resnet50": [("layer1.0.conv3.weight", (256, 64, 1, 1)), ("layer4.0.conv2.weight", (512, 512, 3, 3))],
    "hrnet_w18": [
        ("conv2.weight", (64, 64, 3, 3)),
        ("layer1.0.downsample.0.weight", (256, 64, 1, 1)),
        ("transition1.1.0.0.weight", (36, 256, 3, 3)),
        ("stage2.0.branches.0.0.conv1.weight", (18, 18, 3, 3)),
        ("stage3.3.fuse_layers.0.2.0.weight", (18, 72, 1, 1)),
        ("stage4.2.fuse_layers.3.0.2.0.weight", (144, 18, 3, 3)),
        ("incre_modules.0.0.conv1.weight", None),
        ("classifier.weight", None),
    ],
    "convnext_tiny": [
        ("stem.0.weight", (96, 3, 4, 4)),
        ("stages.0.blocks.0.conv_dw.weight", (96, 1, 7, 7)),
        ("stages.0.blocks.0.gamma", (96,)),
        ("stages.1.downsample.1.weight", (192, 96, 2, 2)),
        ("stages.2.blocks.8.mlp.fc1.weight", (1536, 384)),
        ("head.fc.weight", None),
    ],
    "swin_tiny": [
        ("patch_embed.proj.weight", (96, 3, 4, 4)),
        ("layers.0.blocks.0.attn.relative_position_bias_table", (169, 3)),
        ("layers.3.blocks.1.attn.qkv.weight", (2304, 768)),
        ("layers.1.downsample.reduction.weight", (192, 384)),
        ("layers.0.blocks.1.attn.relative_position_index", None),
        ("norm.weight", None),
        ("head.fc.weight", None),
    ],
    "efficientnet_lite0": [
        ("_conv_stem.weight", (32, 3, 3, 3)),
        ("_bn0.running_var", (32,)),
        ("_blocks.0._depthwise_conv.weight", (32, 1, 3, 3)),
        ("_blocks.1._expand_conv.weight", (96, 16, 1, 1)),
        ("_blocks.3._depthwise_conv.weight", (144, 1, 5, 5)),
        ("_blocks.15._project_conv.weight", (320, 1152, 1, 1)),
        ("_conv_head.weight", None),
        ("_bn1.weight", None),
        ("_fc.weight", None),
    ],
    "efficientnet_lite2": [
        ("_blocks.20._project_conv.weight", (352, 1152 + 96, 1, 1)),
        ("_blocks.7._expand_conv.weight", (288, 48, 1, 1)),
    ],
}


@pytest.fixture(scope="module")
def backbones() -> dict:
    torch.manual_seed(0)
    return {name: create_backbone(name).eval() for name in list_backbones()}


def test_registry_lists_all_and_rejects_unknown_names() -> None:
    assert list_backbones() == sorted(EXPECTED_CHANNELS)
    # A bad name is the user's input: the same error class as a bad decoder name, not a ValueError.
    with pytest.raises(InvalidParameterError, match="unknown backbone 'vgg16'.*convnext_tiny.*swin_tiny") as caught:
        create_backbone("vgg16")
    assert not isinstance(caught.value, ValueError) and caught.value.code == "invalid_parameter"
    with pytest.raises(InvalidParameterError, match="unknown backbone 'vgg16'"):
        BACKBONES.lookup("vgg16")


@pytest.mark.parametrize("name", sorted(EXPECTED_CHANNELS))
def test_pyramid_channels_strides_and_shapes(backbones: dict, name: str) -> None:
    backbone = backbones[name]
    assert backbone.feature_info.channels() == EXPECTED_CHANNELS[name]
    assert backbone.feature_info.strides() == (4, 8, 16, 32)
    with torch.no_grad():
        features = backbone(torch.randn(2, 3, 64, 128))
    assert [tuple(f.shape) for f in features] == [
        (2, c, 64 // s, 128 // s) for c, s in zip(EXPECTED_CHANNELS[name], (4, 8, 16, 32))
    ]
    assert all(torch.isfinite(f).all() for f in features)


@pytest.mark.parametrize("name", sorted(EXPECTED_PARAMETERS))
def test_parameter_counts_match_the_reference_models_without_classifier(backbones: dict, name: str) -> None:
    assert sum(p.numel() for p in backbones[name].parameters()) == EXPECTED_PARAMETERS[name]


@pytest.mark.parametrize("name", sorted(REFERENCE_KEYS))
def test_reference_parameter_names_and_shapes(backbones: dict, name: str) -> None:
    state = backbones[name].state_dict()
    for key, shape in REFERENCE_KEYS[name]:
        if shape is None:
            assert key not in state
            assert BACKBONES[name].weights.map({key: torch.zeros(1)}) == {}
        else:
            assert tuple(state[key].shape) == shape, key


def _reference_file(tmp_path: Path, name: str, state: dict, wrap: bool = False) -> Path:
    path = tmp_path / f"{name}.pth"
    torch.save({"state_dict": state} if wrap else state, path)
    return path


def _reference_state(backbone, name: str) -> dict:
    """The backbone's own keys with fresh random values, plus the reference classifier keys."""
    state = {
        k: torch.randn_like(v.float()).to(v.dtype) if v.is_floating_point() else v
        for k, v in backbone.state_dict().items()
    }
    for key, shape in REFERENCE_KEYS[name]:
        if shape is None:
            state[key] = torch.randn(3, 2)
    return state


@pytest.mark.parametrize("name", ["resnet18", "hrnet_w18"])
def test_reference_weight_file_loads_exactly(backbones: dict, tmp_path: Path, name: str) -> None:
    reference = _reference_state(backbones[name], name)
    loaded = create_backbone(name, _reference_file(tmp_path, name, reference, wrap=name == "hrnet_w18"))
    for key, value in loaded.state_dict().items():
        assert torch.equal(value, reference[key]), key


def test_legacy_swin_keys_and_dataparallel_prefix_are_mapped(backbones: dict, tmp_path: Path) -> None:
    own = _reference_state(backbones["swin_tiny"], "swin_tiny")
    legacy = {}
    for key, value in own.items():
        if ".downsample." in key:
            stage = int(key.split(".")[1])
            key = key.replace(f"layers.{stage}.downsample", f"layers.{stage - 1}.downsample")
        legacy[f"module.{key}"] = value
    legacy["module.layers.0.blocks.1.attn_mask"] = torch.zeros(64, 49, 49)
    loaded = create_backbone("swin_tiny", _reference_file(tmp_path, "swin", legacy))
    assert torch.equal(
        loaded.state_dict()["layers.1.downsample.reduction.weight"], own["layers.1.downsample.reduction.weight"]
    )


def test_mismatched_files_name_the_offending_keys(backbones: dict, tmp_path: Path) -> None:
    state = backbones["resnet18"].state_dict()
    missing = {k: v for k, v in state.items() if k != "layer3.1.bn2.weight"}
    with pytest.raises(BackboneWeightsError, match=r"missing 1 backbone keys: layer3\.1\.bn2\.weight"):
        create_backbone("resnet18", _reference_file(tmp_path, "a", missing))
    extra = {**state, "layer5.0.conv1.weight": torch.zeros(1)}
    with pytest.raises(BackboneWeightsError, match=r"1 unexpected keys: layer5\.0\.conv1\.weight"):
        create_backbone("resnet18", _reference_file(tmp_path, "b", extra))
    wrong = {**state, "conv1.weight": torch.zeros(64, 3, 3, 3)}
    with pytest.raises(BackboneWeightsError, match=r"conv1\.weight \(64, 3, 3, 3\) \(expected \(64, 3, 7, 7\)\)"):
        create_backbone("resnet18", _reference_file(tmp_path, "c", wrong))


class _Pickled:
    """Arbitrary object: must not be unpickled."""


def test_pickled_weights_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "evil.pth"
    torch.save({"conv1.weight": _Pickled()}, path)
    with pytest.raises(BackboneWeightsError, match="weights-only"):
        create_backbone("resnet18", path)
    with pytest.raises(BackboneWeightsError, match="not found"):
        create_backbone("resnet18", tmp_path / "absent.pth")


def _brute_force_swin_block(block: SwinBlock, x: torch.Tensor) -> torch.Tensor:
    """Swin block by explicit per-token loops in original coordinates (no partition/roll code)."""
    _, h, w, c = x.shape
    window, shift, padded = block.window_geometry(h, w)
    heads, head_dim = block.attn.heads, c // block.attn.heads
    table, table_window = block.attn.relative_position_bias_table, block.attn.window
    y = block.norm1(x)[0]
    q, k, v = block.attn.qkv(y).reshape(h, w, 3, heads, head_dim).unbind(2)

    def rolled(i: int, j: int) -> tuple[int, int]:
        return (i - shift[0]) % padded[0], (j - shift[1]) % padded[1]

    def region(r: tuple[int, int]) -> tuple[int, ...]:
        labels = []
        for axis in range(2):
            label = 0
            if shift[axis] and r[axis] >= padded[axis] - window[axis]:
                label = 2 if r[axis] >= padded[axis] - shift[axis] else 1
            labels.append(label)
        return (r[0] // window[0], r[1] // window[1], *labels)

    out = torch.zeros(h, w, heads, head_dim)
    for i in range(h):
        for j in range(w):
            rp = rolled(i, j)
            keys = [(a, b) for a in range(h) for b in range(w) if region(rolled(a, b)) == region(rp)]
            logits = []
            for a, b in keys:
                rq = rolled(a, b)
                dy = rp[0] % window[0] - rq[0] % window[0] + table_window - 1
                dx = rp[1] % window[1] - rq[1] % window[1] + table_window - 1
                bias = table[dy * (2 * table_window - 1) + dx]
                logits.append((q[i, j] * k[a, b]).sum(-1) * block.attn.scale + bias)
            weights = torch.stack(logits).softmax(dim=0)
            out[i, j] = (weights[:, :, None] * torch.stack([v[a, b] for a, b in keys])).sum(0)
    x = x + block.attn.proj(out.reshape(h, w, c))[None]
    return x + block.mlp(block.norm2(x))


@pytest.mark.parametrize(("size", "shifted"), [((9, 10), True), ((9, 10), False), ((5, 12), True), ((7, 14), True)])
def test_swin_window_attention_with_padding_and_shift_matches_brute_force(size: tuple[int, int], shifted: bool) -> None:
    torch.manual_seed(1)
    block = SwinBlock(dim=8, heads=2, window=7, shifted=shifted).eval()
    with torch.no_grad():
        block.attn.relative_position_bias_table.normal_()
        x = torch.randn(1, *size, 8)
        torch.testing.assert_close(block(x), _brute_force_swin_block(block, x), rtol=1e-5, atol=1e-5)


def test_swin_mask_counts_for_a_shifted_padded_map() -> None:
    # 9×10 map, window 7, shift 3 → padded 14×14, 4 windows. In the rolled frame the real rows
    # are rolled rows 0–5 and 11–13 (original 3–8 and 0–2); likewise columns 0–6 and 11–13.
    mask = window_attention_mask((9, 10), (14, 14), (7, 7), (3, 3))
    assert mask.shape == (4, 49, 49)
    allowed_keys = (mask == 0).sum(-1)
    # window (0, 0): rows 0–5 × cols 0–6 real, one region → 42 real keys for every query.
    assert set(np.unique(allowed_keys[0])) == {42}
    # window (1, 1): rows 7–13 (regions: 7–10 padded, 11–13 real) × cols 7–13 (7–10 padded, 11–13 real):
    # queries see only the 3×3 real block of their own region → 9 keys, or 0 for padding-only regions.
    assert set(np.unique(allowed_keys[3])) == {0, 9}
