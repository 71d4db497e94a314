"""RandomLayoutWarp: deterministic, valid layouts, and warped labels that match them."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from seg2reg.data.augment import transforms
from seg2reg.data.augment.random_warp import RandomLayoutWarp, RandomLayoutWarpConfig
from seg2reg.data.sample import LayoutSample
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry.layout_maps import surface_labels
from seg2reg.service.core.geometry.polygon import signed_area

H, W = 64, 128
EVERYTHING = RandomLayoutWarpConfig(
    flip_probability=0.5, stretch_probability=1.0, camera_height_probability=1.0, perturbation_probability=1.0
)


def _label_sample(polygon: np.ndarray, layout_height: float) -> LayoutSample:
    labels = surface_labels(polygon, layout_height, H, W) * np.uint8(100)
    return LayoutSample(np.repeat(labels[..., None], 3, axis=2), polygon, layout_height, camera_height_m=1.6, name="r")


def test_random_warps_are_valid_and_match_their_layout(rooms):
    augment = RandomLayoutWarp(EVERYTHING, interpolation="nearest")
    rng = np.random.default_rng(11)
    for name, (polygon, layout_height) in rooms.items():
        for _ in range(3):
            out = augment(_label_sample(polygon, layout_height), rng)
            assert signed_area(out.floor_polygon) > 0 and shapely.Polygon(out.floor_polygon).is_valid
            assert shapely.Polygon(out.floor_polygon).contains(shapely.Point(0.0, 0.0))
            assert out.layout_height >= 1.6 + EVERYTHING.min_ceiling_clearance - 1e-12
            assert out.layout_height * out.camera_height_m == pytest.approx(layout_height * 1.6)
            expected = surface_labels(out.floor_polygon, out.layout_height, H, W) * np.uint8(100)
            assert (out.image[..., 0] == expected).mean() >= 0.98, name


def test_same_seed_same_sample(rooms):
    polygon, layout_height = rooms["bay_window"]
    image = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    sample = LayoutSample(image, polygon, layout_height)
    augment = RandomLayoutWarp(EVERYTHING)
    first = augment(sample, np.random.default_rng(5))
    second = augment(sample, np.random.default_rng(5))
    other = augment(sample, np.random.default_rng(6))
    np.testing.assert_array_equal(first.image, second.image)
    np.testing.assert_array_equal(first.floor_polygon, second.floor_polygon)
    assert not np.array_equal(first.floor_polygon, other.floor_polygon)


def test_rotation_only_is_a_circular_shift(rooms):
    polygon, layout_height = rooms["cuboid"]
    image = np.random.default_rng(2).integers(0, 256, (H, W, 3), dtype=np.uint8)
    rotate_only = RandomLayoutWarpConfig(
        flip_probability=0.0, stretch_probability=0.0, camera_height_probability=0.0, perturbation_probability=0.0
    )
    out = RandomLayoutWarp(rotate_only)(LayoutSample(image, polygon, layout_height), np.random.default_rng(4))
    shifts = [k for k in range(W) if np.array_equal(out.image, np.roll(image, -k, axis=1))]
    assert len(shifts) == 1


def test_nothing_enabled_returns_the_sample(rooms):
    polygon, layout_height = rooms["cuboid"]
    sample = LayoutSample(np.zeros((H, W, 3), np.uint8), polygon, layout_height)
    off = RandomLayoutWarpConfig(
        flip_probability=0.0,
        rotation_probability=0.0,
        stretch_probability=0.0,
        camera_height_probability=0.0,
        perturbation_probability=0.0,
    )
    assert RandomLayoutWarp(off)(sample, np.random.default_rng(0)) is sample


PINCHED_ROOM = np.array(
    [
        [-2.2729438143246528, -6.2308150240430535],
        [-1.2224429440525537, -6.765568545613642],
        [-0.39803126496456304, -5.146046370610822],
        [0.34607351814484005, -5.524830115056655],
        [0.8585456429833204, -4.518100114379227],
        [3.178401731500873, -5.699014141180943],
        [5.451104198175872, -1.2343854425245242],
        [4.3568324583091025, -0.6773505242218281],
        [2.5297579262762593, -4.266561830984833],
        [-0.31534859737734217, -2.8182710433978237],
        [1.5117259346555012, 0.7709402633651817],
        [-0.15156710994198916, 1.61763333918528],
        [-2.00092303870694, -2.0153488371723953],
        [0.5377873977839658, -3.30766984763465],
        [-1.1333173571241226, -6.590485067234959],
        [-4.022194750372395, -5.119912882915841],
        [-4.6906366523356295, -6.433038970755964],
        [-2.8522601293594563, -7.3688576335044935],
    ]
)
"""Generator room 2454 before the pinch check: vertex 2 lies on edge 13–14 (canonical units)."""


def test_a_warp_that_rounding_makes_self_intersecting_is_skipped():
    # Simple as stored, self-intersecting after this flip and rotation (the draw that stopped a
    # training run); real labels can be pinched like this too.
    sample = LayoutSample(np.zeros((32, 64, 3), np.uint8), PINCHED_ROOM, 2.763110284958539)
    touching = transforms.LayoutTransform(
        np.array([[-0.23105810828067058, 0.9729399522055603], [0.9729399522055603, 0.23105810828067058]]), None, 1.0
    )
    assert shapely.LinearRing(sample.floor_polygon).is_simple
    assert not shapely.LinearRing(touching.transform_vertices(sample.floor_polygon)).is_simple
    warp = RandomLayoutWarp()
    assert warp.apply(sample, touching) is sample
    turned = warp.apply(sample, transforms.rotation(np.pi / 2))
    assert turned is not sample and shapely.LinearRing(turned.floor_polygon).is_simple


def test_low_ceiling_limits_camera_height_scale():
    polygon = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]])
    config = RandomLayoutWarpConfig(camera_height_probability=1.0, camera_height_scale_range=(0.5, 0.9))
    rng = np.random.default_rng(0)
    for _ in range(20):
        transform = RandomLayoutWarp(config).sample_transform(polygon, 2.0, W, rng)
        assert transform.transform_height(2.0) >= 1.8 - 1e-12


def test_bad_config_raises():
    with pytest.raises(InvalidParameterError):
        RandomLayoutWarpConfig(flip_probability=1.5)
    with pytest.raises(InvalidParameterError):
        RandomLayoutWarpConfig(stretch_range=(1.5, 0.7))
    with pytest.raises(InvalidParameterError):
        RandomLayoutWarpConfig(perturbation_attempts=0)
