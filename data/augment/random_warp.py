"""Random LayoutWarp augmentation: draw a composite ``LayoutTransform`` and warp the sample once.

Effects are drawn independently with their own probabilities and composed in this order:
per-vertex perturbation, PanoStretch, camera-height adjustment, left-right flip, rotation.
Stretching before rotating keeps axis-aligned (Manhattan-aligned) datasets Manhattan, as
HorizonNet's PanoStretch does; the rotation then turns the room to any yaw. All effects
compose into one transform, so the image is resampled only once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray

from seg2reg.data.augment import transforms
from seg2reg.data.augment.layoutwarp import Interpolation, warp_sample
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.equirect import CANONICAL_CAMERA_HEIGHT


@dataclass(frozen=True)
class RandomLayoutWarpConfig:
    """Probabilities and ranges of the random LayoutWarp effects.

    Attributes:
        flip_probability: chance of a left-right flip.
        rotation_probability: chance of a rotation by a uniform angle in [0, 2π).
        rotation_whole_columns: round rotation angles to whole image columns (k·2π/W), so a
            rotation alone is an exact circular shift.
        stretch_probability: chance of PanoStretch.
        stretch_range: (low, high) of s_x and s_y, each drawn log-uniformly.
        camera_height_probability: chance of a camera-height adjustment.
        camera_height_scale_range: (low, high) of the room scale s, log-uniform; the camera
            height relative to the room becomes 1/s.
        min_ceiling_clearance: smallest allowed camera-to-ceiling distance after the
            adjustment, canonical units (s is limited so that s·h ≥ 1.6 + this).
        perturbation_probability: chance of the per-vertex random perturbation.
        perturbation_range: (low, high) of each vertex scale s_k, uniform.
        perturbation_attempts: draws tried until the perturbed polygon is simple and still
            surrounds the camera; the perturbation is skipped if none is.
        min_wall_clearance: smallest allowed camera-to-wall distance of a perturbed polygon,
            canonical units.
    """

    flip_probability: float = 0.5
    rotation_probability: float = 1.0
    rotation_whole_columns: bool = True
    stretch_probability: float = 0.5
    stretch_range: tuple[float, float] = (0.67, 1.5)
    camera_height_probability: float = 0.5
    camera_height_scale_range: tuple[float, float] = (0.8, 1.25)
    min_ceiling_clearance: float = 0.2
    perturbation_probability: float = 0.5
    perturbation_range: tuple[float, float] = (0.8, 1.2)
    perturbation_attempts: int = 10
    min_wall_clearance: float = 0.1

    def __post_init__(self) -> None:
        for name in ("flip", "rotation", "stretch", "camera_height", "perturbation"):
            probability = getattr(self, f"{name}_probability")
            if not 0.0 <= probability <= 1.0:
                raise InvalidParameterError(f"{name}_probability must be in [0, 1], got {probability}")
        for name in ("stretch_range", "camera_height_scale_range", "perturbation_range"):
            low, high = getattr(self, name)
            if not 0.0 < low <= high:
                raise InvalidParameterError(f"{name} must satisfy 0 < low ≤ high, got {(low, high)}")
        if self.perturbation_attempts < 1:
            raise InvalidParameterError(f"perturbation_attempts must be ≥ 1, got {self.perturbation_attempts}")
        if self.min_ceiling_clearance < 0 or self.min_wall_clearance < 0:
            raise InvalidParameterError("clearances must be non-negative")


class RandomLayoutWarp:
    """Callable augmentation ``(LayoutSample, rng) -> LayoutSample``; deterministic given the rng."""

    def __init__(
        self, config: RandomLayoutWarpConfig = RandomLayoutWarpConfig(), interpolation: Interpolation = "bilinear"
    ) -> None:
        self.config = config
        self.interpolation: Interpolation = interpolation

    def __call__(self, sample: LayoutSample, rng: np.random.Generator) -> LayoutSample:
        transform = self.sample_transform(sample.floor_polygon, sample.layout_height, sample.image.shape[1], rng)
        return self.apply(sample, transform)

    def apply(self, sample: LayoutSample, transform: transforms.LayoutTransform) -> LayoutSample:
        """``sample`` warped by ``transform``; the sample itself for an identity transform, or
        when rounding makes the moved polygon self-intersecting (a room whose vertex lies on
        another wall is simple as stored and can touch itself once rotated)."""
        if _is_identity(transform):
            return sample
        if not shapely.LinearRing(transform.transform_vertices(sample.floor_polygon)).is_simple:
            return sample
        return warp_sample(sample, transform, self.interpolation)

    def sample_transform(
        self, polygon: NDArray[np.float64], layout_height: float, width: int, rng: np.random.Generator
    ) -> transforms.LayoutTransform:
        """Draw one composite transform for a (K, 2) polygon, its height and the image width W."""
        cfg = self.config
        steps: list[transforms.LayoutTransform] = []
        if rng.random() < cfg.perturbation_probability:
            scales = self._valid_perturbation(polygon, rng)
            if scales is not None:
                steps.append(transforms.vertex_perturbation(scales))
        if rng.random() < cfg.stretch_probability:
            steps.append(transforms.pano_stretch(*np.exp(rng.uniform(*np.log(cfg.stretch_range), size=2))))
        if rng.random() < cfg.camera_height_probability:
            low, high = cfg.camera_height_scale_range
            low = max(low, (CANONICAL_CAMERA_HEIGHT + cfg.min_ceiling_clearance) / layout_height)
            if low <= high:
                steps.append(transforms.camera_height_adjustment(float(np.exp(rng.uniform(np.log(low), np.log(high))))))
        if rng.random() < cfg.flip_probability:
            steps.append(transforms.flip())
        if rng.random() < cfg.rotation_probability:
            steps.append(transforms.rotation(self._rotation_angle(width, rng)))
        return transforms.compose(*steps)

    def _rotation_angle(self, width: int, rng: np.random.Generator) -> float:
        if self.config.rotation_whole_columns:
            return float(rng.integers(width)) * 2.0 * np.pi / width
        return float(rng.uniform(0.0, 2.0 * np.pi))

    def _valid_perturbation(self, polygon: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64] | None:
        """Per-vertex scales whose polygon is simple and keeps the camera inside, or None."""
        low, high = self.config.perturbation_range
        origin = shapely.Point(0.0, 0.0)
        for _ in range(self.config.perturbation_attempts):
            scales = rng.uniform(low, high, size=len(polygon))
            perturbed = shapely.Polygon(polygon * scales[:, None])
            if (
                perturbed.is_valid
                and perturbed.contains(origin)
                and perturbed.exterior.distance(origin) >= self.config.min_wall_clearance
            ):
                return scales
        return None


def _is_identity(transform: transforms.LayoutTransform) -> bool:
    return (
        transform.vertex_scales is None
        and transform.height_scale == 1.0
        and bool(np.array_equal(transform.matrix, np.eye(2)))
    )
