"""Torch weights restored from a seg2reg ONNX model reproduce its logits (the start of ``seg2reg finetune``)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from seg2reg.model.export import UInt8DensityModel
from seg2reg.model.network import DensityNet
from seg2reg.model.onnx_file import ort_logit_function
from seg2reg.model.onnx_restore import conv_batchnorm_pairs, restore_network
from seg2reg.model.parity import synthetic_inputs
from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH
from tests.bundled import EXAMPLE_IMAGE


@pytest.fixture(scope="module")
def restored() -> DensityNet:
    return restore_network(BUNDLED_MODEL_PATH)[0]


def test_restored_network_reproduces_the_bundled_logits(restored: DensityNet) -> None:
    import cv2

    height = restored.config.input_height
    photo = cv2.resize(cv2.imread(str(EXAMPLE_IMAGE))[..., ::-1], (2 * height, height), interpolation=cv2.INTER_AREA)
    images = {"example": np.ascontiguousarray(photo), **synthetic_inputs(height, 2 * height)}
    onnx_logits = ort_logit_function(BUNDLED_MODEL_PATH)
    wrapper = UInt8DensityModel(restored).eval()
    for name, image in images.items():
        with torch.no_grad():
            torch_logits = wrapper(torch.from_numpy(image)[None]).numpy()[0, 0]
        assert np.abs(torch_logits - onnx_logits(image)).max() <= 1e-4, name


def test_every_folded_batchnorm_is_an_identity_carrying_the_shift(restored: DensityNet) -> None:
    pairs = conv_batchnorm_pairs(restored)
    modules = dict(restored.named_modules())
    batchnorms = [m for m in restored.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    assert len(pairs) == len(batchnorms) > 40  # EfficientNet-Lite2: every BatchNorm follows a convolution
    for bn_name in pairs.values():
        bn = modules[bn_name]
        scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
        torch.testing.assert_close(scale, torch.ones_like(scale), atol=1e-6, rtol=0)
        assert torch.count_nonzero(bn.running_mean) == 0


def test_a_model_without_seg2reg_weights_is_refused(tmp_path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(InvalidModelError, match="not a readable ONNX model"):
        restore_network(bad)
