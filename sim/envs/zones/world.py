"""The zones world: numpy state of a batch of swarm simulations, one tick at a time.

A world holds ``n_sims`` independent simulations of the same configuration, each with its own
``numpy.random.Generator``; robot ``g`` of the batch is robot ``g % agents`` of simulation
``g // agents``. One step is

1. :meth:`ZonesWorld.begin_tick`;
2. every robot ticks its tree, either vectorised (:mod:`~.swarm`, masks over all robots) or
   one robot after another through :class:`~.robot.ZoneRobot` views (the reference);
3. :meth:`end_tick` writes what the vectorised robots chose back to the arrays;
4. :meth:`advance` moves the robots (modes → headings and speeds → pushes apart → walls) and
   counts what the metrics need.

Tick semantics (the same for both executors, so they agree bit for bit):

* robots sense the world as it was at the start of the tick (positions and headings); nothing a
  robot does during the tick changes what any robot senses until the next tick;
* a StateAction sets the robot's sticky motion mode (the last one ticked wins);
* ``stop`` holds the robot still for this step (its mode is kept); ``turn_around`` reverses its
  heading before this step's motion (a mode that steers for a target turns it right back);
* after moving, robots closer than two radii are pushed apart (half the overlap each, one pass),
  then held inside the walls, their heading mirrored off a wall they hit.

The arena, areas and beacon are in :mod:`~.geometry`, the motion modes in :mod:`~.motion`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ...masks import BitPacker
from ...vectorized import Program
from .geometry import AREAS, BEACON_BOXES, GRID, HAZARD, SIDE, area_flags, cell_index
from .motion import (
    BEACON_NEAR,
    BEACON_RANGE,
    HAZARD_MARGIN,
    HAZARD_Z,
    LOOKAHEAD,
    MOVE_WINDOW,
    N_MODES,
    NEAR_RADIUS,
    SENSE_RADIUS,
    Mode,
    NoiseTables,
    steer,
)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
ComplexArray = npt.NDArray[np.complex128]
IndexArray = npt.NDArray[np.intp]

SPAWN_RADIUS = 25.0
"""Robots start in a disc of this radius that keeps clear of the hazard, each outside every
named area."""
_AREA_LIST = tuple(AREAS.values())


@dataclass(frozen=True)
class Frame:
    """What a picture needs of one simulation at one step."""

    step: int
    robots: FloatArray
    """(N, 2) positions (x east, y north)"""
    headings: FloatArray
    """(N, 2) unit headings"""
    modes: npt.NDArray[np.int8]
    beacon: tuple[float, float]
    robot_radius: float


class ZonesWorld:
    """``n_sims`` simulations of ``agents`` robots each (see the module docstring)."""

    def __init__(
        self,
        rngs: Sequence[np.random.Generator],
        *,
        agents: int = 15,
        speed: float = 1.0,
        robot_radius: float = 2.0,
    ) -> None:
        if agents < 1:
            raise ValueError("need at least one robot")
        self.rngs = list(rngs)
        self.n_sims = B = len(self.rngs)
        self.agents = N = int(agents)
        self.R = R = B * N
        self.speed = float(speed)
        self.robot_radius = float(robot_radius)
        self.packer = BitPacker(R)
        self.sim_of_robot = np.repeat(np.arange(B), N)
        self.t = 0

        self.z = np.empty(R, dtype=np.complex128)
        """positions, x + iy"""
        self.h = np.empty(R, dtype=np.complex128)
        """unit headings"""
        self.beacon = np.empty(B, dtype=np.complex128)
        for s, rng in enumerate(self.rngs):
            z, h, beacon = self._spawn(rng)
            self.z[s * N : (s + 1) * N] = z
            self.h[s * N : (s + 1) * N] = h
            self.beacon[s] = beacon
        self.mode = np.zeros(R, dtype=np.int8)
        self.brake = np.zeros(R, dtype=bool)
        self.flip = np.zeros(R, dtype=bool)
        self.walk_next = np.zeros(R, dtype=np.int64)
        self.noise = NoiseTables(self.rngs, N)

        self.area_steps = np.zeros((len(AREAS), R), dtype=np.int64)
        self.entered = np.zeros((len(AREAS), R), dtype=bool)
        self.visited = np.zeros((B, GRID * GRID), dtype=bool)
        self.travelled = np.zeros(R)
        self.window_move = np.zeros(R)
        """distance from each robot's position :data:`MOVE_WINDOW` steps ago (or its start)"""
        self._trail = np.repeat(self.z[None, :], MOVE_WINDOW, axis=0)
        self._mark_visits()

        self.executor: Literal["vector", "reference"] = "vector"
        # the robots grouped by mode, which motion.steer keeps (regrouped when a mode changed)
        self.mode_changed = True
        self.walking = np.zeros(R, dtype=bool)
        self.mode_groups: list[tuple[int, IndexArray]] = []
        self.seek_group: tuple[IndexArray, ComplexArray] | None = None
        self._any_brake = False
        self._any_flip = False
        self._mode_masks = [0] * N_MODES
        self._mode_masks[Mode.STOP] = self.packer.full
        self._invalidate()
        self.begin_tick()

    # -- set-up ---------------------------------------------------------------------------

    def _spawn(self, rng: np.random.Generator) -> tuple[ComplexArray, ComplexArray, complex]:
        """Positions in a disc outside every area, headings and the beacon, in a fixed order."""
        n, r = self.agents, self.robot_radius
        out = np.empty(n, dtype=np.complex128)
        for _ in range(1000):
            centre = complex(*(SPAWN_RADIUS + rng.random(2) * (SIDE - 2 * SPAWN_RADIUS)))
            if abs(centre - HAZARD_Z) < HAZARD.r + SPAWN_RADIUS:
                continue
            placed = 0
            for _ in range(40 * n):
                a, d = rng.random(2)
                p = centre + SPAWN_RADIUS * np.sqrt(d) * np.exp(2j * np.pi * a)
                x, y = np.array([p.real]), np.array([p.imag])
                if not (r <= p.real <= SIDE - r and r <= p.imag <= SIDE - r):
                    continue
                if any(area.contains(x, y)[0] for area in _AREA_LIST):
                    continue
                if placed and np.min(np.abs(out[:placed] - p)) < 2 * r + 0.5:
                    continue
                out[placed] = p
                placed += 1
                if placed == n:
                    break
            if placed == n:
                break
        else:  # pragma: no cover - the arena has room for hundreds of robots
            raise ValueError(f"no room to spawn {n} robots")
        heading = np.exp(2j * np.pi * rng.random(n))
        box = BEACON_BOXES[int(rng.integers(len(BEACON_BOXES)))]
        bx, by = rng.random(2)
        beacon = complex(box.x0 + bx * (box.x1 - box.x0), box.y0 + by * (box.y1 - box.y0))
        return out, heading, beacon

    # -- sensing, shared by the vectorised primitives -------------------------------------

    def _invalidate(self) -> None:
        self._areas: BoolArray | None = None
        self._offsets: tuple[ComplexArray, FloatArray] | None = None
        self._masks: dict[str, int] = {}

    def areas(self) -> BoolArray:
        """``(len(AREAS), R)``: whether each robot is in each area (in ``AREA_NAMES`` order)."""
        if self._areas is None:
            self._areas = area_flags(self.z.real, self.z.imag)
        return self._areas

    def offsets(self) -> tuple[ComplexArray, FloatArray]:
        """``(B, N, N)`` offsets ``z_j - z_i`` from robot i to j of each simulation and their
        squared lengths (infinite from a robot to itself)."""
        if self._offsets is None:
            zb = self.z.reshape(self.n_sims, self.agents)
            d = zb[:, None, :] - zb[:, :, None]
            d2 = d.real * d.real + d.imag * d.imag
            idx = np.arange(self.agents)
            d2[:, idx, idx] = np.inf
            self._offsets = (d, d2)
        return self._offsets

    def sense(self, name: str) -> BoolArray:
        """A condition's value for every robot (see :mod:`~.robot` for each one's rule)."""
        x, y = self.z.real, self.z.imag
        hx, hy = self.h.real, self.h.imag
        if name == "near":
            return (self.offsets()[1] <= NEAR_RADIUS * NEAR_RADIUS).any(axis=2).reshape(-1)
        if name == "alone":
            return ~(self.offsets()[1] <= SENSE_RADIUS * SENSE_RADIUS).any(axis=2).reshape(-1)
        if name == "near_hazard":
            dx = x - HAZARD.cx
            dy = y - HAZARD.cy
            reach = HAZARD.r + HAZARD_MARGIN
            out: BoolArray = dx * dx + dy * dy < reach * reach
            return out
        if name == "hazard_ahead":
            wx = HAZARD.cx - x
            wy = HAZARD.cy - y
            s = np.clip(hx * wx + hy * wy, 0.0, LOOKAHEAD)
            qx = x + s * hx - HAZARD.cx
            qy = y + s * hy - HAZARD.cy
            out = qx * qx + qy * qy < HAZARD.r * HAZARD.r
            return out
        if name == "wall_ahead":
            ax = x + LOOKAHEAD * hx
            ay = y + LOOKAHEAD * hy
            out = (ax < 0.0) | (ax > SIDE) | (ay < 0.0) | (ay > SIDE)
            return out
        if name in ("beacon_visible", "at_beacon"):
            b = self.beacon[self.sim_of_robot]
            dx = b.real - x
            dy = b.imag - y
            reach = BEACON_RANGE if name == "beacon_visible" else BEACON_NEAR
            out = dx * dx + dy * dy <= reach * reach
            return out
        raise KeyError(name)

    def sense_mask(self, name: str) -> int:
        """:meth:`sense` (or area ``name``'s membership) as a mask, cached for the tick."""
        mask = self._masks.get(name)
        if mask is None:
            if name in AREAS:
                arr = self.areas()[list(AREAS).index(name)]
            else:
                arr = self.sense(name)
            mask = self._masks[name] = self.packer.pack(arr)
        return mask

    def vector_primitives(self) -> dict[str, Program]:
        """The robot's primitives as mask programs over every robot of the batch."""
        from .swarm import vector_primitives

        return vector_primitives(self)

    # -- the tick -------------------------------------------------------------------------

    def set_executor(self, executor: Literal["vector", "reference"]) -> None:
        """Choose how the next ticks run (the state carries over either way)."""
        self.executor = executor
        self._mode_masks = [self.packer.pack(self.mode == k) for k in range(N_MODES)]
        self.begin_tick()

    def begin_tick(self) -> None:
        if self.executor == "vector":
            self.v_modes = list(self._mode_masks)
            self.v_brake = 0
            self.v_flip = 0

    def end_tick(self) -> None:
        if self.executor != "vector":
            return
        unpack = self.packer.unpack
        if self.v_modes != self._mode_masks:
            # a robot whose mode changed joined exactly one mode: write just those
            for k, (now, before) in enumerate(zip(self.v_modes, self._mode_masks, strict=True)):
                joined = now & ~before
                if joined:
                    self.mode[unpack(joined)] = k
            self._mode_masks = self.v_modes
            self.mode_changed = True
        if self.v_brake:
            self.brake[:] = unpack(self.v_brake)
            self._any_brake = True
        if self.v_flip:
            self.flip[:] = unpack(self.v_flip)
            self._any_flip = True

    def ref_set_mode(self, g: int, mode: int) -> None:
        if self.mode[g] != mode:
            self.mode[g] = mode
            self.mode_changed = True

    def ref_brake(self, g: int) -> None:
        self.brake[g] = True
        self._any_brake = True

    def ref_flip(self, g: int) -> None:
        self.flip[g] = True
        self._any_flip = True

    def advance(self) -> None:
        """Move every robot one step and count what the metrics need."""
        if self._any_flip:
            self.h[self.flip] *= -1.0
            self.flip[:] = False
            self._any_flip = False
        heading, speed = steer(self)
        if self._any_brake:
            speed[self.brake] = 0.0
            self.brake[:] = False
            self._any_brake = False
        before = self.z.copy()
        z = before + heading * speed
        if self.agents > 1:
            zb = z.reshape(self.n_sims, self.agents)
            d = zb[:, None, :] - zb[:, :, None]
            dist = np.abs(d)
            gap = 2 * self.robot_radius
            overlap = (dist < gap) & (dist > 0.0)
            if overlap.any():
                push = np.where(overlap, (gap - dist) / (2 * np.where(overlap, dist, 1.0)), 0.0)
                z = z - (push * d).sum(axis=2).reshape(-1)
        lo, hi = self.robot_radius, SIDE - self.robot_radius
        x, y = z.real, z.imag
        hx = np.where(x < lo, np.abs(heading.real), heading.real)
        hx = np.where(x > hi, -np.abs(hx), hx)
        hy = np.where(y < lo, np.abs(heading.imag), heading.imag)
        hy = np.where(y > hi, -np.abs(hy), hy)
        self.h[:] = hx + 1j * hy
        self.z[:] = np.clip(x, lo, hi) + 1j * np.clip(y, lo, hi)
        self.travelled += np.abs(self.z - before)
        self.t += 1
        slot = self._trail[self.t % MOVE_WINDOW]  # where each robot was MOVE_WINDOW steps ago
        self.window_move = np.abs(self.z - slot)
        slot[:] = self.z
        self._invalidate()
        flags = self.areas()
        self.area_steps += flags
        self.entered |= flags
        self._mark_visits()

    def _mark_visits(self) -> None:
        self.visited[self.sim_of_robot, cell_index(self.z.real, self.z.imag)] = True

    # -- reading it out ---------------------------------------------------------------------

    def sim_slice(self, s: int) -> slice:
        """The robots of simulation ``s``."""
        return slice(s * self.agents, (s + 1) * self.agents)

    def frame(self, s: int = 0) -> Frame:
        rs = self.sim_slice(s)
        b = self.beacon[s]
        return Frame(
            self.t,
            np.stack([self.z[rs].real, self.z[rs].imag], axis=1),
            np.stack([self.h[rs].real, self.h[rs].imag], axis=1),
            self.mode[rs].copy(),
            (float(b.real), float(b.imag)),
            self.robot_radius,
        )

    def metrics(self, s: int = 0) -> dict[str, Any]:
        """The metrics of simulation ``s`` (JSON-able; see :mod:`~.metrics`)."""
        from .metrics import world_metrics

        return world_metrics(self, s)

    def teleport(self, g: int, x: float, y: float, heading: complex | None = None) -> None:
        """Put robot ``g`` at (x, y) (for tests and tools)."""
        self.z[g] = complex(x, y)
        if heading is not None:
            self.h[g] = heading / abs(heading)
        self._invalidate()
