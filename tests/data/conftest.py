"""Synthetic rooms for the augmentation tests: hand-made and random, Manhattan and not."""

from __future__ import annotations

import numpy as np
import pytest

from seg2reg.service.core.geometry.polygon import orient_counterclockwise, points_in_polygon

HAND_MADE_ROOMS = {
    # camera off-centre in a 5 × 4 cuboid
    "cuboid": (np.array([[-2.0, -1.5], [3.0, -1.5], [3.0, 2.5], [-2.0, 2.5]]), 3.0),
    # L-shaped: the camera cannot see the far end of the short arm (occluded walls)
    "l_shape": (np.array([[-1.0, -1.0], [5.0, -1.0], [5.0, 1.0], [1.0, 1.0], [1.0, 4.0], [-1.0, 4.0]]), 2.8),
    # angled walls and a 135° bay window
    "bay_window": (
        np.array([[-2.0, -2.0], [2.0, -2.0], [3.0, -1.0], [3.0, 1.0], [2.0, 2.0], [-1.0, 2.5], [-2.5, 0.5]]),
        3.4,
    ),
}


def random_manhattan_room(rng: np.random.Generator) -> np.ndarray:
    """A rectangle with random rectangular notches cut from its corners (4–12 corners), camera inside."""
    while True:
        x0, y0 = -rng.uniform(1.5, 4.0, size=2)
        x1, y1 = rng.uniform(1.5, 4.0, size=2)
        corners = [(x0, y0, 1, 1), (x1, y0, -1, 1), (x1, y1, -1, -1), (x0, y1, 1, -1)]  # CCW, inward signs
        polygon = []
        for k, (cx, cy, sx, sy) in enumerate(corners):
            if rng.random() < 0.5:
                polygon.append((cx, cy))
                continue
            dx, dy = rng.uniform(0.3, 1.2, size=2)
            along_x = k % 2 == 0  # at corners 0 and 2 the incoming edge is vertical
            steps = [(cx, cy + sy * dy), (cx + sx * dx, cy + sy * dy), (cx + sx * dx, cy)]
            if not along_x:
                steps = [(cx + sx * dx, cy), (cx + sx * dx, cy + sy * dy), (cx, cy + sy * dy)]
            polygon.extend(steps)
        polygon = orient_counterclockwise(np.array(polygon))
        if points_in_polygon(np.zeros((1, 2)), polygon)[0]:
            return polygon


def random_star_room(rng: np.random.Generator) -> np.ndarray:
    """A non-Manhattan star-shaped room: 5–9 corners at sorted random angles and radii."""
    while True:
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, size=int(rng.integers(5, 10))))
        gaps = np.diff(np.append(angles, angles[0] + 2.0 * np.pi))
        if gaps.min() > 0.2 and gaps.max() < 0.8 * np.pi:  # distinct corners, camera well inside
            break
    radii = rng.uniform(1.5, 4.0, size=len(angles))
    return orient_counterclockwise(np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1))


@pytest.fixture(scope="session")
def rooms() -> dict[str, tuple[np.ndarray, float]]:
    """name → (floor polygon (K, 2) canonical, layout height): hand-made plus 6 random rooms."""
    rng = np.random.default_rng(20240613)
    result = dict(HAND_MADE_ROOMS)
    for i in range(3):
        result[f"random_manhattan_{i}"] = (random_manhattan_room(rng), float(rng.uniform(2.4, 3.6)))
        result[f"random_star_{i}"] = (random_star_room(rng), float(rng.uniform(2.4, 3.6)))
    return result
