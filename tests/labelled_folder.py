"""A folder of labelled panoramas as ``seg2reg finetune`` reads it: painted rooms, one subfolder (one
room group) each, with the exact layout as an edited seg2reg layout JSON."""

from __future__ import annotations

import json
from pathlib import Path

import cv2

from seg2reg.data.painted import PaintedRooms


def write_labelled_folder(root: Path, n: int = 4) -> Path:
    """``root/room<i>/pano.png`` + ``pano.json`` for ``n`` painted rooms at 64×128; returns ``root``."""
    for index, sample in enumerate(PaintedRooms(n, seed=11, height=64)):
        room = root / f"room{index}"
        room.mkdir(parents=True)
        cv2.imwrite(str(room / "pano.png"), sample.image[..., ::-1])
        document = {
            "floor_polygon": sample.floor_polygon.tolist(),
            "layout_height": sample.layout_height,
            "camera_height": 1.6,
            "source": "edited",
        }
        (room / "pano.json").write_text(json.dumps(document))
    return root
