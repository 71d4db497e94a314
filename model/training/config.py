"""The training configuration: typed frozen dataclasses read from YAML and saved beside every checkpoint.

A small example (``configs/tiny.yaml`` is a complete one)::

    model: {backbone: resnet18, input_height: 64, input_width: 128}
    data:
      train: {kind: painted, options: {n: 8, seed: 0}}
      val: {kind: painted, options: {n: 2, seed: 1000}}
    schedule: {epochs: 2, iterations_per_epoch: 4, batch_size: 2}
    rendering: {n_secondary: 4, secondary_rays: 64, n_samples: 256}

Every section and key is optional (defaults follow the paper: Adam 1e-4, SWA over the last
20 % of the epochs, loss weights 1.0 / 0.1 / 1.0, 32 secondary cameras, 1024 samples to
far = 16). An unknown key is an error naming it.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Union

import yaml

from seg2reg.model.backbones.weights import IMAGENET, PACKAGED_WEIGHTS
from seg2reg.model.losses import LossWeights, RenderingSettings
from seg2reg.model.network import DensityNetConfig
from seg2reg.service.core.errors import InvalidParameterError

PRECISIONS = ("fp32", "bf16")
"""Training precisions: float32, or the network forward under bfloat16 autocast."""


@dataclass(frozen=True)
class SourceConfig:
    """One data source: a registered kind (``seg2reg.data.registry``) and its options."""

    kind: str = "generator"
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DataConfig:
    """Training and (optional) validation sources."""

    train: SourceConfig = field(default_factory=SourceConfig)
    val: Optional[SourceConfig] = None


@dataclass(frozen=True)
class AugmentConfig:
    """Training augmentation, applied in this order; each is off when None.

    Attributes:
        layout_warp: keyword arguments of ``RandomLayoutWarpConfig`` (flip, rotation,
            PanoStretch, camera height, perturbation); ``{}`` uses its defaults.
        luminance_jitter: keyword arguments of ``photometric.LuminanceJitter`` (basic setup).
        randaugment: keyword arguments of ``photometric.RandAugment`` (advanced setup).
    """

    layout_warp: Optional[Mapping[str, Any]] = None
    luminance_jitter: Optional[Mapping[str, Any]] = None
    randaugment: Optional[Mapping[str, Any]] = None


@dataclass(frozen=True)
class OptimConfig:
    """Adam (paper §4.2) and its learning-rate schedule.

    Attributes:
        lr: the (peak) learning rate of the head.
        lr_schedule: ``constant`` (the paper), or ``cosine``: lr at step s of S in total is
            ``min_lr + (lr - min_lr) · (1 + cos(π s / S)) / 2``.
        min_lr: the final learning rate of the cosine schedule.
        backbone_lr_scale: the backbone's learning rate is the head's times this (fine-tuning
            pretrained features slower than a fresh head learns); 1 trains both alike.
        warmup_steps: the learning rate rises linearly from lr/warmup_steps to the schedule's
            value over the first ``warmup_steps`` steps (0: no warm-up).
    """

    lr: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 0.0
    lr_schedule: str = "constant"
    min_lr: float = 0.0
    backbone_lr_scale: float = 1.0
    warmup_steps: int = 0

    def learning_rate(self, step: int, total_steps: int) -> float:
        """The head's learning rate at optimizer step ``step`` (0-based) out of ``total_steps``."""
        warmup = min(1.0, (step + 1) / self.warmup_steps) if self.warmup_steps > 0 else 1.0
        if self.lr_schedule == "constant":
            return self.lr * warmup
        progress = min(step, total_steps) / max(total_steps, 1)
        return warmup * (self.min_lr + (self.lr - self.min_lr) * 0.5 * (1.0 + math.cos(math.pi * progress)))


@dataclass(frozen=True)
class FinetuneConfig:
    """How a pretrained backbone is fine-tuned (``seg2reg.model.training.finetune``).

    Attributes:
        freeze_batchnorm: the backbone's BatchNorm layers keep their running statistics
            (they normalise with the pretrained ones and are not updated by batches of 4
            synthetic rooms); their scale and shift still learn.
        frozen_stages: leading backbone stages that do not learn at all: 1 the stem, 2 the
            stem and the stride-4 stage, … up to 5 (the whole backbone); 0 none.
    """

    freeze_batchnorm: bool = False
    frozen_stages: int = 0


@dataclass(frozen=True)
class ScheduleConfig:
    """Epochs, batches and SWA.

    Attributes:
        epochs: training epochs.
        iterations_per_epoch: batches per epoch (per process); None: one pass over the data.
        batch_size: images per batch per process.
        swa_fraction: stochastic weight averaging over this final fraction of the epochs
            (0 disables); the BatchNorm statistics of the average are recomputed at the end.
        log_every: steps between two ``train`` lines of the JSONL log.
        keep_checkpoints: epoch checkpoints kept (older ones are deleted); ``last.pt`` stays.
    """

    epochs: int = 1000
    iterations_per_epoch: Optional[int] = None
    batch_size: int = 6
    swa_fraction: float = 0.2
    log_every: int = 10
    keep_checkpoints: int = 3


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``seg2reg train`` needs; ``to_dict`` is stored in every checkpoint.

    Attributes:
        device: ``auto`` (CUDA when available), ``cpu``, ``cuda`` or ``cuda:N``.
        workers: DataLoader worker processes (0: load in the training process).
        precision: ``fp32``, or ``bf16`` to run the network forward under bfloat16 autocast
            (weights, optimizer and the rendering losses stay float32; about 1.7× faster
            training steps on CPUs with AVX512-BF16 or AMX).
        backbone_weights: optional pretrained backbone weights: a file with the reference
            parameter names, or ``imagenet`` for the ImageNet weights that a package installs
            (EfficientNet-Lite0/1/2; ``seg2reg.model.backbones.weights.resolve_weights``), whose
            input normalisation ``model.mean``/``std`` must then be.
        init_checkpoint: optional seg2reg checkpoint whose network weights (its SWA average
            when present) start this run — a warm start: the optimizer, step and schedule
            start afresh. Its model config must equal ``model`` except for the input size
            (the network is fully convolutional: a run may start from one at another resolution).
    """

    model: DensityNetConfig = field(default_factory=DensityNetConfig)
    data: DataConfig = field(default_factory=DataConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    loss: LossWeights = field(default_factory=LossWeights)
    rendering: RenderingSettings = field(default_factory=RenderingSettings)
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)
    seed: int = 0
    device: str = "auto"
    workers: int = 0
    precision: str = "fp32"
    backbone_weights: Optional[str] = None
    init_checkpoint: Optional[str] = None

    def __post_init__(self) -> None:
        _validate(self)

    def to_dict(self) -> dict[str, Any]:
        """Plain types only (lists for tuples), YAML- and checkpoint-safe."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrainConfig":
        """Build from nested mappings; raises ``InvalidParameterError`` on unknown keys or bad values."""
        return _build(cls, data, "config")


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.safe_load``, but a key given twice in one mapping is an error (the last one won)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        keys = [self.construct_object(key, deep=deep) for key, _ in node.value]
        repeated = sorted({str(key) for key in keys if keys.count(key) > 1})
        if repeated:
            raise yaml.constructor.ConstructorError(
                None, None, f"key {', '.join(repeated)} given twice in one mapping", node.start_mark
            )
        return super().construct_mapping(node, deep=deep)


def load_config(path: Union[str, Path]) -> TrainConfig:
    """Read a YAML training config.

    Raises:
        InvalidParameterError: unreadable YAML, unknown keys or invalid values.
        OSError: the file cannot be read.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidParameterError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        raise InvalidParameterError(f"{path}: not valid YAML: {exc}") from exc
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise InvalidParameterError(f"{path}: a training config must be a mapping, got {type(data).__name__}")
    return TrainConfig.from_dict(data)


def save_config(config: TrainConfig, path: Union[str, Path]) -> Path:
    """Write ``config`` as YAML (readable by ``load_config``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
    return path


def _validate(config: TrainConfig) -> None:
    checks = {
        "optim.lr must be > 0": config.optim.lr > 0,
        "optim.lr_schedule must be constant or cosine": config.optim.lr_schedule in ("constant", "cosine"),
        "optim.min_lr must be in [0, optim.lr]": 0 <= config.optim.min_lr <= config.optim.lr,
        "optim.backbone_lr_scale must be ≥ 0": config.optim.backbone_lr_scale >= 0,
        "optim.warmup_steps must be ≥ 0": config.optim.warmup_steps >= 0,
        "optim.betas must be two numbers in [0, 1)": len(config.optim.betas) == 2
        and all(0 <= beta < 1 for beta in config.optim.betas),
        "optim.weight_decay must be ≥ 0": config.optim.weight_decay >= 0,
        "seed must be ≥ 0": config.seed >= 0,
        "finetune.frozen_stages must be in 0–5": 0 <= config.finetune.frozen_stages <= 5,
        "backbone_weights and init_checkpoint exclude each other": config.backbone_weights is None
        or config.init_checkpoint is None,
        "schedule.epochs must be ≥ 1": config.schedule.epochs >= 1,
        "schedule.batch_size must be ≥ 1": config.schedule.batch_size >= 1,
        "schedule.iterations_per_epoch must be ≥ 1": config.schedule.iterations_per_epoch is None
        or config.schedule.iterations_per_epoch >= 1,
        "schedule.swa_fraction must be in [0, 1)": 0 <= config.schedule.swa_fraction < 1,
        "schedule.log_every must be ≥ 1": config.schedule.log_every >= 1,
        "schedule.keep_checkpoints must be ≥ 1": config.schedule.keep_checkpoints >= 1,
        "rendering.n_secondary must be ≥ 0": config.rendering.n_secondary >= 0,
        "rendering.secondary_rays must be ≥ 1": config.rendering.secondary_rays is None
        or config.rendering.secondary_rays >= 1,
        "rendering.n_samples must be ≥ 2": config.rendering.n_samples >= 2,
        "rendering.far must be > 0": config.rendering.far > 0,
        "rendering.ray_groups must be ≥ 1": config.rendering.ray_groups >= 1,
        "loss weights must be ≥ 0": min(dataclasses.astuple(config.loss)) >= 0,
        "workers must be ≥ 0": config.workers >= 0,
        "precision must be fp32 or bf16": config.precision in PRECISIONS,
        "device must be auto, cpu, cuda or cuda:N": config.device in ("auto", "cpu", "cuda")
        or config.device.startswith("cuda:"),
    }
    failed = [f"{name} must be finite" for name in _non_finite(config)]
    failed += [message for message, ok in checks.items() if not ok] + _normalisation_mismatch(config)
    if failed:
        raise InvalidParameterError("invalid training config: " + "; ".join(failed))


def _non_finite(value: Any, where: str = "") -> list[str]:
    """The dotted names of the config's numbers that are inf or NaN (each comparison above lets one
    through: inf > 0, and NaN fails every test the other way round)."""
    if dataclasses.is_dataclass(value):
        prefix = f"{where}." if where else ""
        fields = dataclasses.fields(value)
        return [name for f in fields for name in _non_finite(getattr(value, f.name), prefix + f.name)]
    if isinstance(value, (list, tuple)):
        return sorted({name for item in value for name in _non_finite(item, where)})
    if isinstance(value, float) and not math.isfinite(value):
        return [where]
    return []


def _normalisation_mismatch(config: TrainConfig) -> list[str]:
    """Packaged weights fed another normalisation than their own would start from distorted features."""
    packaged = PACKAGED_WEIGHTS.get(config.model.backbone)
    if config.backbone_weights != IMAGENET or packaged is None:
        return []
    wanted = (*packaged.mean, *packaged.std)
    if all(math.isclose(a, b, abs_tol=1e-6) for a, b in zip((*config.model.mean, *config.model.std), wanted)):
        return []
    return [
        f"the imagenet weights of {config.model.backbone} expect model.mean {list(packaged.mean)} "
        f"and model.std {list(packaged.std)}, got {list(config.model.mean)} and {list(config.model.std)}"
    ]


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _build(cls: type, data: Any, where: str) -> Any:
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise InvalidParameterError(f"{where} must be a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InvalidParameterError(
            f"{where}: unknown keys {', '.join(map(str, unknown))}; valid: {', '.join(sorted(known))}"
        )
    values = {name: _convert(hints[name], value, f"{where}.{name}") for name, value in data.items()}
    try:
        return cls(**values)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{where}: {exc}") from exc


def _convert(hint: Any, value: Any, where: str) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise InvalidParameterError(f"{where} must be a list, got {value!r}")
        return tuple(_convert(args[0], v, where) for v in value)
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if hint in (int, float, str, bool) and not isinstance(value, hint) or (hint is int and isinstance(value, bool)):
        raise InvalidParameterError(f"{where} must be {hint.__name__}, got {value!r}")
    if origin is not None and issubclass(origin, Mapping) and not isinstance(value, Mapping):
        raise InvalidParameterError(f"{where} must be a mapping, got {value!r}")
    return value
