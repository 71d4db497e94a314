"""The int8 calibration folder is read by the runtime's rules: its image suffixes and its default
2:1 tolerance (``seg2reg.service.runtime.image_io``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from seg2reg.model.quantize import load_calibration_images
from seg2reg.service.core.errors import InvalidParameterError
from seg2reg.service.runtime.image_io import DEFAULT_ASPECT_TOLERANCE


def _write(path: Path, height: int, width: int, seed: int) -> np.ndarray:
    rgb = np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return rgb


def test_the_runtime_aspect_rule_and_suffixes_choose_the_images(tmp_path: Path) -> None:
    assert DEFAULT_ASPECT_TOLERANCE == 0.01  # 2H = 128: a width 128 ± 1.28 passes
    exact = _write(tmp_path / "a_exact.png", 64, 128, 1)
    _write(tmp_path / "b_one_off.png", 64, 129, 2)  # |129 − 128| = 1 ≤ 1.28
    _write(tmp_path / "c_two_off.png", 64, 130, 3)  # 2 > 1.28 (the old 2 % rule took it)
    _write(tmp_path / "d_netpbm.ppm", 32, 64, 4)  # a runtime suffix the old list lacked
    (tmp_path / "e_broken.jpg").write_bytes(b"not a jpeg")
    (tmp_path / "notes.txt").write_text("no image suffix: not even listed")

    found = load_calibration_images(tmp_path, 32, 64)

    assert found.names == ("a_exact.png", "b_one_off.png", "d_netpbm.ppm")
    assert found.skipped == (
        "c_two_off.png: 130×64 is not a 2:1 equirectangular panorama (tolerance 1.0%)",
        "e_broken.jpg: not decodable",
    )
    assert all(image.shape == (32, 64, 3) and image.dtype == np.uint8 for image in found.images)
    # 64×128 → 32×64 with INTER_AREA is the mean of each 2×2 block (rounded half to even by OpenCV)
    blocks = exact.reshape(32, 2, 64, 2, 3).astype(np.float64).mean(axis=(1, 3))
    assert np.abs(found.images[0].astype(np.float64) - blocks).max() <= 0.5


def test_images_beyond_the_limit_are_skipped_by_name(tmp_path: Path) -> None:
    for index in range(3):
        _write(tmp_path / f"room{index}.png", 32, 64, index)
    found = load_calibration_images(tmp_path, 32, 64, limit=2)
    assert found.names == ("room0.png", "room1.png")
    assert found.skipped == ("room2.png: beyond the first 2",)


def test_a_folder_without_a_usable_panorama_is_a_bad_option(tmp_path: Path) -> None:
    _write(tmp_path / "square.png", 64, 64, 0)
    with pytest.raises(InvalidParameterError, match="no usable 2:1 panorama"):
        load_calibration_images(tmp_path, 32, 64)
    with pytest.raises(InvalidParameterError, match="calibration folder not found"):
        load_calibration_images(tmp_path / "missing", 32, 64)
