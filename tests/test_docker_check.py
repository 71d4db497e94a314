"""``.ci/docker_check.py``, the check of the running image's answers, flags what it must."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPEC = importlib.util.spec_from_file_location("docker_check", ROOT / ".ci" / "docker_check.py")
docker_check = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(docker_check)

L_ROOM = [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [1.0, 2.0], [1.0, 3.0], [0.0, 3.0]]
"""An L-shaped room: a 4 × 2 m rectangle and a 1 × 1 m annex, 9 m² by hand."""


def _answer(polygon: list[list[float]], area: float, height: float = 2.5) -> dict:
    return {"floor_polygon": polygon, "num_corners": len(polygon), "area_m2": area, "layout_height": height}


def test_the_shoelace_area_is_that_of_the_room_by_hand() -> None:
    assert docker_check.shoelace(L_ROOM) == pytest.approx(9.0)
    assert docker_check.shoelace(L_ROOM[::-1]) == pytest.approx(9.0)


def test_a_consistent_answer_passes_and_a_wrong_area_or_count_fails() -> None:
    assert docker_check.check_answer(_answer(L_ROOM, 9.0)) == []
    assert len(docker_check.check_answer(_answer(L_ROOM, 9.5))) == 1
    assert len(docker_check.check_answer({**_answer(L_ROOM, 9.0), "num_corners": 5})) == 1
    assert docker_check.check_answer(_answer(L_ROOM[:2], 0.0))
    bow_tie = [[0.0, 0.0], [2.0, 2.0], [2.0, 0.0], [0.0, 2.0]]
    assert docker_check.check_answer(_answer(bow_tie, 0.0))


def test_the_example_room_must_overlap_its_label() -> None:
    label = {"floor_polygon": L_ROOM, "layout_height": 2.5}
    assert docker_check.check_example(_answer(L_ROOM, 9.0), label) == []
    # The 4 × 2 m rectangle alone: IoU 8 / 9 = 0.889 passes; shifted 1 m: overlap 6 / union 12 fails.
    rectangle = [[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]
    assert docker_check.check_example(_answer(rectangle, 8.0), label) == []
    shifted = [[x + 1.0, y] for x, y in L_ROOM]
    assert len(docker_check.check_example(_answer(shifted, 9.0), label)) == 1
    assert len(docker_check.check_example(_answer(L_ROOM, 9.0, height=3.0), label)) == 1


def test_main_fails_without_the_example_answer_and_passes_with_it(tmp_path: Path) -> None:
    label = tmp_path / "room.json"
    label.write_text(json.dumps({"floor_polygon": L_ROOM, "layout_height": 2.5}))
    answers = tmp_path / "answers"
    answers.mkdir()
    (answers / "other.json").write_text(json.dumps(_answer(L_ROOM, 9.0)))
    assert docker_check.main(label, answers) == 1
    (answers / "room.json").write_text(json.dumps(_answer(L_ROOM, 9.0)))
    assert docker_check.main(label, answers) == 0
    (answers / "other.json").write_text(json.dumps(_answer(L_ROOM, 7.0)))
    assert docker_check.main(label, answers) == 1
