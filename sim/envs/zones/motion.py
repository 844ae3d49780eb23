"""Motion modes: the heading and speed a robot wants this step, given its sticky mode.

Headings are unit complex numbers (``x + iy``, east and north). Every mode moves at the robot's
``speed`` unless said otherwise:

* ``STOP`` (the initial mode): stand still, heading kept;
* seek a zone or home: straight for the area's centre, slowing down onto it;
* seek the beacon: straight for the beacon, slowing down onto it, while it is visible
  (within :data:`BEACON_RANGE`); keep the heading otherwise;
* toward the neighbours: for the centroid of the robots within :data:`SENSE_RADIUS`, slowing
  down onto it; keep the heading when none is in range;
* away from the neighbours: straight away from that centroid; stand still when none is in range;
* align: the mean heading of the robot and its neighbours in range (its own when alone);
* follow the wall: clockwise on the map along the nearest wall (within :data:`WALL_MARGIN`);
  in a corner along the next wall clockwise; far from every wall, straight for the nearest;
* random walk: a new uniform heading every :data:`WALK_PERIOD` steps (at once on entering);
* flee the hazard: away from the hazard's centre turned by :data:`FLEE_TURN` toward the current
  heading's side, so a robot skirts the hazard rather than bouncing off it.

A robot that hits a wall is held inside and its heading is mirrored off the wall.
Randomness comes from per-simulation tables drawn from each simulation's own generator
(:class:`NoiseTables`), indexed by step and robot. :func:`steer` computes every robot's heading
and speed for a step of a :class:`~.world.ZonesWorld`.
"""

from __future__ import annotations

from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .geometry import EAST, HAZARD, HOME, NORTH, SIDE, SOUTH, WEST

if TYPE_CHECKING:
    from .world import ZonesWorld

FloatArray = npt.NDArray[np.float64]
ComplexArray = npt.NDArray[np.complex128]
IndexArray = npt.NDArray[np.intp]

NEAR_RADIUS = 8.0
"""``is_neighbour_near``: another robot's centre within this distance."""
SENSE_RADIUS = 40.0
"""Neighbours are the robots within this distance (``is_alone``, the neighbour motions)."""
BEACON_RANGE = 100.0
"""The beacon is visible within this distance."""
BEACON_NEAR = 15.0
"""``is_at_beacon`` and the ``share_near_beacon`` metric: within this distance of the beacon."""
HAZARD_MARGIN = 10.0
"""``is_near_hazard``: within this distance of the hazard's edge (or inside it)."""
LOOKAHEAD = 15.0
"""``is_hazard_ahead`` / ``is_wall_ahead`` look this far along the heading."""
WALL_MARGIN = 4.0
"""A wall-follower within this distance of a wall (beyond its radius) runs along it."""
MOVE_WINDOW = 10
"""Steps over which a robot's motion counts for the ``moving_share`` metric (a robot jostling
in a crowd goes nowhere over them)."""
WALK_PERIOD = 20
"""Steps between two random-walk headings."""
FLEE_TURN = np.pi / 3
"""How far fleeing turns from straight away from the hazard (radians)."""
CHUNK = 256
"""Steps of noise drawn at a time."""


class Mode(IntEnum):
    STOP = 0
    NORTH = 1
    SOUTH = 2
    EAST = 3
    WEST = 4
    HOME = 5
    BEACON = 6
    TOWARD = 7
    AWAY = 8
    ALIGN = 9
    WALL = 10
    WALK = 11
    FLEE = 12


N_MODES = len(Mode)

STATE_MODES: dict[str, Mode] = {
    "state_seek_north_zone": Mode.NORTH,
    "state_seek_south_zone": Mode.SOUTH,
    "state_seek_east_zone": Mode.EAST,
    "state_seek_west_zone": Mode.WEST,
    "state_seek_home": Mode.HOME,
    "state_seek_beacon": Mode.BEACON,
    "state_move_toward_neighbours": Mode.TOWARD,
    "state_move_away_from_neighbours": Mode.AWAY,
    "state_align_with_neighbours": Mode.ALIGN,
    "state_follow_wall": Mode.WALL,
    "state_random_walk": Mode.WALK,
    "state_flee_hazard": Mode.FLEE,
}
"""StateAction primitive → the motion mode it sets."""

SEEK_TARGETS: dict[Mode, complex] = {
    Mode.NORTH: complex(*NORTH.centre),
    Mode.SOUTH: complex(*SOUTH.centre),
    Mode.EAST: complex(*EAST.centre),
    Mode.WEST: complex(*WEST.centre),
    Mode.HOME: complex(*HOME.centre),
}
TARGET = np.zeros(N_MODES, dtype=np.complex128)
for _mode, _target in SEEK_TARGETS.items():
    TARGET[_mode] = _target
IS_SEEK = np.zeros(N_MODES, dtype=bool)
IS_SEEK[list(SEEK_TARGETS)] = True
NEEDS_NEIGHBOURS = np.zeros(N_MODES, dtype=bool)
NEEDS_NEIGHBOURS[[Mode.TOWARD, Mode.AWAY, Mode.ALIGN]] = True

# the walls in clockwise order (north, east, south, west): the way along each, the way to it
WALL_TANGENT = np.array([1.0, -1j, -1.0, 1j], dtype=np.complex128)
WALL_NORMAL = np.array([1j, 1.0, -1j, -1.0], dtype=np.complex128)
FLEE_ROTATION = np.array([np.exp(-1j * FLEE_TURN), np.exp(1j * FLEE_TURN)])
HAZARD_Z = complex(*HAZARD.centre)


class NoiseTables:
    """Per-simulation random numbers by step, rows of length R: ``uniform(t)`` in [0, 1).

    Drawn chunk by chunk (:data:`CHUNK` steps), always in the same order, from each
    simulation's own generator, so a robot's noise depends only on its simulation's seed.
    """

    def __init__(self, rngs: list[np.random.Generator], n_robots: int) -> None:
        self.rngs = rngs
        self.n_robots = n_robots
        self._uniform: list[FloatArray] = []

    def uniform(self, t: int) -> FloatArray:
        while t // CHUNK >= len(self._uniform):
            n = self.n_robots
            self._uniform.append(
                np.concatenate([rng.random((CHUNK, n)) for rng in self.rngs], axis=1)
            )
        row: FloatArray = self._uniform[t // CHUNK][t % CHUNK]
        return row


def unit(v: ComplexArray, fallback: ComplexArray) -> tuple[ComplexArray, FloatArray]:
    """``v / |v|`` (``fallback`` where ``v`` is about zero) and ``|v|``."""
    size = np.abs(v)
    ok = size > 1e-12
    out: ComplexArray = np.where(ok, v / np.where(ok, size, 1.0), fallback)
    return out, size


def wall_heading(z: ComplexArray, radius: float, side: float) -> ComplexArray:
    """The wall-follower's heading at each position (see the module docstring)."""
    x, y = z.real, z.imag
    dist = np.stack([side - radius - y, side - radius - x, y - radius, x - radius], axis=1)
    near = dist <= WALL_MARGIN
    corner = near & np.roll(near, 1, axis=1)  # this wall and the one before it clockwise
    along = np.where(corner.any(axis=1), corner.argmax(axis=1), near.argmax(axis=1))
    out: ComplexArray = np.where(
        near.any(axis=1), WALL_TANGENT[along], WALL_NORMAL[dist.argmin(axis=1)]
    )
    return out


def regroup(w: ZonesWorld) -> None:
    """Robots by mode, recomputed when a mode changed; a robot that starts walking picks a
    heading at once."""
    mode = w.mode
    walking = mode == Mode.WALK
    w.walk_next[walking & ~w.walking] = w.t
    w.walking = walking
    seek = np.flatnonzero(IS_SEEK[mode])
    w.seek_group = (seek, TARGET[mode[seek]]) if seek.size else None
    present = np.bincount(mode, minlength=N_MODES)
    w.mode_groups = [
        (k, np.flatnonzero(mode == k))
        for k in (Mode.BEACON, Mode.TOWARD, Mode.AWAY, Mode.ALIGN, Mode.WALL, Mode.WALK)
        if present[k]
    ]
    if present[Mode.FLEE]:
        w.mode_groups.append((Mode.FLEE, np.flatnonzero(mode == Mode.FLEE)))
    w.mode_changed = False


def steer(w: ZonesWorld) -> tuple[ComplexArray, FloatArray]:
    """Every robot's heading and speed for this step (see the module docstring)."""
    if w.mode_changed:
        regroup(w)
    z, h, v = w.z, w.h, w.speed
    heading = h.copy()
    speed = np.zeros(w.R)
    if w.seek_group is not None:
        idx, target = w.seek_group
        u, size = unit(target - z[idx], h[idx])
        heading[idx] = u
        speed[idx] = np.minimum(v, size)
    for k, idx in w.mode_groups:
        if k == Mode.WALK:
            due = idx[w.walk_next[idx] <= w.t]
            if due.size:
                heading[due] = np.exp(2j * np.pi * w.noise.uniform(w.t)[due])
                w.walk_next[due] = w.t + WALK_PERIOD
            speed[idx] = v
        elif k == Mode.WALL:
            heading[idx] = wall_heading(z[idx], w.robot_radius, SIDE)
            speed[idx] = v
        elif k == Mode.FLEE:
            away, _ = unit(z[idx] - HAZARD_Z, h[idx])
            hi = h[idx]
            side = (away.real * hi.imag - away.imag * hi.real >= 0).astype(np.intp)
            heading[idx] = away * FLEE_ROTATION[side]
            speed[idx] = v
        elif k == Mode.BEACON:
            d = w.beacon[w.sim_of_robot[idx]] - z[idx]
            seen = d.real * d.real + d.imag * d.imag <= BEACON_RANGE * BEACON_RANGE
            u, size = unit(d, h[idx])
            heading[idx] = np.where(seen, u, h[idx])
            speed[idx] = np.where(seen, np.minimum(v, size), v)
        else:
            heading[idx], speed[idx] = _flock(w, k, idx)
    return heading, speed


def _flock(w: ZonesWorld, k: int, idx: IndexArray) -> tuple[ComplexArray, FloatArray]:
    """Toward / away from the neighbours' centroid, or their mean heading."""
    d, d2 = w.offsets()
    n = w.agents
    rows = idx // n * n  # the first robot of each one's simulation
    seen = (d2 <= SENSE_RADIUS * SENSE_RADIUS).reshape(w.R, n)[idx]
    hi = w.h[idx]
    v = w.speed
    if k == Mode.ALIGN:
        mates = w.h[rows[:, None] + np.arange(n)[None, :]]
        u, _ = unit(hi + (seen * mates).sum(axis=1), hi)
        return u, np.full(idx.size, v)
    count = seen.sum(axis=1)
    any_seen = count > 0
    offset = (seen * d.reshape(w.R, n)[idx]).sum(axis=1) / np.maximum(count, 1)
    if k == Mode.TOWARD:
        u, size = unit(offset, hi)
        return np.where(any_seen, u, hi), np.where(any_seen, np.minimum(v, size), v)
    u, _ = unit(-offset, hi)
    return np.where(any_seen, u, hi), np.where(any_seen, v, 0.0)
