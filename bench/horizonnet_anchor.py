"""HorizonNet's published architecture as a timing anchor for ``bench_predict.py`` (issue 24).

HorizonNet (Sun et al., CVPR 2019) at its published size, written here in plain torch with
random weights (the timing does not depend on them; torchvision is not needed):

- **encoder**: ResNet-50 (bottleneck blocks 3-4-6-3, widths 64-128-256-512 × 4), its four
  stage outputs at strides 4, 8, 16, 32 (256, 512, 1024, 2048 channels);
- **feature-height compression**: per level, four 3×3 convolutions of row stride 2 (BN + ReLU,
  channels c → c/2 → c/2 → c/4 → c/8), so the height shrinks 16×, then the (c/8 · h) values of
  each column are flattened and resized along the width to W/4 columns; the four levels
  concatenated give a 1024-channel sequence of W/4 = 256 columns at 512×1024 input;
- **sequence model**: a 2-layer bidirectional LSTM, hidden 512, over the columns;
- **output**: a linear layer to 3 × 4 values per column (ceiling boundary, floor boundary,
  corner), i.e. 3 values per image column after the ×4 unfolding.

Convolutions pad the left and right edges circularly, as HorizonNet does on panoramas. The
model is exported once to ONNX (opset 17) in a cache folder and timed in onnxruntime.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

CACHE = Path(tempfile.gettempdir()) / "seg2reg-bench-horizonnet"
"""Where the exported ONNX model is kept between runs."""


def build(height: int = 512, width: int = 1024):  # noqa: ANN201 (torch is imported lazily)
    """The HorizonNet network (torch ``nn.Module``, eval mode, random weights)."""
    import torch
    from torch import nn
    from torch.nn import functional

    class Bottleneck(nn.Module):
        def __init__(self, inplanes: int, planes: int, stride: int) -> None:
            super().__init__()
            out = planes * 4
            self.body = nn.Sequential(
                nn.Conv2d(inplanes, planes, 1, bias=False),
                nn.BatchNorm2d(planes),
                nn.ReLU(inplace=True),
                nn.Conv2d(planes, planes, 3, stride, 1, bias=False),
                nn.BatchNorm2d(planes),
                nn.ReLU(inplace=True),
                nn.Conv2d(planes, out, 1, bias=False),
                nn.BatchNorm2d(out),
            )
            self.shortcut = (
                nn.Sequential(nn.Conv2d(inplanes, out, 1, stride, bias=False), nn.BatchNorm2d(out))
                if stride != 1 or inplanes != out
                else nn.Identity()
            )

        def forward(self, x):  # noqa: ANN001, ANN202
            return functional.relu(self.body(x) + self.shortcut(x))

    def stage(inplanes: int, planes: int, blocks: int, stride: int) -> nn.Sequential:
        layers = [Bottleneck(inplanes, planes, stride)]
        layers += [Bottleneck(planes * 4, planes, 1) for _ in range(blocks - 1)]
        return nn.Sequential(*layers)

    class CompressHeight(nn.Module):
        """3×3 conv of stride (2, 1), circular in width, + BN + ReLU."""

        def __init__(self, cin: int, cout: int) -> None:
            super().__init__()
            self.conv = nn.Conv2d(cin, cout, 3, (2, 1), (1, 0))
            self.bn = nn.BatchNorm2d(cout)

        def forward(self, x):  # noqa: ANN001, ANN202
            x = torch.cat([x[..., -1:], x, x[..., :1]], dim=3)
            return functional.relu(self.bn(self.conv(x)))

    class HorizonNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1))
            self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1))
            self.stem = nn.Sequential(
                nn.Conv2d(3, 64, 7, 2, 3, bias=False), nn.BatchNorm2d(64), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1)
            )
            self.stages = nn.ModuleList(
                [stage(64, 64, 3, 1), stage(256, 128, 4, 2), stage(512, 256, 6, 2), stage(1024, 512, 3, 2)]
            )
            self.compress = nn.ModuleList(
                nn.Sequential(
                    CompressHeight(c, c // 2),
                    CompressHeight(c // 2, c // 2),
                    CompressHeight(c // 2, c // 4),
                    CompressHeight(c // 4, c // 8),
                )
                for c in (256, 512, 1024, 2048)
            )
            self.columns = width // 4
            self.rnn = nn.LSTM(1024, 512, num_layers=2, bidirectional=True, dropout=0.5)
            self.head = nn.Linear(1024, 3 * 4)

        def forward(self, x):  # noqa: ANN001, ANN202
            x = (x - self.mean) / self.std
            x = self.stem(x)
            sequences = []
            for encode, compress in zip(self.stages, self.compress):
                x = encode(x)
                feature = compress(x)
                batch, channels, rows, cols = feature.shape
                feature = feature.reshape(batch, channels * rows, 1, cols)
                feature = functional.interpolate(feature, size=(1, self.columns), mode="bilinear", align_corners=False)
                sequences.append(feature[:, :, 0])
            sequence = torch.cat(sequences, dim=1).permute(2, 0, 1)  # (columns, batch, 1024)
            out, _ = self.rnn(sequence)
            out = self.head(out)  # (columns, batch, 12)
            out = out.view(self.columns, -1, 3, 4).permute(1, 2, 0, 3).reshape(-1, 3, self.columns * 4)
            return out

    torch.manual_seed(0)
    return HorizonNet().eval()


def export(height: int = 512, width: int = 1024) -> Path:
    """The ONNX file of ``build(height, width)``, exported once into ``CACHE`` (needs torch then).

    Raises:
        ImportError: torch is absent and nothing is cached yet.
    """
    path = CACHE / f"horizonnet_resnet50_{height}x{width}.onnx"
    if path.exists():
        return path
    import torch

    CACHE.mkdir(parents=True, exist_ok=True)
    model = build(height, width)
    scratch = path.with_suffix(".partial.onnx")
    with torch.no_grad():
        torch.onnx.export(
            model,
            (torch.rand(1, 3, height, width),),
            str(scratch),
            input_names=["image"],
            output_names=["boundaries"],
            opset_version=17,
            dynamo=False,
        )
    scratch.replace(path)
    return path


def time_onnx(path: Path, threads: int, runs: int, height: int = 512, width: int = 1024) -> list[float]:
    """Wall ms of ``runs`` onnxruntime runs (after one warm-up) with ``threads`` intra-op threads."""
    import onnxruntime

    settings = onnxruntime.SessionOptions()
    settings.intra_op_num_threads = threads
    settings.inter_op_num_threads = 1
    session = onnxruntime.InferenceSession(str(path), settings, providers=["CPUExecutionProvider"])
    image = np.random.default_rng(0).random((1, 3, height, width), dtype=np.float32)
    session.run(None, {"image": image})
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        session.run(None, {"image": image})
        times.append((time.perf_counter() - start) * 1e3)
    return times
