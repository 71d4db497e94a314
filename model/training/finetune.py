"""Fine-tuning a pretrained backbone: parameter groups, frozen stages, frozen BatchNorm statistics.

A pretrained backbone and a freshly initialised head want different treatment (the
``optim`` and ``finetune`` sections of the training config):

* two Adam parameter groups, ``backbone`` at ``lr · backbone_lr_scale`` and ``head`` at ``lr``,
  both following the warm-up and schedule of ``OptimConfig.learning_rate``;
* ``frozen_stages``: the backbone's leading stages (``backbone.stages()``: the stem, then the
  modules of pyramid levels 1–4) take no gradient and keep their BatchNorm statistics;
* ``freeze_batchnorm``: every backbone BatchNorm normalises with its running statistics
  during training too, and does not update them. With 4 images per batch, batch statistics
  are noisy, and synthetic rooms would pull the ImageNet statistics away from those of photos.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import nn

from seg2reg.model.training.config import FinetuneConfig, OptimConfig
from seg2reg.service.core.errors import InvalidParameterError

BACKBONE_GROUP = "backbone"
HEAD_GROUP = "head"


def _stage_modules(backbone: nn.Module, count: int) -> list[nn.Module]:
    stages = getattr(backbone, "stages", None)
    if stages is None:
        raise InvalidParameterError(
            f"finetune.frozen_stages needs a backbone that lists its stages (ResNets, EfficientNet-Lite); "
            f"{type(backbone).__name__} does not"
        )
    return [module for stage in stages()[:count] for module in stage]


def freeze_stages(backbone: nn.Module, count: int) -> None:
    """Stop gradients into the first ``count`` stages of ``backbone`` (in place)."""
    for module in _stage_modules(backbone, count) if count else []:
        module.requires_grad_(False)


def frozen_batchnorms(backbone: nn.Module, config: FinetuneConfig) -> list[nn.modules.batchnorm._BatchNorm]:
    """The backbone BatchNorm layers that keep their running statistics under ``config``."""
    if config.freeze_batchnorm:
        scope: list[nn.Module] = [backbone]
    else:
        scope = _stage_modules(backbone, config.frozen_stages) if config.frozen_stages else []
    return [m for module in scope for m in module.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm)]


def set_training_mode(network: nn.Module, backbone: nn.Module, config: FinetuneConfig) -> None:
    """``network.train()``, then the frozen BatchNorm layers of ``backbone`` back in eval mode."""
    network.train()
    for batchnorm in frozen_batchnorms(backbone, config):
        batchnorm.eval()


def parameter_groups(model: nn.Module, optim: OptimConfig) -> list[dict]:
    """Adam groups ``backbone`` and ``head`` of ``model`` (a ``DensityNet``), trainable parameters only.

    Each group carries ``lr_scale`` (its learning rate over the head's) and ``name``.
    """
    backbone_ids = {id(p) for p in model.backbone.parameters()}
    groups = {BACKBONE_GROUP: [], HEAD_GROUP: []}
    for parameter in model.parameters():
        if parameter.requires_grad:
            groups[BACKBONE_GROUP if id(parameter) in backbone_ids else HEAD_GROUP].append(parameter)
    scales = {BACKBONE_GROUP: optim.backbone_lr_scale, HEAD_GROUP: 1.0}
    return [
        {"params": params, "name": name, "lr_scale": scales[name], "lr": optim.lr * scales[name]}
        for name, params in groups.items()
        if params
    ]


def set_learning_rates(optimizer: torch.optim.Optimizer, head_lr: float) -> dict[str, float]:
    """Set every group's learning rate to ``head_lr · lr_scale``; return {group name: lr}."""
    rates = {}
    for group in optimizer.param_groups:
        group["lr"] = head_lr * group.get("lr_scale", 1.0)
        rates[group.get("name", HEAD_GROUP)] = group["lr"]
    return rates


def update_swa_batchnorm(
    swa_model: nn.Module, images: Iterable[torch.Tensor], device: torch.device, config: FinetuneConfig
) -> bool:
    """Recompute the BatchNorm statistics of ``swa_model`` (a ``DensityNet``) on ``images``,
    leaving the frozen ones (``frozen_batchnorms``) as they are.

    The frozen layers stay in eval mode while the batches pass, so the layers after them see
    the features they see at inference (normalised with the frozen statistics); torch's
    ``update_bn`` would put the whole model in training mode, and a head's BatchNorm after a
    frozen backbone would then learn statistics of features that inference never produces.
    Each recomputed layer ends with the plain average of its batch statistics (momentum None).

    Returns:
        Whether any statistics were recomputed (False when every BatchNorm is frozen, and
        ``images`` was not read).
    """
    frozen_ids = {id(m) for m in frozen_batchnorms(swa_model.backbone, config)}
    updated = [
        m for m in swa_model.modules() if isinstance(m, nn.modules.batchnorm._BatchNorm) and id(m) not in frozen_ids
    ]
    if not updated:
        return False
    momenta = [m.momentum for m in updated]
    was_training = swa_model.training
    set_training_mode(swa_model, swa_model.backbone, config)
    for module in updated:
        module.reset_running_stats()
        module.momentum = None
        module.train()
    with torch.no_grad():
        for batch in images:
            swa_model(batch.to(device))
    for module, momentum in zip(updated, momenta):
        module.momentum = momentum
    swa_model.train(was_training)
    return True
