"""The registry of training data sources: ``kind`` name → factory of a ``LayoutSample`` sequence.

A factory takes the source's ``options`` mapping (from the YAML ``data.train`` / ``data.val``
entries) and the model's input height, and returns a map-style sequence of ``LayoutSample``
whose images are H × 2H. Built-in kinds:

``painted``
    ``PaintedRooms``: options ``n`` (default 16) and ``seed`` (default 0).
``synthetic``
    the procedural room generator (``SyntheticRoomDataset``): options ``n`` (default 1000),
    ``seed`` (the first room's seed, default 0) and ``synth`` (``SynthConfig`` fields).
``zind``, ``horizonnet``, ``panoannotator``
    dataset folders through ``seg2reg.model.data.zind.load_zind``,
    ``horizonnet.load_horizonnet_dir`` and ``panoannotator.load_panoannotator_dir``:
    option ``root`` plus that loader's keyword arguments (e.g. ``partition`` for ZInD).

Other loaders add themselves with ``register_source``.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any, Callable, Mapping

from seg2reg.model.data.sample import LayoutSample
from seg2reg.model.training.config import SourceConfig
from seg2reg.model.training.painted import PaintedRooms
from seg2reg.service.errors import InvalidParameterError

SourceFactory = Callable[[Mapping[str, Any], int], Sequence[LayoutSample]]


def _options(options: Mapping[str, Any], kind: str, allowed: Mapping[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise InvalidParameterError(f"data source {kind!r}: unknown options {unknown}; valid: {sorted(allowed)}")
    return {**allowed, **options}


def _painted(options: Mapping[str, Any], image_height: int) -> Sequence[LayoutSample]:
    chosen = _options(options, "painted", {"n": 16, "seed": 0})
    return PaintedRooms(int(chosen["n"]), int(chosen["seed"]), image_height)


def _synthetic(options: Mapping[str, Any], image_height: int) -> Sequence[LayoutSample]:
    from seg2reg.model.data.synth import SynthConfig
    from seg2reg.model.data.synth.dataset import SyntheticRoomDataset

    chosen = _options(options, "synthetic", {"n": 1000, "seed": 0, "synth": {}})
    config = SynthConfig.from_dict(chosen["synth"])
    return SyntheticRoomDataset(int(chosen["n"]), image_height, 2 * image_height, int(chosen["seed"]), config)


def _directory_loader(kind: str, module: str, function: str) -> SourceFactory:
    """A factory calling ``module.function(root, image_height=H, **other options)``."""

    def factory(options: Mapping[str, Any], image_height: int) -> Sequence[LayoutSample]:
        if "root" not in options:
            raise InvalidParameterError(f"data source {kind!r} needs the option 'root'")
        chosen = dict(options)
        root = chosen.pop("root")
        loader = getattr(importlib.import_module(module), function)
        try:
            return loader(root, image_height=image_height, **chosen)
        except TypeError as exc:
            raise InvalidParameterError(f"data source {kind!r}: {exc}") from exc

    return factory


_SOURCES: dict[str, SourceFactory] = {
    "painted": _painted,
    "synthetic": _synthetic,
    "zind": _directory_loader("zind", "seg2reg.model.data.zind", "load_zind"),
    "horizonnet": _directory_loader("horizonnet", "seg2reg.model.data.horizonnet", "load_horizonnet_dir"),
    "panoannotator": _directory_loader("panoannotator", "seg2reg.model.data.panoannotator", "load_panoannotator_dir"),
}


def register_source(kind: str, factory: SourceFactory) -> None:
    """Make ``kind`` usable in training configs; re-registering a kind replaces it."""
    _SOURCES[kind] = factory


def list_sources() -> list[str]:
    """The registered kinds, sorted."""
    return sorted(_SOURCES)


def build_source(config: SourceConfig, image_height: int) -> Sequence[LayoutSample]:
    """The samples of one configured source.

    Raises:
        InvalidParameterError: unknown kind (the message lists the valid ones) or options.
    """
    factory = _SOURCES.get(config.kind)
    if factory is None:
        raise InvalidParameterError(f"unknown data source kind {config.kind!r}; valid kinds: {', '.join(list_sources())}")
    samples = factory(config.options, image_height)
    if len(samples) == 0:
        raise InvalidParameterError(f"data source {config.kind!r} yielded no samples")
    return samples
