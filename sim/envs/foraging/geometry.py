"""Rectangles and the foraging arena's layout (pixels, y grows downward, 500×500 window).

The numbers are the paper's reference environment (see ``REFERENCE.md``): a walled arena, the
base at the bottom split into storage (left half) and construction (right half), the source with
the light on the left, the waste on the right.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle; a point is inside when ``x0 <= x < x1`` and ``y0 <= y < y1``."""

    x0: float
    y0: float
    x1: float
    y1: float

    def __post_init__(self) -> None:
        if not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(f"empty rectangle {self}")

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def size(self) -> tuple[float, float]:
        return (self.x1 - self.x0, self.y1 - self.y0)

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x < self.x1 and self.y0 <= y < self.y1

    def contains_many(self, xy: FloatArray) -> npt.NDArray[np.bool_]:
        x = xy[..., 0]
        y = xy[..., 1]
        return (x >= self.x0) & (x < self.x1) & (y >= self.y0) & (y < self.y1)


WINDOW = (500, 500)
WALLS = Rect(48, 144, 451, 355)
"""Outer edge of the walls."""
INTERIOR = Rect(57, 154, 442, 345)
"""The free floor inside the walls."""
BASE = Rect(200, 300, 300, 350)
STORAGE = Rect(200, 300, 250, 350)
CONSTRUCTION = Rect(250, 300, 300, 350)
SOURCE = Rect(50, 200, 100, 300)
WASTE = Rect(400, 200, 450, 300)
LIGHT = (75.0, 250.0)
"""The light source, at the source's centre."""
GOOD_SPAWN = Rect(60, 225, 90, 275)
SCRAP_SPAWN = Rect(150, 190, 400, 290)
ROBOT_SPAWN_CENTRE = (250.0, 325.0)
ROBOT_SPAWN_HALF = 10.0

AREAS: dict[str, Rect] = {
    "base": BASE,
    "storage": STORAGE,
    "construction": CONSTRUCTION,
    "source": SOURCE,
    "waste": WASTE,
}
AREA_NAMES = tuple(AREAS)
"""Area condition order: base, storage, construction, source, waste."""
"""The named areas; a robot can be in several at once (base and storage)."""

PLACE_AREAS = ("storage", "construction", "source", "waste")
"""Where a dropped part is *placed* (it stays, counts for that area and is not picked up again).
Codes 1..4 in ``part_area``; 0 is the floor. The base is storage ∪ construction."""
