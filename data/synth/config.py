"""Every random range of the synthetic room generator, in one frozen dataclass.

Lengths are metres, angles radians, probabilities in [0, 1]. A sample is a pure function of
``(seed, height, width, SynthConfig, GENERATOR_VERSION)``; the config is stored next to each
written sample so it can be re-rendered.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Union

from seg2reg.service.core.errors import InvalidParameterError

GENERATOR_VERSION = "3"
"""Bumped whenever the same (seed, size, config) would render a different sample (2: wall decor, curtains,
rugs; 3: corridor-like narrow rooms, more and wider open-plan openings, deeper and brighter spaces beyond
doorways whose back wall carries the room's own wall pattern). Fixes that only redraw rooms that were
unusable keep the version: since 3 a room too small to chamfer (the generator raised) and a pinched room
(walls meeting, about 1 seed in 1,200) are drawn differently; no test, validation, calibration or
example seed of the project is among them. Settings added later keep it too when their default renders
what version 3 did (``adjacent_room_probability``,
``adjacent_floor_probability``, ``adjacent_wall_probability``, ``hallway_probability``,
``closet_probability``)."""

Range = tuple[float, float]


@dataclass(frozen=True)
class SynthConfig:
    """Ranges of the room, camera, appearance and photo effects.

    Attributes:
        ceiling_height_m: floor-to-ceiling height range.
        camera_height_m: camera-above-floor range.
        room_scale_m: log-uniform range of the room's longer side.
        shape_weights: relative frequency of (cuboid, L/T/U, general Manhattan, non-Manhattan).
        max_corners: most polygon corners a room may have (≥ 4).
        camera_wall_margin_m: the camera is at least this far from every wall.
        doors_per_room, windows_per_room, lights_per_room, furniture_per_room: count ranges.
        open_doorway_probability: a door is an open doorway showing the space beyond.
        adjacent_room_probability: a doorway or open-plan opening shows a room behind it, with side
            walls, a back wall and corners (``adjacent.AdjacentRoom``), instead of a shell at a
            constant depth past the wall. 0 (the default) renders exactly what generator 3 did.
        adjacent_floor_probability: a scene with rooms behind its openings gives them a floor of
            their own material (``adjacent.BeyondSurfaces``) instead of the room's floor running on.
        adjacent_wall_probability: likewise, walls of their own material instead of the room's.
            Both default to 0, which draws nothing and renders what generator 3 did.
        hallway_probability: the scene is a door-lined hallway (``special_rooms``: a corridor box
            with 4–9 doors and doorways) instead of a room of ``shape_weights``.
        closet_probability: the scene is a walk-in closet (``special_rooms``: a small box with
            one door, its other walls lined with shelving and hanging clothes). The two are
            exclusive (their sum is at most 1) and default to 0, which draws nothing.
        plain_closet_probability: a closet scene is a plain closet as real tours have them
            (``special_rooms``: one opening across most of a wall, plain white walls without
            decor, white wire shelving). Drawn only in closet scenes; 0, the default, draws nothing.
        sliding_closet_probability: a plain closet's longest wall is all opening, its sliding door
            leaves stacked at one end (``special_rooms.sliding_closet_openings``). Drawn only in
            plain closets; 0, the default, draws nothing.
        night_probability: windows are dark and only the ceiling lights shine.
        sun_probability: a daylight scene has sunlight patches below its windows.
        nadir_blob_probability: a dark blurred tripod blob covers the bottom rows.
        black_band_probability: the pano is cropped, with black bands at the top or bottom.
        exposure_ev: exposure error range around auto-exposure, in stops.
        white_balance_jitter: per-channel gain jitter (fraction).
        noise_sigma: range of the sensor noise standard deviation (fraction of full scale).
        blur_sigma_px: range of the Gaussian blur sigma at 512 rows (scaled with the height).
        jpeg_quality: JPEG quality range applied to the rendered photo.
        vignetting: strength range of the brightness fall-off toward the image's top and bottom.
        wall_decor_per_room: count range of pictures, mirrors, TVs, switches and outlets.
        curtain_probability: a window has curtains beside it.
        rug_probability: the floor has rugs (then ``rugs_per_room`` of them, at least 1).
        rugs_per_room: count range of rugs in a room that has rugs.
        furniture: render furniture boxes and cylinders.
        decor: paint wall decor, curtains and rugs (they never change the layout labels).
        camera_effects: apply exposure error, white balance, noise, blur, JPEG, vignetting.
        include_surface_labels: put the rendered (H, W) uint8 surface labels
            (``layout_maps`` CEILING/WALL/FLOOR) in ``LayoutSample.extra["surface_labels"]``.
    """

    ceiling_height_m: Range = (2.2, 3.6)
    camera_height_m: Range = (1.0, 1.8)
    room_scale_m: Range = (1.4, 11.0)
    shape_weights: tuple[float, float, float, float] = (0.22, 0.22, 0.34, 0.22)
    max_corners: int = 20
    camera_wall_margin_m: float = 0.3
    doors_per_room: tuple[int, int] = (0, 4)
    windows_per_room: tuple[int, int] = (0, 4)
    lights_per_room: tuple[int, int] = (0, 4)
    furniture_per_room: tuple[int, int] = (0, 9)
    open_doorway_probability: float = 0.45
    adjacent_room_probability: float = 0.0
    adjacent_floor_probability: float = 0.0
    adjacent_wall_probability: float = 0.0
    hallway_probability: float = 0.0
    closet_probability: float = 0.0
    plain_closet_probability: float = 0.0
    sliding_closet_probability: float = 0.0
    night_probability: float = 0.12
    sun_probability: float = 0.45
    nadir_blob_probability: float = 0.6
    black_band_probability: float = 0.06
    exposure_ev: Range = (-0.7, 0.5)
    white_balance_jitter: float = 0.08
    noise_sigma: Range = (0.002, 0.012)
    blur_sigma_px: Range = (0.0, 1.2)
    jpeg_quality: tuple[int, int] = (45, 95)
    vignetting: Range = (0.0, 0.25)
    wall_decor_per_room: tuple[int, int] = (0, 5)
    curtain_probability: float = 0.4
    rug_probability: float = 0.5
    rugs_per_room: tuple[int, int] = (0, 2)
    furniture: bool = True
    decor: bool = True
    camera_effects: bool = True
    include_surface_labels: bool = False

    def __post_init__(self) -> None:
        for name in ("ceiling_height_m", "camera_height_m", "room_scale_m"):
            low, high = getattr(self, name)
            if not 0 < low <= high:
                raise InvalidParameterError(f"SynthConfig.{name} must be 0 < low ≤ high, got {(low, high)}")
        if self.camera_height_m[1] >= self.ceiling_height_m[0]:
            raise InvalidParameterError("SynthConfig: the camera must stay below the lowest ceiling")
        for name in (
            "doors_per_room",
            "windows_per_room",
            "lights_per_room",
            "furniture_per_room",
            "jpeg_quality",
            "wall_decor_per_room",
            "rugs_per_room",
            "exposure_ev",
            "noise_sigma",
            "blur_sigma_px",
            "vignetting",
        ):
            low, high = getattr(self, name)
            if low > high or (name != "exposure_ev" and low < 0):
                raise InvalidParameterError(f"SynthConfig.{name} must be a range low ≤ high (≥ 0), got {(low, high)}")
        for name in (
            "open_doorway_probability",
            "adjacent_room_probability",
            "adjacent_floor_probability",
            "adjacent_wall_probability",
            "plain_closet_probability",
            "sliding_closet_probability",
            "night_probability",
            "sun_probability",
            "nadir_blob_probability",
            "black_band_probability",
            "curtain_probability",
            "rug_probability",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InvalidParameterError(f"SynthConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.hallway_probability + self.closet_probability > 1.0:
            raise InvalidParameterError("SynthConfig: hallway_probability + closet_probability must be at most 1")
        if self.max_corners < 4:
            raise InvalidParameterError(f"SynthConfig.max_corners must be ≥ 4, got {self.max_corners}")
        if len(self.shape_weights) != 4 or min(self.shape_weights) < 0 or sum(self.shape_weights) <= 0:
            raise InvalidParameterError("SynthConfig.shape_weights must be 4 non-negative weights, not all 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "SynthConfig":
        """Inverse of ``to_dict``; unknown keys raise ``InvalidParameterError``."""
        known = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise InvalidParameterError(f"SynthConfig: unknown keys {unknown}")
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        return cls(**converted)


def load_synth_config(path: Union[str, Path]) -> SynthConfig:
    """A ``SynthConfig`` from a YAML (or JSON) file mapping field names to values; absent fields keep their defaults.

    Raises:
        InvalidParameterError: the file is not YAML, not a mapping, or has unknown keys or bad
            values; the message names the file.
    """
    import yaml

    try:
        values = yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as exc:
        raise InvalidParameterError(f"{path}: not a YAML file: {exc}") from exc
    if not isinstance(values, (dict, type(None))):
        raise InvalidParameterError(f"{path}: must map SynthConfig field names to values")
    try:
        return SynthConfig.from_dict(values or {})
    except InvalidParameterError as exc:
        raise InvalidParameterError(f"{path}: {exc.message}") from exc
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(f"{path}: bad SynthConfig value: {exc}") from exc
