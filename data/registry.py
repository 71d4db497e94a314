"""The one registry of datasets: ``kind`` name → factory of a ``LayoutSample`` sequence.

Training configs name a kind and its options (``data.train: {kind: generator, options: {n: 1000}}``)
and ``seg2reg evaluate --dataset KIND --root PATH`` names one too; both go through
``build_dataset``. A factory takes the options mapping and the image height H the samples
should have (``None``: as stored; rendered kinds then use ``DEFAULT_RENDER_HEIGHT``) and returns
a map-style sequence of ``LayoutSample`` with H × 2H images. Built-in kinds:

``generator``
    rooms rendered on the fly by the synthetic generator (``SyntheticRoomDataset``): options
    ``n`` (default 1000), ``seed`` (the first room's seed, default 0) and ``synth``
    (``SynthConfig`` fields).
``painted``
    ``PaintedRooms``, flat-coloured box rooms for smoke tests: options ``n`` (16), ``seed`` (0).
``synthetic``
    a folder written by ``seg2reg synth``: option ``root``.
``zind``, ``horizonnet``, ``mp3d-json``
    dataset folders through ``zind.load_zind``, ``horizonnet.load_horizonnet_dir`` and
    ``panoannotator.load_panoannotator``: option ``root`` plus that loader's keyword arguments
    (e.g. ``layout`` and ``primary_only`` for ZInD).

Other loaders add themselves with ``register_dataset``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

from seg2reg.data.painted import PaintedRooms
from seg2reg.data.sample import LayoutSample
from seg2reg.service.errors import InvalidParameterError

DatasetFactory = Callable[[Mapping[str, Any], Optional[int]], Sequence[LayoutSample]]
DEFAULT_RENDER_HEIGHT = 512
"""Image height of rendered kinds (``generator``, ``painted``) when none is asked for."""


def _options(options: Mapping[str, Any], kind: str, allowed: Mapping[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise InvalidParameterError(f"dataset {kind!r}: unknown options {unknown}; valid: {sorted(allowed)}")
    return {**allowed, **options}


def _painted(options: Mapping[str, Any], image_height: Optional[int]) -> Sequence[LayoutSample]:
    chosen = _options(options, "painted", {"n": 16, "seed": 0})
    return PaintedRooms(int(chosen["n"]), int(chosen["seed"]), image_height or DEFAULT_RENDER_HEIGHT)


def _generator(options: Mapping[str, Any], image_height: Optional[int]) -> Sequence[LayoutSample]:
    from seg2reg.data.synth import SynthConfig, SyntheticRoomDataset

    chosen = _options(options, "generator", {"n": 1000, "seed": 0, "synth": {}})
    config = SynthConfig.from_dict(chosen["synth"])
    height = image_height or DEFAULT_RENDER_HEIGHT
    return SyntheticRoomDataset(int(chosen["n"]), height, 2 * height, int(chosen["seed"]), config)


def _stored_synthetic(options: Mapping[str, Any], image_height: Optional[int]) -> Sequence[LayoutSample]:
    chosen = _options(options, "synthetic", {"root": None})
    if chosen["root"] is None:
        raise InvalidParameterError("dataset 'synthetic' needs the option 'root'")
    from seg2reg.data.synth import load_synthetic_dir

    return load_synthetic_dir(chosen["root"], image_height)


def _directory_loader(kind: str, module: str, function: str) -> DatasetFactory:
    """A factory calling ``module.function(root, image_height=H, **other options)``."""

    def factory(options: Mapping[str, Any], image_height: Optional[int]) -> Sequence[LayoutSample]:
        if "root" not in options:
            raise InvalidParameterError(f"dataset {kind!r} needs the option 'root'")
        chosen = dict(options)
        root = Path(chosen.pop("root"))
        loader = getattr(importlib.import_module(module), function)
        try:
            return loader(root, image_height=image_height, **chosen)
        except TypeError as exc:
            raise InvalidParameterError(f"dataset {kind!r}: {exc}") from exc

    return factory


_DATASETS: dict[str, DatasetFactory] = {
    "generator": _generator,
    "painted": _painted,
    "synthetic": _stored_synthetic,
    "zind": _directory_loader("zind", "seg2reg.data.zind", "load_zind"),
    "horizonnet": _directory_loader("horizonnet", "seg2reg.data.horizonnet", "load_horizonnet_dir"),
    "mp3d-json": _directory_loader("mp3d-json", "seg2reg.data.panoannotator", "load_panoannotator"),
}


def register_dataset(kind: str, factory: DatasetFactory) -> None:
    """Make ``kind`` usable in training configs and ``seg2reg evaluate``; re-registering replaces it."""
    _DATASETS[kind] = factory


def list_datasets() -> list[str]:
    """The registered kinds, sorted."""
    return sorted(_DATASETS)


def build_dataset(kind: str, options: Mapping[str, Any], image_height: Optional[int] = None) -> Sequence[LayoutSample]:
    """The samples of dataset ``kind`` with ``options``, images H × 2H for ``image_height`` H.

    Raises:
        InvalidParameterError: unknown kind (the message lists the valid ones), bad options,
            or no samples.
    """
    factory = _DATASETS.get(kind)
    if factory is None:
        raise InvalidParameterError(f"unknown dataset kind {kind!r}; valid kinds: {', '.join(list_datasets())}")
    samples = factory(options, image_height)
    if len(samples) == 0:
        raise InvalidParameterError(f"dataset {kind!r} yielded no samples")
    return samples
