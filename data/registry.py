"""The one registry of datasets: ``kind`` name → a ``DatasetKind`` record.

Training configs name a kind and its options (``data.train: {kind: generator, options: {n: 1000}}``)
and ``seg2reg evaluate --dataset KIND --root PATH`` names one too; both go through
``build_dataset``, and ``evaluate`` offers exactly the kinds whose record ``reads_root``. A
factory takes the options mapping and the image height H the samples should have (``None``: as
stored; rendered kinds then use ``DEFAULT_RENDER_HEIGHT``) and returns a map-style sequence of
``LayoutSample`` with H × 2H images. Built-in kinds:

``generator``
    rooms rendered on the fly by the synthetic generator (``SyntheticRoomDataset``): options
    ``n`` (default 1000), ``seed`` (the first room's seed, default 0) and ``synth``
    (``SynthConfig`` fields).
``painted``
    ``PaintedRooms``, flat-coloured box rooms for smoke tests: options ``n`` (16), ``seed`` (0).
``synthetic``
    a folder written by ``seg2reg synth``: option ``root``.
``zind``, ``horizonnet``, ``mp3d-json``, ``labelled``
    dataset folders through ``zind.load_zind``, ``horizonnet.load_horizonnet_dir``,
    ``panoannotator.load_panoannotator`` and ``labelled.load_labelled_dir`` (a user's own
    panoramas with layout files beside them): option ``root`` plus that loader's keyword
    arguments (e.g. ``layout`` and ``primary_only`` for ZInD), checked against its signature.
``mixture``
    real samples mixed with rendered rooms (``mixture.MixedSamples``): options ``real`` and
    ``synthetic`` (each ``{kind, options}``), ``synthetic_fraction`` and ``n``.

Other loaders add themselves with ``register_dataset(DatasetKind(...))``.
"""

from __future__ import annotations

import collections.abc
import inspect
import os
import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Literal, Mapping, Optional, Union

from seg2reg.data.horizonnet_folders import load_horizonnet_dir
from seg2reg.data.labelled import load_labelled_dir
from seg2reg.data.mixture import MixedSamples
from seg2reg.data.painted import PaintedRooms
from seg2reg.data.panoannotator import load_panoannotator
from seg2reg.data.sample import LayoutSample
from seg2reg.data.zind import load_zind
from seg2reg.service.core.errors import InvalidParameterError

DatasetFactory = Callable[[Mapping[str, Any], Optional[int]], Sequence[LayoutSample]]
DEFAULT_RENDER_HEIGHT = 512
"""Image height of rendered kinds (``generator``, ``painted``) when none is asked for."""


@dataclass(frozen=True)
class DatasetKind:
    """One registered dataset kind.

    Attributes:
        name: what configs and ``--dataset`` call it.
        factory: (options, image height H or None) → the samples.
        reads_root: it reads a folder or file named by the option ``root`` (``seg2reg
            evaluate --root`` can score it).
        description: one line for help texts.
    """

    name: str
    factory: DatasetFactory
    reads_root: bool
    description: str


def _fits(value: Any, hint: Any) -> bool:
    """Whether ``value`` is of the annotated type ``hint`` (bool apart from int, an int a float, a
    str or path a ``Path``; Optional, Union and Literal looked into; other hints taken on trust)."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return value in typing.get_args(hint)
    if origin is Union:
        return any(_fits(value, arg) for arg in typing.get_args(hint))
    if hint is bool or hint is type(None):
        return isinstance(value, hint)
    if hint in (int, float):
        return isinstance(value, (int, hint)) and not isinstance(value, bool)
    if hint is Path:
        return isinstance(value, (str, os.PathLike))
    return not isinstance(hint, type) or isinstance(value, hint)


def _checked(kind: str, name: str, value: Any, hint: Any) -> None:
    if not _fits(value, hint):
        wanted = str(hint).replace("typing.", "").replace("pathlib.", "") if typing.get_origin(hint) else hint.__name__
        raise InvalidParameterError(f"dataset {kind!r}: option {name!r} must be {wanted}, got {value!r}")


def _options(options: Mapping[str, Any], kind: str, allowed: Mapping[str, Any]) -> dict[str, Any]:
    """``allowed``'s defaults overridden by ``options``, each of its default's type (if not None)."""
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise InvalidParameterError(f"dataset {kind!r}: unknown options {unknown}; valid: {sorted(allowed)}")
    for name, value in options.items():
        default = allowed[name]
        if default is not None:
            _checked(kind, name, value, collections.abc.Mapping if isinstance(default, Mapping) else type(default))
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


def _source(value: Any, kind: str, which: str) -> tuple[str, Mapping[str, Any]]:
    if not isinstance(value, Mapping) or "kind" not in value:
        raise InvalidParameterError(f"dataset {kind!r}: option {which!r} must be {{kind, options}}, got {value!r}")
    return str(value["kind"]), dict(value.get("options") or {})


def _mixture(options: Mapping[str, Any], image_height: Optional[int]) -> Sequence[LayoutSample]:
    chosen = _options(options, "mixture", {"real": None, "synthetic": None, "synthetic_fraction": 0.25, "n": None})
    _checked("mixture", "n", chosen["n"], Optional[int])
    real = build_dataset(*_source(chosen["real"], "mixture", "real"), image_height)
    synthetic = build_dataset(*_source(chosen["synthetic"], "mixture", "synthetic"), image_height)
    return MixedSamples(real, synthetic, float(chosen["synthetic_fraction"]), chosen["n"])


def directory_factory(kind: str, loader: Callable[..., Sequence[LayoutSample]]) -> DatasetFactory:
    """A factory calling ``loader(root, image_height=H, **other options)``.

    The options are checked against ``loader``'s signature first, so an unknown or missing one
    is reported as a bad option, and an error inside the loader is never mistaken for one.
    """
    signature, hints = inspect.signature(loader), typing.get_type_hints(loader)

    def factory(options: Mapping[str, Any], image_height: Optional[int]) -> Sequence[LayoutSample]:
        if "root" not in options:
            raise InvalidParameterError(f"dataset {kind!r} needs the option 'root'")
        chosen = dict(options)
        others = {name: value for name, value in chosen.items() if name != "root"}
        try:
            signature.bind(chosen["root"], image_height=image_height, **others)
        except TypeError as exc:
            valid = sorted(name for name in signature.parameters if name not in ("root", "image_height"))
            raise InvalidParameterError(f"dataset {kind!r}: {exc}; valid options: root, {', '.join(valid)}") from exc
        for name, value in chosen.items():
            _checked(kind, name, value, hints.get(name, Any))
        root = Path(chosen.pop("root"))
        return loader(root, image_height=image_height, **chosen)

    return factory


_DATASETS: dict[str, DatasetKind] = {}


def register_dataset(kind: DatasetKind) -> None:
    """Make ``kind`` usable in training configs and ``seg2reg evaluate``; re-registering replaces it."""
    _DATASETS[kind.name] = kind


for _kind in (
    DatasetKind("generator", _generator, False, "rooms rendered on the fly by the synthetic generator"),
    DatasetKind("painted", _painted, False, "flat-coloured box rooms for smoke tests"),
    DatasetKind("mixture", _mixture, False, "real samples mixed with rendered rooms at a set fraction"),
    DatasetKind("synthetic", _stored_synthetic, True, "a folder written by seg2reg synth"),
    DatasetKind("zind", directory_factory("zind", load_zind), True, "a ZInD tour or dataset folder"),
    DatasetKind(
        "horizonnet", directory_factory("horizonnet", load_horizonnet_dir), True, "HorizonNet img/ + label_cor/"
    ),
    DatasetKind(
        "mp3d-json", directory_factory("mp3d-json", load_panoannotator), True, "MatterportLayout / PanoAnnotator JSON"
    ),
    DatasetKind(
        "labelled",
        directory_factory("labelled", load_labelled_dir),
        True,
        "your panoramas with seg2reg layout JSON (or label_cor) beside each",
    ),
):
    register_dataset(_kind)


def list_datasets(*, reads_root: Optional[bool] = None) -> list[str]:
    """The registered kinds, sorted; ``reads_root`` keeps those that do (or do not) read a ``root``."""
    return sorted(name for name, kind in _DATASETS.items() if reads_root is None or kind.reads_root == reads_root)


def dataset_kind(name: str) -> DatasetKind:
    """The record of ``name``; ``InvalidParameterError`` listing the valid kinds otherwise."""
    kind = _DATASETS.get(name)
    if kind is None:
        raise InvalidParameterError(f"unknown dataset kind {name!r}; valid kinds: {', '.join(list_datasets())}")
    return kind


def build_dataset(kind: str, options: Mapping[str, Any], image_height: Optional[int] = None) -> Sequence[LayoutSample]:
    """The samples of dataset ``kind`` with ``options``, images H × 2H for ``image_height`` H.

    Raises:
        InvalidParameterError: unknown kind (the message lists the valid ones), bad options,
            or no samples.
    """
    samples = dataset_kind(kind).factory(options, image_height)
    if len(samples) == 0:
        raise InvalidParameterError(f"dataset {kind!r} yielded no samples")
    return samples
