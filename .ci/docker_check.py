"""Check the answers that the running image gave to ``POST /layout`` (run by ``.ci/docker``).

Runs inside the image (its shapely), on answers saved by the host:

    python docker_check.py LABEL.json ANSWERS_DIR

Every answer must hold a simple floor polygon of at least three corners whose shoelace area is
its ``area_m2``; the answer named like the label (the shipped example room) must also overlap the
label's exact polygon (IoU at least the bundled-model test's floor, 0.82) and height.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from shapely.geometry import Polygon

MIN_EXAMPLE_IOU = 0.82
"""As tests/test_bundled_model.py: the bundled model measured 0.889 on the example room."""


def shoelace(points: list[list[float]]) -> float:
    """The area of a simple polygon from its vertices, by the shoelace formula."""
    pairs = zip(points, points[1:] + points[:1])
    return abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in pairs)) / 2


def check_answer(answer: dict) -> list[str]:
    """What is wrong with one layout answer (empty when nothing is)."""
    polygon = answer.get("floor_polygon") or []
    if len(polygon) < 3 or not Polygon(polygon).is_valid:
        return [f"no simple floor polygon: {polygon}"]
    problems = []
    if answer["num_corners"] != len(polygon):
        problems.append(f"num_corners {answer['num_corners']} != {len(polygon)} vertices")
    if abs(shoelace(polygon) - answer["area_m2"]) > 1e-3 * max(1.0, answer["area_m2"]):
        problems.append(f"area_m2 {answer['area_m2']} != shoelace {shoelace(polygon):.4f}")
    return problems


def check_example(answer: dict, label: dict) -> list[str]:
    """What is wrong with the answer for the example room, against its exact label."""
    predicted, truth = Polygon(answer["floor_polygon"]), Polygon(label["floor_polygon"])
    iou = predicted.intersection(truth).area / predicted.union(truth).area
    print(f"example room: IoU {iou:.3f}, height {answer['layout_height']:.2f} m (label {label['layout_height']:.2f} m)")
    problems = [] if iou >= MIN_EXAMPLE_IOU else [f"IoU {iou:.3f} < {MIN_EXAMPLE_IOU}"]
    if abs(answer["layout_height"] - label["layout_height"]) > 0.1 * label["layout_height"]:
        problems.append(f"layout_height {answer['layout_height']} not within 10% of {label['layout_height']}")
    return problems


def main(label_path: Path, answers: Path) -> int:
    label = json.loads(label_path.read_text())
    paths = sorted(answers.glob("*.json"))
    if not any(path.stem == label_path.stem for path in paths):
        print(f"no answer for {label_path.stem} in {answers}", file=sys.stderr)
        return 1
    failed = False
    for path in paths:
        answer = json.loads(path.read_text())
        problems = check_answer(answer)
        if not problems and path.stem == label_path.stem:
            problems = check_example(answer, label)
        print(f"{path.stem}: {answer.get('num_corners')} corners, {answer.get('area_m2')} m²", *problems, sep="\n  ")
        failed = failed or bool(problems)
    return 1 if failed else 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
