"""Motion modes: where a robot wants to go, given its sticky mode (set by StateActions).

* seek the base, the storage or the construction: a straight line to that area's centre;
* seek the source: toward the light, with noise (phototaxis);
* seek the waste: away from the light, with noise (anti-phototaxis). The light sits on the
  source–waste axis and the waste is the darkest spot of the arena, so a robot turning its back
  to the light heads for the waste's centre (a plain "away from the light" ray from the base
  would end in a corner below the waste);
* random walk: a new heading every :data:`WALK_PERIOD` steps, biased toward the arena centre;
* freeze: stop (the initial mode: robots do not move until a StateAction moves them).

Randomness comes from per-simulation tables drawn from the simulation's own
``numpy.random.Generator`` (:class:`NoiseTables`), indexed by step and robot, so a robot's noise
never depends on the order in which robots or simulations are processed.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
import numpy.typing as npt

from .geometry import BASE, CONSTRUCTION, INTERIOR, LIGHT, STORAGE, WASTE

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int8]

WALK_PERIOD = 20
"""Steps between two random-walk headings."""
NOISE = 0.35
"""Standard deviation (radians) of the heading noise of photo- and anti-phototaxis."""
WALK_BIAS = 0.6
"""Weight of the pull toward the arena centre in a new random-walk heading."""
CHUNK = 256
"""Steps of noise drawn at a time."""


class Mode(IntEnum):
    FREEZE = 0
    BASE = 1
    STORAGE = 2
    CONSTRUCTION = 3
    SOURCE = 4
    WASTE = 5
    WALK = 6


STATE_MODES: dict[str, Mode] = {
    "state_seek_base_area": Mode.BASE,
    "state_seek_storage_area": Mode.STORAGE,
    "state_seek_construction_area": Mode.CONSTRUCTION,
    "state_seek_source_area": Mode.SOURCE,
    "state_seek_waste_area": Mode.WASTE,
    "state_random_walk": Mode.WALK,
    "state_movement_freeze": Mode.FREEZE,
}
"""StateAction primitive → the motion mode it sets."""


N_MODES = len(Mode)
_TARGET = np.zeros(N_MODES, dtype=np.complex128)
for _mode, (_x, _y) in (
    (Mode.BASE, BASE.centre),
    (Mode.STORAGE, STORAGE.centre),
    (Mode.CONSTRUCTION, CONSTRUCTION.centre),
    (Mode.SOURCE, LIGHT),
    (Mode.WASTE, WASTE.centre),
):
    _TARGET[_mode] = complex(_x, _y)
_MOVES = np.ones(N_MODES)
_MOVES[Mode.FREEZE] = 0.0
_NOISY = np.zeros(N_MODES, dtype=bool)
_NOISY[[Mode.SOURCE, Mode.WASTE]] = True
_CENTRE = complex(*INTERIOR.centre)
_HALF = np.array(INTERIOR.size) / 2


class NoiseTables:
    """Per-simulation random numbers by step, rows of length R: ``turn(t)`` rotates a heading
    by a normal angle (``NOISE`` radians, as a complex unit), ``uniform(t)`` is in [0, 1).

    Drawn chunk by chunk (:data:`CHUNK` steps), always in the same order, from each
    simulation's own generator, so a robot's noise depends only on its simulation's seed.
    """

    def __init__(self, rngs: list[np.random.Generator], n_robots: int) -> None:
        self.rngs = rngs
        self.n_robots = n_robots
        self._turn: list[npt.NDArray[np.complex128]] = []
        self._uniform: list[FloatArray] = []

    def _draw(self) -> None:
        n = self.n_robots
        normal = np.concatenate([rng.standard_normal((CHUNK, n)) for rng in self.rngs], axis=1)
        uniform = np.concatenate([rng.random((CHUNK, n)) for rng in self.rngs], axis=1)
        angle = NOISE * normal
        turn = np.empty(angle.shape, dtype=np.complex128)
        turn.real = np.cos(angle)
        turn.imag = np.sin(angle)
        self._turn.append(turn)
        self._uniform.append(uniform)

    def turn(self, t: int) -> npt.NDArray[np.complex128]:
        while t // CHUNK >= len(self._turn):
            self._draw()
        row: npt.NDArray[np.complex128] = self._turn[t // CHUNK][t % CHUNK]
        return row

    def uniform(self, t: int) -> FloatArray:
        while t // CHUNK >= len(self._uniform):
            self._draw()
        row: FloatArray = self._uniform[t // CHUNK][t % CHUNK]
        return row


class Motion:
    """Turns modes into velocities; keeps the random walk's heading and when it next turns.

    Positions and velocities are complex numbers (x + iy): the pymunk buffers' (x, y) float
    pairs viewed as complex128. What depends on the modes alone is recomputed only when a mode
    changed, so a step is about a dozen numpy calls.
    """

    def __init__(self, n: int, speed: float, noise: NoiseTables) -> None:
        self.speed = float(speed)
        self._speeds = _MOVES * self.speed
        self.noise = noise
        self.heading = np.zeros(n, dtype=np.complex128)
        """per robot: its random-walk velocity (heading × speed)"""
        self.next_turn = np.zeros(n, dtype=np.int64)
        self.mode = np.zeros(n, dtype=np.int8)
        self.vel = np.zeros((n, 2))
        self._vel_z = self.vel.view(np.complex128).reshape(-1)
        self._set_modes(self.mode, 0)

    def _set_modes(self, mode: IntArray, t: int) -> None:
        walk = mode == Mode.WALK
        entered = walk & (self.mode != Mode.WALK)
        self.next_turn[entered] = t  # a robot that starts walking picks a heading at once
        self.mode = mode.copy()
        self._target = _TARGET[mode]
        self._spd = self._speeds[mode]
        self._noisy = _NOISY[mode]
        self._any_noisy = bool(self._noisy.any())
        self._walk = walk
        self._any_walk = bool(walk.any())
        self._next_due = int(self.next_turn[walk].min()) if self._any_walk else 0
        self._moving = bool(mode.any())

    def velocities(
        self, mode: IntArray, pos: FloatArray, t: int, *, changed: bool = True
    ) -> FloatArray:
        """The velocity every robot wants at step ``t`` (px/step), shape (R, 2).

        ``changed=False`` promises that ``mode`` equals the previous call's.
        """
        if changed:
            self._set_modes(mode, t)
        if not self._moving:
            self.vel[:] = 0.0
            return self.vel
        z = pos.view(np.complex128).reshape(-1)
        d = self._target - z
        # seeking: full speed, slowing down onto the target; freeze: no speed
        v = d * np.minimum(self._spd / np.maximum(np.abs(d), 1e-12), 1.0)
        if self._any_noisy:
            v *= np.where(self._noisy, self.noise.turn(t), 1.0)
        if self._any_walk:
            if t >= self._next_due:
                due = self._walk & (self.next_turn <= t)
                zd = z[due]
                pull = (_CENTRE - zd) * WALK_BIAS
                pull = pull.real / _HALF[0] + 1j * pull.imag / _HALF[1]
                h = np.exp(2j * np.pi * self.noise.uniform(t)[due]) + pull
                self.heading[due] = h * (self.speed / np.maximum(np.abs(h), 1e-12))
                self.next_turn[due] = t + WALK_PERIOD
                self._next_due = int(self.next_turn[self._walk].min())
            v = np.where(self._walk, self.heading, v)
        self._vel_z[:] = v
        return self.vel
