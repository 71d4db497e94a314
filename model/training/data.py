"""From ``LayoutSample`` to training batches: augmentation, NumPy ground-truth targets, collation.

Each item is a pure function of (seed, epoch, index): its augmentation and its secondary
cameras draw from ``numpy.random.default_rng([seed, epoch, index])``, so batches are the same
with any number of loader workers and after a resume.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import torch
from numpy.typing import NDArray

from seg2reg.data.augment import photometric
from seg2reg.data.augment.random_warp import RandomLayoutWarp, RandomLayoutWarpConfig
from seg2reg.data.sample import LayoutSample
from seg2reg.model.losses import LayoutTargets
from seg2reg.model.training.config import AugmentConfig
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import boundary, equirect, layout_maps
from seg2reg.service.core.geometry.polygon import ray_polygon_intersection
from seg2reg.service.core.geometry.secondary import sample_secondary_cameras

Augmentation = Callable[[LayoutSample, np.random.Generator], LayoutSample]


@dataclass(frozen=True)
class SampleTargets:
    """Ground truth of one sample (NumPy), see ``seg2reg.model.losses.LayoutTargets``.

    Attributes:
        exterior_mask: (H, W) bool.
        floor_depth: (W,) float64 canonical units.
        ceiling_depth: (W,) float64, on the temporary ceiling plane z = −1.
        camera_origins: (N, 2) float64 cameras inside the floor polygon.
        secondary_depth: (N, M) float64 (inf where a ray misses the polygon).
        layout_height: floor-to-ceiling height, canonical units.
        corner_map: (W,) float64 HorizonNet's corner target, when asked for.
    """

    exterior_mask: NDArray[np.bool_]
    floor_depth: NDArray[np.float64]
    ceiling_depth: NDArray[np.float64]
    camera_origins: NDArray[np.float64]
    secondary_depth: NDArray[np.float64]
    layout_height: float = 0.0
    corner_map: Optional[NDArray[np.float64]] = None


def secondary_directions(n_rays: int) -> NDArray[np.float64]:
    """(M, 2) the directions of ``render.ray_directions(M)``, in NumPy."""
    return equirect.u_to_direction(equirect.col_to_u(np.arange(n_rays), n_rays))


def prepare_targets(
    sample: LayoutSample, n_cameras: int, n_rays: int, rng: np.random.Generator, corner_map: bool = False
) -> SampleTargets:
    """The exterior mask, primary depths, secondary cameras and their depths of one sample, its
    layout height and, with ``corner_map``, HorizonNet's corner target.

    The ceiling target is the floor depth scaled by 1 / (h − 1.6), the camera-to-ceiling
    distance (``seg2reg.model.losses`` derives it).

    Raises:
        InvalidParameterError: the camera is not below the ceiling (h ≤ 1.6).
        NoValidLayoutError: the floor polygon has no interior to place cameras in.
    """
    height, width = sample.image.shape[:2]
    polygon, layout_height = sample.floor_polygon, sample.layout_height
    camera_to_ceiling = layout_height - equirect.CANONICAL_CAMERA_HEIGHT
    if not camera_to_ceiling > 0:
        raise InvalidParameterError(f"{sample.name}: layout height {layout_height} puts the camera above the ceiling")
    floor_depth = layout_maps.column_wall_distances(polygon, width)
    # Uniform over the ground-truth interior: it has no leaking lobes to avoid.
    cameras = sample_secondary_cameras(polygon, n_cameras, rng, shrink=1.0, lobe_radius=0.0)
    directions = secondary_directions(n_rays)
    secondary = np.array([ray_polygon_intersection(directions, polygon, origin)[0] for origin in cameras])
    return SampleTargets(
        exterior_mask=layout_maps.exterior_mask(polygon, layout_height, height, width),
        floor_depth=floor_depth,
        ceiling_depth=floor_depth * abs(equirect.TEMPORARY_CEILING_Z) / camera_to_ceiling,
        camera_origins=cameras,
        secondary_depth=secondary.reshape(n_cameras, n_rays),
        layout_height=float(layout_height),
        corner_map=boundary.corner_probability_map(polygon, width) if corner_map else None,
    )


@dataclass(frozen=True)
class TrainingItem:
    """One prepared sample: the (augmented) sample and its targets."""

    sample: LayoutSample
    targets: SampleTargets


@dataclass(frozen=True)
class Batch:
    """A collated batch.

    Attributes:
        images: (B, H, W, 3) uint8 (``DensityNet.normalize`` turns it into network input).
        targets: the batch's ``LayoutTargets`` (float32).
        samples: the B samples (their polygons and heights score the validation metrics).
    """

    images: torch.Tensor
    targets: LayoutTargets
    samples: tuple[LayoutSample, ...]


@dataclass(frozen=True)
class AugmentationChain:
    """Apply augmentations in order, all drawing from the item's generator."""

    steps: tuple[Augmentation, ...]

    def __call__(self, sample: LayoutSample, rng: np.random.Generator) -> LayoutSample:
        for step in self.steps:
            sample = step(sample, rng)
        return sample


def build_augmentation(config: AugmentConfig) -> Optional[AugmentationChain]:
    """LayoutWarp, luminance jitter and RandAugment as configured, or None when all are off.

    Raises:
        InvalidParameterError: an unknown option or an invalid value.
    """
    makers: tuple[tuple[str, Callable[..., Augmentation]], ...] = (
        ("layout_warp", lambda **kw: RandomLayoutWarp(RandomLayoutWarpConfig(**kw))),
        ("luminance_jitter", photometric.LuminanceJitter),
        ("randaugment", photometric.RandAugment),
    )
    steps = []
    for name, make in makers:
        options = getattr(config, name)
        if options is None:
            continue
        try:
            steps.append(make(**{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}))
        except TypeError as exc:
            raise InvalidParameterError(f"augment.{name}: {exc}") from exc
    return AugmentationChain(tuple(steps)) if steps else None


class LayoutTrainingSet(torch.utils.data.Dataset):
    """Samples → ``TrainingItem``s, optionally repeated to a virtual length.

    Args:
        samples: the source sequence (images must be ``image_height`` × 2·``image_height``).
        image_height: the network input height H.
        n_cameras, n_rays: secondary cameras per image and rays per camera.
        seed: base seed of every random draw.
        augment: ``(sample, rng) -> sample`` applied before the targets, or None.
        corner_map: also prepare HorizonNet's corner target (``TrainingDecoder.corner_map``).
        length: virtual length of one epoch: in epoch e index i reads sample
            (e · length + i) mod len(samples), so successive epochs walk on through a long
            source instead of rereading its first ``length`` samples; None: len(samples).
    """

    def __init__(
        self,
        samples: Sequence[LayoutSample],
        image_height: int,
        n_cameras: int,
        n_rays: int,
        seed: int,
        augment: Optional[Augmentation] = None,
        length: Optional[int] = None,
        corner_map: bool = False,
    ) -> None:
        self.samples, self.image_height, self.corner_map = samples, image_height, corner_map
        self.n_cameras, self.n_rays, self.seed, self.augment = n_cameras, n_rays, seed, augment
        self.length = len(samples) if length is None else length
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the random draws of ``epoch`` (call before iterating an epoch)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> TrainingItem:
        sample = self.samples[(self.epoch * self.length + index) % len(self.samples)]
        if sample.image.shape[:2] != (self.image_height, 2 * self.image_height):
            raise InvalidParameterError(
                f"{sample.name}: image is {sample.image.shape[0]}×{sample.image.shape[1]}, "
                f"the model expects {self.image_height}×{2 * self.image_height}"
            )
        rng = np.random.default_rng([self.seed, self.epoch, index])
        if self.augment is not None:
            sample = self.augment(sample, rng)
        return TrainingItem(sample, prepare_targets(sample, self.n_cameras, self.n_rays, rng, self.corner_map))


def collate(items: Sequence[TrainingItem]) -> Batch:
    """Stack ``TrainingItem``s into a ``Batch`` (float32 targets)."""

    def stacked(name: str) -> torch.Tensor:
        return torch.as_tensor(np.stack([getattr(item.targets, name) for item in items]), dtype=torch.float32)

    targets = LayoutTargets(
        exterior_mask=stacked("exterior_mask"),
        floor_depth=stacked("floor_depth"),
        ceiling_depth=stacked("ceiling_depth"),
        camera_origins=stacked("camera_origins"),
        secondary_depth=stacked("secondary_depth"),
        layout_height=stacked("layout_height"),
        corner_map=None if any(item.targets.corner_map is None for item in items) else stacked("corner_map"),
    )
    images = torch.as_tensor(np.stack([item.sample.image for item in items]))
    return Batch(images=images, targets=targets, samples=tuple(item.sample for item in items))
