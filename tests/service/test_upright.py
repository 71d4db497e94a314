"""Upright alignment (``service/core/geometry/upright.py``) and sphere rectification (``rectify.py``).

Synthetic rooms are rendered upright by ``seg2reg.data.synth`` and tilted by known rotations with
``rectify_panorama`` itself (whose hand-computed checks come first). Run with ``-s`` to see the
measured angle errors per tilt bucket.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.data.synth import generate_sample
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.core.geometry import equirect
from seg2reg.service.core.geometry.rectify import (
    aligned_to_input_pixels,
    gravity_to_rotation,
    input_to_aligned_pixels,
    rectify_panorama,
    yaw_rotation,
)
from seg2reg.service.core.geometry.upright import (
    LEVEL_TILT_DEG,
    MIN_CONFIDENCE,
    TILT_THRESHOLD_DEG,
    Alignment,
    detect_segment_normals,
    estimate_alignment,
    level_check,
)

H, W = 256, 512
QUARTER_TURN_ABOUT_Y = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
"""Takes +x (column 3W/4 on the horizon) to +z (the nadir)."""


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def _gravity(tilt_deg: float, azimuth: float) -> np.ndarray:
    t = np.radians(tilt_deg)
    return np.array([np.sin(t) * np.cos(azimuth), np.sin(t) * np.sin(azimuth), np.cos(t)])


def _smooth_room(seed: int = 3) -> np.ndarray:
    return cv2.GaussianBlur(generate_sample(seed, H, W).image, (0, 0), 2.0)


# --- rotations and remapping, computed by hand --------------------------------------------------


def test_gravity_to_rotation_takes_gravity_to_plus_z() -> None:
    np.testing.assert_allclose(gravity_to_rotation([0.0, 0.0, 2.0]), np.eye(3), atol=1e-15)
    for g in ([0.1, -0.2, 0.9], [-0.3, 0.05, 0.5], [0.0, 0.0, -1.0]):
        rot = gravity_to_rotation(g)
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        np.testing.assert_allclose(rot @ (np.array(g) / np.linalg.norm(g)), [0.0, 0.0, 1.0], atol=1e-12)
    with pytest.raises(InvalidParameterError):
        gravity_to_rotation([0.0, 0.0, 0.0])


def test_quarter_yaw_moves_content_a_quarter_width_right() -> None:
    image = generate_sample(1, H, W).image
    rotated = rectify_panorama(image, yaw_rotation(np.pi / 2))
    assert np.abs(rotated.astype(int) - np.roll(image, W // 4, axis=1)).max() <= 1
    np.testing.assert_allclose(
        input_to_aligned_pixels([[10.0, 3.0], [100.0, 500.0]], yaw_rotation(np.pi / 2), H, W),
        [[10.0, 3.0 + W / 4], [100.0, 500.0 + W / 4 - W]],
        atol=1e-9,
    )


def test_quarter_turn_about_forward_axis_maps_a_known_pixel() -> None:
    # Input ray (sin 45°, cos 45°, 0): u = π/4 on the horizon → aligned (0, cos 45°, sin 45°): u = 0, v = 45°.
    source = [H / 2 - 0.5, 0.625 * W - 0.5]
    target = [0.75 * H - 0.5, W / 2 - 0.5]
    np.testing.assert_allclose(input_to_aligned_pixels(source, QUARTER_TURN_ABOUT_Y, H, W), target, atol=1e-9)
    np.testing.assert_allclose(aligned_to_input_pixels(target, QUARTER_TURN_ABOUT_Y, H, W), source, atol=1e-9)


def test_identity_and_composition() -> None:
    image = _smooth_room()
    assert np.abs(rectify_panorama(image, np.eye(3)).astype(int) - image).max() <= 1
    first = yaw_rotation(0.4) @ gravity_to_rotation(_gravity(12.0, 0.7))
    second = gravity_to_rotation(_gravity(8.0, -2.0))
    twice = rectify_panorama(rectify_panorama(image, first), second).astype(float)
    once = rectify_panorama(image, second @ first).astype(float)
    assert np.abs(twice - once)[8:-8].mean() < 1.5
    back = rectify_panorama(rectify_panorama(image, first), first.T).astype(float)
    assert np.abs(back - image)[8:-8].mean() < 1.5


@pytest.mark.parametrize("shape", [(H, W), (H, W, 1), (H, W, 5)])
@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_rectify_keeps_shape_and_dtype(shape: tuple[int, ...], dtype: type) -> None:
    image = np.random.default_rng(0).integers(0, 200, shape).astype(dtype)
    out = rectify_panorama(image, gravity_to_rotation(_gravity(5.0, 1.0)), interpolation=cv2.INTER_NEAREST)
    assert out.shape == image.shape and out.dtype == image.dtype


def test_pixel_mappings_are_inverse() -> None:
    rng = np.random.default_rng(0)
    points = np.stack([rng.uniform(5, H - 5, 200), rng.uniform(-0.5, W - 0.5, 200)], axis=-1)
    rot = yaw_rotation(1.1) @ gravity_to_rotation(_gravity(17.0, 2.5))
    there = aligned_to_input_pixels(points, rot, H, W)
    assert there.shape == points.shape
    np.testing.assert_allclose(input_to_aligned_pixels(there, rot, H, W), points, atol=1e-8)


def _rectangle_floor_v(u: np.ndarray) -> np.ndarray:
    """Elevation of the floor boundary of a 4 × 6 room around the camera, floor at z = 1.6."""
    s, c = np.abs(np.sin(u)) + 1e-12, np.abs(np.cos(u)) + 1e-12
    return np.arctan2(equirect.CANONICAL_CAMERA_HEIGHT, np.minimum(2.0 / s, 3.0 / c))


def test_rectified_boundary_matches_inverse_mapping_within_a_pixel() -> None:
    rot = yaw_rotation(0.3) @ gravity_to_rotation(_gravity(15.0, 1.0))
    i, j = np.meshgrid(np.arange(H, dtype=float), np.arange(W, dtype=float), indexing="ij")
    aligned = input_to_aligned_pixels(np.stack([i, j], -1), rot, H, W)
    u, v = equirect.pixel_to_uv(aligned[..., 0], aligned[..., 1], H, W)
    floor = np.clip((v - _rectangle_floor_v(u)) / (np.pi / H) + 0.5, 0.0, 1.0).astype(np.float32)
    upright = rectify_panorama(floor, rot)
    rows = np.arange(H // 2, H - 1)
    below = upright[rows + 1] >= 0.5
    first = np.argmax(below, axis=0)
    lo, hi = upright[rows[first], np.arange(W)], upright[rows[first] + 1, np.arange(W)]
    found = rows[first] + (0.5 - lo) / np.maximum(hi - lo, 1e-6)
    expected = equirect.v_to_row(_rectangle_floor_v(equirect.col_to_u(np.arange(W), W)), H)
    assert np.abs(found - expected).max() < 1.0
    # The same boundary mapped onto the tilted input lands on the input's 0.5 level.
    on_input = aligned_to_input_pixels(np.stack([expected, np.arange(W, dtype=float)], -1), rot, H, W)
    cols, rows_in = (on_input[None, :, k].astype(np.float32) for k in (1, 0))
    sampled = cv2.remap(floor, cols, rows_in, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    assert np.abs(sampled - 0.5).max() < 0.25


# --- estimation ----------------------------------------------------------------------------------


def _tilted_rooms(count: int, tilt_range: tuple[float, float], seed: int) -> list[tuple[float, float, Alignment]]:
    """(true tilt °, gravity error °, estimate) for ``count`` rooms tilted in ``tilt_range``."""
    rng = np.random.default_rng(seed)
    found = []
    for k in range(count):
        tilt = rng.uniform(*tilt_range)
        gravity = _gravity(tilt, rng.uniform(0, 2 * np.pi))
        rot = yaw_rotation(rng.uniform(0, 2 * np.pi)) @ gravity_to_rotation(gravity)
        tilted = rectify_panorama(generate_sample(seed * 100 + k, H, W).image, rot.T)
        estimate = estimate_alignment(tilted)
        found.append((tilt, _angle_deg(estimate.gravity, gravity), estimate))
    return found


def test_gravity_of_tilted_synthetic_rooms() -> None:
    buckets = {(0.0, 5.0): 8, (5.0, 10.0): 8, (10.0, 20.0): 10}
    errors = []
    for index, (tilt_range, count) in enumerate(buckets.items()):
        bucket = [error for _, error, _ in _tilted_rooms(count, tilt_range, seed=11 + index)]
        print(f"tilt {tilt_range}: median {np.median(bucket):.3f}°, p95 {np.percentile(bucket, 95):.3f}°")
        errors += bucket
    print(f"all {len(errors)}: median {np.median(errors):.3f}°, p95 {np.percentile(errors, 95):.3f}°")
    assert np.median(errors) < 0.5
    assert np.percentile(errors, 95) < 1.5


def test_upright_rooms_stay_under_the_tilt_threshold() -> None:
    tilts = [estimate_alignment(generate_sample(500 + k, H, W).image).tilt_deg for k in range(12)]
    print(f"upright rooms: median tilt {np.median(tilts):.3f}°, p95 {np.percentile(tilts, 95):.3f}°")
    assert np.percentile(tilts, 95) < TILT_THRESHOLD_DEG / 2


def test_segments_on_two_threads_are_those_of_one() -> None:
    """The cube faces' LSD runs split between two threads when OpenCV has two; the segments, their
    order and so every estimate must be those of the one-thread pass."""
    grey = cv2.cvtColor(generate_sample(77, H, W).image, cv2.COLOR_RGB2GRAY)
    threads = cv2.getNumThreads()
    try:
        cv2.setNumThreads(1)
        one = detect_segment_normals(grey)
        cv2.setNumThreads(2)
        two = detect_segment_normals(grey)
    finally:
        cv2.setNumThreads(threads)
    assert len(one[1]) > 50
    np.testing.assert_array_equal(two[0], one[0])
    np.testing.assert_array_equal(two[1], one[1])


def test_pitch_and_roll_signs() -> None:
    image = generate_sample(7, H, W).image
    up = np.radians(10.0)
    looking_up = gravity_to_rotation([0.0, -np.sin(up), np.cos(up)])
    result = estimate_alignment(rectify_panorama(image, looking_up.T))
    assert result.pitch_deg == pytest.approx(10.0, abs=0.5) and abs(result.roll_deg) < 0.5
    assert result.should_rectify
    # Looking up, the true horizon ahead lies 10° below the image's middle row.
    horizon = aligned_to_input_pixels([H / 2 - 0.5, W / 2 - 0.5], looking_up, H, W)
    np.testing.assert_allclose(horizon, [(10 / 180 + 0.5) * H - 0.5, W / 2 - 0.5], atol=1e-9)
    right_up = gravity_to_rotation([-np.sin(up), 0.0, np.cos(up)])
    result = estimate_alignment(rectify_panorama(image, right_up.T))
    assert result.roll_deg == pytest.approx(10.0, abs=0.5) and abs(result.pitch_deg) < 0.5


def test_manhattan_yaw_of_box_rooms() -> None:
    checked = 0
    for seed in range(40, 70):
        if checked == 6:
            break
        sample = generate_sample(seed, H, W)
        if sample.extra["room_kind"] not in ("cuboid", "manhattan"):
            continue
        rot = gravity_to_rotation(_gravity(8.0, seed))
        estimate = estimate_alignment(rectify_panorama(sample.image, rot.T))
        edge = np.diff(np.vstack([sample.floor_polygon, sample.floor_polygon[:1]]), axis=0)[0]
        # The estimate's levelled frame differs from the room's upright frame by a turn about z.
        turn = estimate.rotation @ rot.T
        wall_u = np.arctan2(edge[0], edge[1]) + np.arctan2(turn[0, 1], turn[0, 0])
        error = np.degrees(np.angle(np.exp(4j * (wall_u - np.radians(estimate.yaw_deg))))) / 4
        assert abs(error) < 1.0 and estimate.yaw_confidence > 0.2, (seed, error, estimate)
        leveled = rectify_panorama(sample.image, estimate.manhattan_rotation @ rot.T)
        assert leveled.shape == sample.image.shape
        checked += 1
    assert checked == 6


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((H, W, 3), np.uint8),
        np.full((H, W), 200, np.uint8),
        np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8),
        np.random.default_rng(1).random((64, 128)).astype(np.float32),
        np.zeros((8, 16, 3), np.uint8),
    ],
    ids=["black", "grey", "noise", "float-noise", "tiny"],
)
def test_images_without_lines_give_low_confidence(image: np.ndarray) -> None:
    result = estimate_alignment(image)
    assert result.confidence < MIN_CONFIDENCE and not result.should_rectify
    np.testing.assert_allclose(result.rotation @ result.rotation.T, np.eye(3), atol=1e-9)


def test_bad_inputs_raise_parameter_errors() -> None:
    with pytest.raises(InvalidParameterError):
        estimate_alignment(np.zeros((100, 100), np.uint8))
    with pytest.raises(InvalidParameterError):
        rectify_panorama(np.zeros((H, W), np.uint8), np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InvalidParameterError):
        aligned_to_input_pixels(np.zeros((4, 3)), np.eye(3), H, W)


# --- real panoramas (../shared, never copied here) ----------------------------------------------


def _read_rgb(path: Path) -> np.ndarray:
    if not path.is_file():
        pytest.skip(f"{path} not available")
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


# The "aligned" images are the authors' own vanishing-point alignments, not ground truth. On
# LayoutNet's, two line bundles score alike (the left window's curtains against the door frame and
# mirror): our estimate there moves between 0.3° and 1.4° with the face size, hence 2°.
@pytest.mark.parametrize(("name", "aligned_bound_deg"), [("horizonnet", 1.0), ("layoutnet", 2.0)])
def test_demo_panoramas(shared_data_dir: Path, name: str, aligned_bound_deg: float) -> None:
    folder = shared_data_dir / "demo_panos" / "no_gt"
    aligned = _read_rgb(folder / f"{name}_demo_aligned.png")
    tilted = _read_rgb(folder / f"{name}_demo_unaligned.png")
    upright, estimate = estimate_alignment(aligned), estimate_alignment(tilted)
    print(f"{name}: aligned tilt {upright.tilt_deg:.2f}°; unaligned tilt {estimate.tilt_deg:.2f}° ", end="")
    print(f"(pitch {estimate.pitch_deg:.2f}°, roll {estimate.roll_deg:.2f}°, confidence {estimate.confidence:.2f})")
    assert upright.tilt_deg < aligned_bound_deg
    assert estimate.tilt_deg > 20.0 and estimate.should_rectify
    # Our rectification of the tilted photo reproduces the authors' aligned one.
    ours = rectify_panorama(tilted, estimate.rotation).astype(float)
    assert np.abs(ours - aligned).mean() < 0.2 * np.abs(tilted.astype(float) - aligned).mean()


@pytest.mark.parametrize(
    "relative",
    [
        *(f"no_gt/dulanet_fig_00{k}.jpg" for k in range(1, 5)),
        "no_gt/panocontext_pano_asmasuxybohhcj.png",
        "with_gt/mp3d_1LXtFkjw3qL_4b77e304d83943999198c3cd4457512c.png",
    ],
)
def test_upright_real_panoramas_stay_level(shared_data_dir: Path, relative: str) -> None:
    # Measured: DuLa-Net 0.05–0.11°, PanoContext 0.14°, the Matterport bathroom 0.68°.
    estimate = estimate_alignment(_read_rgb(shared_data_dir / "demo_panos" / relative))
    assert estimate.tilt_deg < 1.0 and estimate.confidence >= MIN_CONFIDENCE


# --- the quick level check ------------------------------------------------------------------------


def test_level_check_accepts_upright_rooms_and_agrees_with_the_full_estimate() -> None:
    for k in range(6):
        image = generate_sample(600 + k, 2 * H, 2 * W).image
        quick = level_check(image)
        full = estimate_alignment(image, quick=False)
        assert quick is not None, k
        assert quick.tilt_deg <= LEVEL_TILT_DEG and quick.confidence >= MIN_CONFIDENCE
        assert not quick.should_rectify and not full.should_rectify  # the same decision
        assert _angle_deg(quick.gravity, full.gravity) < 0.5
        assert estimate_alignment(image).rotation.tolist() == quick.rotation.tolist()  # quick is the default


@pytest.mark.parametrize("tilt_deg", [1.5, 3.0, 10.0])
def test_level_check_refuses_tilted_rooms(tilt_deg: float) -> None:
    rng = np.random.default_rng(int(10 * tilt_deg))
    for k in range(4):
        rot = gravity_to_rotation(_gravity(tilt_deg, rng.uniform(0, 2 * np.pi)))
        tilted = rectify_panorama(generate_sample(700 + k, 2 * H, 2 * W).image, rot.T)
        assert level_check(tilted) is None, (tilt_deg, k)


def test_level_check_refuses_images_without_lines() -> None:
    assert level_check(np.zeros((H, W, 3), np.uint8)) is None
    assert level_check(np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)) is None
