"""The seg2reg training checkpoint: one ``torch.save``d dict of plain types and tensors.

Format ``"seg2reg-checkpoint-1"`` (written by ``save_checkpoint``, read by
``load_checkpoint`` with ``torch.load(weights_only=True)``)::

    {
        "format": "seg2reg-checkpoint-1",
        "model_config": DensityNetConfig.to_dict(),    # str/int/float/list only
        "state_dict": {name: Tensor},                  # DensityNet.state_dict()
        "swa_state_dict": {name: Tensor} | None,       # averaged weights, same keys
        "train_config": dict,                          # plain types (the training YAML)
        "epoch": int, "step": int,
        "metrics": dict,                               # e.g. {"val_iou_2d": 0.83}
        "optimizer_state": dict | None,                # optimizer.state_dict()
        "extra": dict,                                 # scheduler, RNG states, …
    }

``swa_state_dict`` may also be the ``state_dict`` of a ``torch.optim.swa_utils.AveragedModel``
wrapping the net (``module.`` prefix, ``n_averaged`` counter): ``build_model`` strips both.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import torch

from seg2reg.model.network import DensityNet, DensityNetConfig
from seg2reg.service.core.errors import InvalidModelError
from seg2reg.service.core.files import atomic_path

CHECKPOINT_FORMAT = "seg2reg-checkpoint-1"
_REQUIRED_KEYS = ("format", "model_config", "state_dict", "train_config", "epoch", "step", "metrics")


class InvalidCheckpointError(InvalidModelError, code="invalid_checkpoint"):
    """A checkpoint file is missing, unreadable, not weights-only, or not seg2reg's format."""


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint (see the module docstring for the meaning of each field)."""

    model_config: DensityNetConfig
    state_dict: Mapping[str, torch.Tensor]
    train_config: Mapping[str, Any]
    epoch: int
    step: int
    metrics: Mapping[str, Any]
    optimizer_state: Optional[Mapping[str, Any]] = None
    swa_state_dict: Optional[Mapping[str, torch.Tensor]] = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""

    def model_state_dict(self, prefer_swa: bool = True) -> dict[str, torch.Tensor]:
        """The weights ``build_model`` loads: the SWA average when present and preferred."""
        if prefer_swa and self.swa_state_dict is not None:
            return unwrap_averaged_state_dict(self.swa_state_dict)
        return dict(self.state_dict)

    def build_model(self, prefer_swa: bool = True) -> DensityNet:
        """A ``DensityNet`` in eval mode with this checkpoint's weights.

        Raises:
            InvalidCheckpointError: the weights do not fit the recorded ``model_config``.
        """
        model = DensityNet(self.model_config)
        try:
            model.load_state_dict(self.model_state_dict(prefer_swa), strict=True)
        except RuntimeError as exc:
            raise InvalidCheckpointError(f"{self.source}: weights do not match its model_config: {exc}") from exc
        return model.eval()


def unwrap_averaged_state_dict(state_dict: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """An ``AveragedModel`` state_dict → the wrapped module's (drop ``n_averaged``, ``module.``)."""
    if not any(k.startswith("module.") for k in state_dict):
        return dict(state_dict)
    return {k.removeprefix("module."): v for k, v in state_dict.items() if k != "n_averaged"}


def save_checkpoint(
    path: str | Path,
    *,
    model_config: DensityNetConfig,
    state_dict: Mapping[str, torch.Tensor],
    train_config: Mapping[str, Any],
    epoch: int,
    step: int,
    metrics: Mapping[str, Any],
    optimizer_state: Optional[Mapping[str, Any]] = None,
    swa_state_dict: Optional[Mapping[str, torch.Tensor]] = None,
    extra: Optional[Mapping[str, Any]] = None,
) -> Path:
    """Write a checkpoint atomically (temporary file in the same folder, then rename).

    All values must be plain Python types, tensors, or containers of them, so that
    ``torch.load(weights_only=True)`` can read them back.

    Returns:
        The path written.
    """
    path = Path(path)
    payload = {
        "format": CHECKPOINT_FORMAT,
        "model_config": model_config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in state_dict.items()},
        "swa_state_dict": None if swa_state_dict is None else {k: v.detach().cpu() for k, v in swa_state_dict.items()},
        "train_config": dict(train_config),
        "epoch": int(epoch),
        "step": int(step),
        "metrics": dict(metrics),
        "optimizer_state": None if optimizer_state is None else dict(optimizer_state),
        "extra": dict(extra or {}),
    }
    with atomic_path(path) as temporary, open(temporary, "wb") as stream:
        torch.save(payload, stream)
        stream.flush()
        os.fsync(stream.fileno())
    return path


def _read_payload(path: Path) -> Mapping[str, Any]:
    if path.is_dir():
        raise InvalidCheckpointError(f"{path}: a folder, not a checkpoint file (a run folder holds last.pt)")
    if not path.is_file():
        raise InvalidCheckpointError(f"{path}: checkpoint not found")
    if not zipfile.is_zipfile(path):
        raise InvalidCheckpointError(
            f"{path}: not a torch checkpoint (torch.save writes a zip archive; this is not one, or one cut short)"
        )
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # UnpicklingError for pickled objects, RuntimeError/EOFError for damage
        reason = (str(exc).strip().splitlines() or [""])[0]  # torch's advice about weights_only runs on for lines
        raise InvalidCheckpointError(
            f"{path}: not a readable weights-only seg2reg checkpoint ({type(exc).__name__}: {reason})"
        ) from exc
    if not isinstance(payload, Mapping):
        raise InvalidCheckpointError(f"{path}: not a seg2reg checkpoint (top level is {type(payload).__name__})")
    if payload.get("format") != CHECKPOINT_FORMAT:
        raise InvalidCheckpointError(
            f"{path}: unsupported checkpoint format {payload.get('format')!r}, expected {CHECKPOINT_FORMAT!r}"
        )
    missing = [k for k in _REQUIRED_KEYS if k not in payload]
    if missing:
        raise InvalidCheckpointError(f"{path}: checkpoint lacks keys: {', '.join(missing)}")
    wrong = [key for key, fits in _FIELD_CHECKS.items() if key in payload and not fits(payload[key])]
    if wrong:
        raise InvalidCheckpointError(f"{path}: checkpoint fields of the wrong kind: {', '.join(wrong)}")
    return payload


def _tensors(value: Any) -> bool:
    return isinstance(value, Mapping) and all(isinstance(v, torch.Tensor) for v in value.values())


_FIELD_CHECKS: dict[str, Callable[[Any], bool]] = {
    "state_dict": _tensors,
    "swa_state_dict": lambda value: value is None or _tensors(value),
    "train_config": lambda value: isinstance(value, Mapping),
    "metrics": lambda value: isinstance(value, Mapping),
    "epoch": lambda value: isinstance(value, int) and not isinstance(value, bool),
    "step": lambda value: isinstance(value, int) and not isinstance(value, bool),
}
"""What each field must be, so that a hand-edited checkpoint fails here, not inside the model build."""


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read and validate a checkpoint written by ``save_checkpoint``.

    Raises:
        InvalidCheckpointError: missing file, pickled (non weights-only) content, wrong
            ``format``, missing keys, or an invalid ``model_config``.
    """
    path = Path(path)
    payload = _read_payload(path)
    try:
        model_config = DensityNetConfig.from_dict(payload["model_config"])
    except (TypeError, ValueError) as exc:
        raise InvalidCheckpointError(f"{path}: invalid model_config: {exc}") from exc
    return Checkpoint(
        model_config=model_config,
        state_dict=payload["state_dict"],
        train_config=payload["train_config"],
        epoch=int(payload["epoch"]),
        step=int(payload["step"]),
        metrics=payload["metrics"],
        optimizer_state=payload.get("optimizer_state"),
        swa_state_dict=payload.get("swa_state_dict"),
        extra=payload.get("extra") or {},
        source=str(path),
    )
