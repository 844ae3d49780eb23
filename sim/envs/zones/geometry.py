"""The zones arena's layout: a square with a zone in the middle of each side, the hazard (a
disc) in the centre, home (a disc) in the south-west corner and a beacon in another corner.

Coordinates are arena units with ``x`` growing east and ``y`` growing north (a map, north up);
pictures flip ``y``. Every area tests its points with the same few float operations, written
once here for arrays, so a robot's membership never depends on the executor that asks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

SIDE = 200.0
"""The arena is ``[0, SIDE] x [0, SIDE]``."""
DIAGONAL = float(np.hypot(SIDE, SIDE))
CELL = 10.0
"""Side of a coverage cell: the arena is a ``GRID x GRID`` grid of cells."""
GRID = int(SIDE // CELL)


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

    def contains(self, x: FloatArray, y: FloatArray) -> BoolArray:
        out: BoolArray = (self.x0 <= x) & (x < self.x1) & (self.y0 <= y) & (y < self.y1)
        return out


@dataclass(frozen=True)
class Disc:
    """A disc; a point is inside when its squared distance to the centre is below ``r * r``."""

    cx: float
    cy: float
    r: float

    def __post_init__(self) -> None:
        if not self.r > 0:
            raise ValueError(f"empty disc {self}")

    @property
    def centre(self) -> tuple[float, float]:
        return (self.cx, self.cy)

    def contains(self, x: FloatArray, y: FloatArray) -> BoolArray:
        dx = x - self.cx
        dy = y - self.cy
        out: BoolArray = dx * dx + dy * dy < self.r * self.r
        return out


Area = Rect | Disc

NORTH = Rect(50.0, 160.0, 150.0, 200.0)
SOUTH = Rect(50.0, 0.0, 150.0, 40.0)
EAST = Rect(160.0, 50.0, 200.0, 150.0)
WEST = Rect(0.0, 50.0, 40.0, 150.0)
HOME = Disc(28.0, 28.0, 18.0)
"""The nest, in the south-west corner (touching neither the south nor the west zone)."""
HAZARD = Disc(100.0, 100.0, 24.0)
"""In the centre: the straight way between opposite sides crosses it."""

ZONES: dict[str, Area] = {"north": NORTH, "south": SOUTH, "east": EAST, "west": WEST}
AREAS: dict[str, Area] = {**ZONES, "home": HOME, "hazard": HAZARD}
"""Every named area, in the order of the robots' area bits."""
AREA_NAMES = tuple(AREAS)

_RECTS = np.array([[a.x0, a.y0, a.x1, a.y1] for a in AREAS.values() if isinstance(a, Rect)])
_DISCS = np.array([[a.cx, a.cy, a.r * a.r] for a in AREAS.values() if isinstance(a, Disc)])
assert all(isinstance(a, Rect) for a in list(AREAS.values())[: len(_RECTS)])


def area_flags(x: FloatArray, y: FloatArray) -> BoolArray:
    """``(len(AREAS), n)``: each point's membership of every area, in ``AREA_NAMES`` order;
    the same comparisons as each area's :meth:`~Rect.contains`, a few calls for all of them."""
    r = _RECTS[:, :, None]
    rects = (r[:, 0] <= x) & (x < r[:, 2]) & (r[:, 1] <= y) & (y < r[:, 3])
    d = _DISCS[:, :, None]
    dx = x - d[:, 0]
    dy = y - d[:, 1]
    discs = dx * dx + dy * dy < d[:, 2]
    out: BoolArray = np.concatenate([rects, discs])
    return out


BEACON_BOXES = (
    Rect(160.0, 10.0, 190.0, 40.0),
    Rect(10.0, 160.0, 40.0, 190.0),
    Rect(160.0, 160.0, 190.0, 190.0),
)
"""The beacon stands in one of the three corners home leaves free, drawn per episode."""


def cell_centres() -> tuple[FloatArray, FloatArray]:
    """The x and y of every coverage cell's centre, flattened (cell ``ix * GRID + iy``)."""
    c = (np.arange(GRID) + 0.5) * CELL
    xs, ys = np.meshgrid(c, c, indexing="ij")
    return xs.reshape(-1), ys.reshape(-1)


def cells_of(area: Area) -> BoolArray:
    """The cells whose centre lies in ``area`` (a zone's cells for its coverage)."""
    xs, ys = cell_centres()
    return area.contains(xs, ys)


def cell_index(x: FloatArray, y: FloatArray) -> npt.NDArray[np.intp]:
    """The coverage cell of each point (points on the far walls count in the last cell)."""
    ix = np.minimum((x // CELL).astype(np.intp), GRID - 1)
    iy = np.minimum((y // CELL).astype(np.intp), GRID - 1)
    out: npt.NDArray[np.intp] = ix * GRID + iy
    return out
