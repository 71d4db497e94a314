"""Seg2Reg head: parameter count (paper: 0.015–0.020 M), eq. 9 by hand, stride option, network shapes."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")
import torch.nn.functional as F  # noqa: E402

from seg2reg.model.backbones.features import FeatureInfo  # noqa: E402
from seg2reg.model.head import Seg2RegHead, count_parameters  # noqa: E402
from seg2reg.model.network import DensityNetConfig, build_network  # noqa: E402

pytestmark = pytest.mark.torch

HRNET18 = FeatureInfo.from_channels((18, 36, 72, 144), ("a", "b", "c", "d"))
RESNET34 = FeatureInfo.from_channels((64, 128, 256, 512), ("a", "b", "c", "d"))


def test_parameter_count_matches_the_paper_for_hrnet18() -> None:
    # Σ (C_i·D + D) + (D + 1) = (270·64 + 4·64) + 65
    head = Seg2RegHead(HRNET18, dim=64)
    assert count_parameters(head) == 17_601
    assert 15_000 <= count_parameters(head) <= 20_000
    assert count_parameters(Seg2RegHead(RESNET34, dim=64)) == 960 * 64 + 4 * 64 + 65


def _features(batch: int = 2, height: int = 32, width: int = 64) -> list:
    torch.manual_seed(3)
    return [torch.randn(batch, c, height // s, width // s) for c, s in zip(HRNET18.channels(), HRNET18.strides())]


def _eq9_by_hand(head: Seg2RegHead, features: list, size: tuple[int, int]) -> torch.Tensor:
    """Eq. 9 with einsum for the per-pixel linear maps; the sum and GELU at H/s × W/s."""
    inner = (size[0] // head.out_stride, size[1] // head.out_stride)
    total = 0
    for projection, feature in zip(head.projections, features):
        weight = projection.weight[:, :, 0, 0]
        linear = torch.einsum("dc,bchw->bdhw", weight, feature) + projection.bias[None, :, None, None]
        total = total + F.interpolate(linear, size=inner, mode="bilinear", align_corners=False)
    activated = 0.5 * total * (1 + torch.erf(total / 2**0.5))
    logits = torch.einsum("d,bdhw->bhw", head.classifier.weight[0, :, 0, 0], activated)[:, None]
    logits = logits + head.classifier.bias
    return F.interpolate(logits, size=size, mode="bilinear", align_corners=False)


@pytest.mark.parametrize("out_stride", [1, 2, 4])
def test_head_computes_eq9_at_the_chosen_stride(out_stride: int) -> None:
    head = Seg2RegHead(HRNET18, dim=16, out_stride=out_stride)
    features = _features()
    with torch.no_grad():
        logits = head(features, (32, 64))
        expected = _eq9_by_hand(head, features, (32, 64))
    assert logits.shape == (2, 1, 32, 64)
    torch.testing.assert_close(logits, expected, rtol=1e-5, atol=1e-5)


def test_invalid_head_options_are_rejected() -> None:
    with pytest.raises(ValueError, match="out_stride"):
        Seg2RegHead(HRNET18, out_stride=8)
    with pytest.raises(ValueError, match="dim"):
        Seg2RegHead(HRNET18, dim=0)
    assert Seg2RegHead(HRNET18, dim=32, out_stride=2).describe() == "seg2reg_mlp_d32_s2"


def test_network_maps_normalised_images_to_full_resolution_logits() -> None:
    config = DensityNetConfig(backbone="hrnet_w18", head_dim=64, head_stride=2, input_height=64, input_width=128)
    network = build_network(config).eval()
    with torch.no_grad():
        logits = network(torch.randn(1, 3, 64, 128))
        larger = network(torch.randn(1, 3, 96, 192))
    assert logits.shape == (1, 1, 64, 128) and larger.shape == (1, 1, 96, 192)
    with pytest.raises(ValueError, match="multiple of 32"):
        network(torch.randn(1, 3, 48, 96))
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        network(torch.randn(3, 64, 128))
    assert count_parameters(network.head) == 17_601
    image = torch.tensor([[[[255, 0, 124]]]], dtype=torch.uint8)
    normalised = network.normalize(image)[0, :, 0, 0]
    expected = [(1.0 - 0.485) / 0.229, (0.0 - 0.456) / 0.224, (124 / 255 - 0.406) / 0.225]
    torch.testing.assert_close(normalised, torch.tensor(expected), rtol=1e-6, atol=1e-6)
