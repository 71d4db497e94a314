"""Trainable torch weights from a seg2reg ONNX model: fine-tuning starts from any exported model.

The exporter (``seg2reg.model.export``) folds every BatchNorm that follows a convolution into the
convolution: the graph keeps the convolution's weight under its torch name ``network.<conv>.weight``
(already scaled by γ/σ) and adds the folded shift as ``network.<conv>.weight_bias``. Restoring
reverses the naming, not the folding: each such convolution takes the folded weight, and its
BatchNorm becomes an identity carrying the shift (γ = 1, β = shift, running mean 0, running
variance 1 − ε, so that √(var + ε) = 1). In eval mode, and while training with the backbone's
BatchNorm statistics frozen (``finetune.freeze_batchnorm``, which ``seg2reg finetune`` always
sets), this network computes the graph's function; its γ and β still learn.

Which BatchNorm follows which convolution is read from one traced forward pass (a BatchNorm
whose input is a convolution's output), so any backbone the registry builds restores the same way.

The model config comes from the metadata's ``training.train_config.model`` (what the checkpoint
recorded), at the graph's input size.
"""

from __future__ import annotations

from pathlib import Path
from typing import Union

import numpy as np
import onnx
import torch
from onnx import numpy_helper
from torch import nn

from seg2reg.model.network import DensityNet, DensityNetConfig
from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.core.model_metadata import ModelMetadata

GRAPH_PREFIX = "network."
FOLDED_BIAS_SUFFIX = "_bias"


def _model_config(metadata: ModelMetadata, source: str) -> DensityNetConfig:
    recorded = metadata.training.get("train_config", {}).get("model") if isinstance(metadata.training, dict) else None
    if not isinstance(recorded, dict):
        raise InvalidModelError(f"{source}: its metadata records no model config (training.train_config.model)")
    try:
        return DensityNetConfig.from_dict(
            {**recorded, "input_height": metadata.input_height, "input_width": metadata.input_width}
        )
    except (TypeError, ValueError) as exc:
        raise InvalidModelError(f"{source}: its recorded model config is not buildable: {exc}") from exc


def conv_batchnorm_pairs(network: DensityNet) -> dict[str, str]:
    """{convolution module name: name of the BatchNorm that normalises its output}, from one forward pass."""
    names = {module: name for name, module in network.named_modules()}
    produced_by: dict[int, str] = {}
    pairs: dict[str, str] = {}

    def after_conv(module: nn.Module, inputs: tuple, output: torch.Tensor) -> None:
        produced_by[id(output)] = names[module]

    def before_batchnorm(module: nn.Module, inputs: tuple) -> None:
        conv = produced_by.get(id(inputs[0]))
        if conv is not None:
            pairs[conv] = names[module]

    hooks = []
    for module in network.modules():
        if isinstance(module, nn.Conv2d):
            hooks.append(module.register_forward_hook(after_conv))
        elif isinstance(module, nn.modules.batchnorm._BatchNorm):
            hooks.append(module.register_forward_pre_hook(before_batchnorm))
    size = network.config.input_height
    try:
        with torch.no_grad():
            network.eval()(torch.zeros(1, 3, size, 2 * size))
    finally:
        for hook in hooks:
            hook.remove()
    return pairs


def _identity_batchnorm(batchnorm: nn.modules.batchnorm._BatchNorm, shift: torch.Tensor) -> dict[str, torch.Tensor]:
    prefix_values = {
        "weight": torch.ones_like(batchnorm.weight),
        "bias": shift.to(batchnorm.bias.dtype),
        "running_mean": torch.zeros_like(batchnorm.running_mean),
        "running_var": torch.full_like(batchnorm.running_var, 1.0 - batchnorm.eps),
    }
    return prefix_values


def _restored_state(network: DensityNet, graph: dict[str, np.ndarray], source: str) -> dict[str, torch.Tensor]:
    modules = dict(network.named_modules())
    pairs = conv_batchnorm_pairs(network)
    state = network.state_dict()
    restored: dict[str, torch.Tensor] = {}
    used: set[str] = set()
    for conv_name, bn_name in pairs.items():
        weight, shift = f"{conv_name}.weight", f"{conv_name}.weight{FOLDED_BIAS_SUFFIX}"
        if weight not in graph or shift not in graph:
            raise InvalidModelError(f"{source}: the graph has no folded convolution {conv_name!r}")
        restored[weight] = torch.from_numpy(graph[weight].copy())
        values = _identity_batchnorm(modules[bn_name], torch.from_numpy(graph[shift].copy()))
        restored.update({f"{bn_name}.{key}": value for key, value in values.items()})
        used.update((weight, shift))
    for name in state:
        if name in restored or name.endswith("num_batches_tracked"):
            continue
        if name not in graph:
            raise InvalidModelError(f"{source}: the graph holds no weight {name!r}; was it exported by seg2reg?")
        restored[name] = torch.from_numpy(graph[name].copy())
        used.add(name)
    for name, value in restored.items():
        if tuple(value.shape) != tuple(state[name].shape):
            raise InvalidModelError(
                f"{source}: {name} has shape {tuple(value.shape)}, the network needs {tuple(state[name].shape)}"
            )
    return restored


def _load(path: Path) -> tuple[onnx.ModelProto, ModelMetadata]:
    try:
        proto = onnx.load(str(path))
    except Exception as exc:  # onnx raises DecodeError and OSError subclasses
        raise InvalidModelError(f"{path}: not a readable ONNX model: {exc}") from exc
    return proto, ModelMetadata.from_metadata_props({p.key: p.value for p in proto.metadata_props}, str(path))


def read_metadata(path: Union[str, Path]) -> ModelMetadata:
    """The ``ModelMetadata`` a seg2reg ONNX file declares (``InvalidModelError`` if none)."""
    return _load(Path(path))[1]


def restore_network(path: Union[str, Path]) -> tuple[DensityNet, ModelMetadata]:
    """The ``DensityNet`` (eval mode) whose function is the seg2reg ONNX model at ``path``, and its metadata.

    Raises:
        InvalidModelError: not a seg2reg model, no recorded model config, or weights that do not
            map onto the network (a quantised model, a graph from another exporter).
    """
    path = Path(path)
    proto, metadata = _load(path)
    network = DensityNet(_model_config(metadata, str(path)))
    graph = {
        init.name[len(GRAPH_PREFIX) :]: numpy_helper.to_array(init)
        for init in proto.graph.initializer
        if init.name.startswith(GRAPH_PREFIX)
    }
    network.load_state_dict(_restored_state(network, graph, str(path)), strict=False)
    return network.eval(), metadata
