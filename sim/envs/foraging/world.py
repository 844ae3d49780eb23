"""The foraging / base-maintenance world: numpy state of a batch of simulations, one tick at a time.

A world holds ``n_sims`` independent simulations of the same configuration (each with its own
``numpy.random.Generator``, pymunk space and parts); robot ``g`` of the batch is robot
``g % agents`` of simulation ``g // agents``. One step is

1. :meth:`ForagingWorld.begin_tick`;
2. every robot ticks its tree, either vectorised (:mod:`~.swarm`, masks over all
   robots) or one robot after another through :class:`sim.robot.RobotAgent` views (the reference);
3. :meth:`end_tick` resolves what the robots did to the parts;
4. :meth:`advance` moves the robots (modes → velocities → pymunk contacts).

Tick semantics (the same for both executors, so they agree bit for bit):

* robots sense the world as it was at the start of the tick (positions, parts on the floor);
  a robot's own actions change what it holds at once, other robots' actions show next tick;
* ``is_*_part_detected`` is true when a part of that type lies on the floor within
  ``detection_radius``; it also remembers that type for the rest of the tick;
* ``pick_up_part`` needs empty hands and a part in range; after a successful detection in the
  same tick it takes the nearest part of the detected type (the last one that succeeded), else
  the nearest part of any type. A robot picks up at most one part per tick. When several robots
  take the same part in one tick, the lowest-numbered robot gets it; the others' pick-up (and
  whatever they did with it) is void and they end the tick empty-handed;
* ``drop_part`` needs a part in hand; the part lands where the robot is. Inside the storage, the
  construction, the source or the waste it is *placed*: it stays there, counts for that area and
  is never picked up again. Elsewhere it lies on the floor and can be picked up again;
* a StateAction sets the robot's sticky motion mode (the last one ticked wins).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from ...masks import BitPacker, range_mask
from ...vectorized import Program
from .geometry import (
    AREA_NAMES,
    AREAS,
    PLACE_AREAS,
    ROBOT_SPAWN_CENTRE,
    ROBOT_SPAWN_HALF,
    Rect,
)
from .geometry import GOOD_SPAWN as _GOOD
from .geometry import INTERIOR as _INTERIOR
from .geometry import SCRAP_SPAWN as _SCRAP
from .motion import N_MODES, Mode, Motion, NoiseTables
from .parts import CARRIED, FLOOR, GOOD, PLACED, SCRAP
from .physics import Physics

FloatArray = npt.NDArray[np.float64]


def _area_grid() -> npt.NDArray[np.uint8]:
    """Bit ``k`` of ``grid[y, x]`` says pixel (x, y) lies in ``AREA_NAMES[k]``.

    The areas have integer bounds, so looking up ``floor(x), floor(y)`` is exact.
    """
    grid = np.zeros((501, 501), dtype=np.uint8)
    for k, name in enumerate(AREA_NAMES):
        r = AREAS[name]
        grid[int(r.y0) : int(r.y1), int(r.x0) : int(r.x1)] |= np.uint8(1 << k)
    return grid


def _place_grid() -> npt.NDArray[np.int8]:
    grid = np.zeros((501, 501), dtype=np.int8)
    for code, name in enumerate(PLACE_AREAS, start=1):
        r = AREAS[name]
        grid[int(r.y0) : int(r.y1), int(r.x0) : int(r.x1)] = code
    return grid


_FAR = 1e9
"""Sensing position of a part that is not on the floor (no radius reaches it)."""
AREA_GRID = _area_grid()
PLACE_GRID = _place_grid()
AREA_FLAT = AREA_GRID.reshape(-1)


def area_flags(pos: FloatArray) -> npt.NDArray[np.uint8]:
    """The area bits of each robot's pixel (an index outside the window is clipped to it)."""
    cells = pos.astype(np.intp)
    flat: npt.NDArray[np.uint8] = np.take(AREA_FLAT, cells[:, 1] * 501 + cells[:, 0], mode="clip")
    return flat


def _cells(xy: FloatArray) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    ix = np.clip(xy[..., 0], 0, 500).astype(np.intp)
    iy = np.clip(xy[..., 1], 0, 500).astype(np.intp)
    return iy, ix


@dataclass(frozen=True)
class Frame:
    """What a picture needs of one simulation at one step."""

    step: int
    robots: FloatArray
    holding: npt.NDArray[np.int8]
    """per robot: -1 empty, else the part type it carries"""
    modes: npt.NDArray[np.int8]
    parts: FloatArray
    part_types: npt.NDArray[np.int8]
    part_states: npt.NDArray[np.int8]
    robot_radius: float
    detection_radius: float


class ForagingWorld:
    """``n_sims`` simulations of ``agents`` robots and ``2 * parts`` parts (good, then scrap)."""

    def __init__(
        self,
        rngs: Sequence[np.random.Generator],
        *,
        agents: int = 10,
        parts: int = 10,
        speed: float = 1.0,
        detection_radius: float = 50.0,
        robot_radius: float = 2.5,
    ) -> None:
        if agents < 1 or parts < 0:
            raise ValueError("need at least one robot and a non-negative number of parts")
        self.rngs = list(rngs)
        self.n_sims = B = len(self.rngs)
        self.agents = N = int(agents)
        self.parts_per_type = int(parts)
        self.P = P = 2 * int(parts)
        self.R = R = B * N
        self.Q = B * P
        self.speed = float(speed)
        self.detection_radius = float(detection_radius)
        self.robot_radius = float(robot_radius)
        self.packer = BitPacker(R)
        self.sim_masks = [range_mask(s * N, (s + 1) * N) for s in range(B)]
        self.sim_of_robot = np.repeat(np.arange(B), N)
        self.t = 0

        pos = np.empty((R, 2))
        part_pos = np.empty((self.Q, 2))
        for s, rng in enumerate(self.rngs):
            pos[s * N : (s + 1) * N] = self._spawn_robots(rng)
            part_pos[s * P : (s + 1) * P] = self._spawn_parts(rng)
        self.pos = pos
        self.part_pos = part_pos
        self.part_spawn = part_pos.copy()
        self.part_type = np.tile(np.repeat(np.array([GOOD, SCRAP], dtype=np.int8), parts), B)
        self.part_state = np.zeros(self.Q, dtype=np.int8)
        self.part_area = np.zeros(self.Q, dtype=np.int8)
        self.part_picked = np.zeros(self.Q, dtype=bool)
        self.held = np.full(R, -1, dtype=np.int64)
        self.mode = np.zeros(R, dtype=np.int8)
        self.pickup_events = np.zeros(B, dtype=np.int64)
        self.drop_events = np.zeros(B, dtype=np.int64)
        self.noise = NoiseTables(self.rngs, N)
        self.motion = Motion(R, self.speed, self.noise)
        self.physics = Physics(pos, n_sims=B, radius=self.robot_radius)
        for _ in range(4):  # settle the spawn's overlaps before step 0
            self.physics.step(np.zeros((R, 2)), self.pos)

        self.executor: Literal["vector", "reference"] = "vector"
        self._mode_changed = True
        self._any_held = False
        self._carriers = np.empty(0, dtype=np.intp)
        self._carried = np.empty(0, dtype=np.int64)
        self._sense = part_pos.view(np.complex128).reshape(B, 1, P).copy()
        """where the sensors see each part: its position on the floor, far away otherwise"""
        self._hold_masks = (0, 0)
        self._mode_masks = [0] * N_MODES
        self._mode_masks[Mode.FREEZE] = self.packer.full
        self._init_tick_state()

    # -- set-up ---------------------------------------------------------------------------

    def _spawn_robots(self, rng: np.random.Generator) -> FloatArray:
        n, r = self.agents, self.robot_radius
        half = max(ROBOT_SPAWN_HALF, r * float(np.sqrt(1.6 * n)))
        cx, cy = ROBOT_SPAWN_CENTRE
        lo = np.array([max(cx - half, _INTERIOR.x0 + r), max(cy - half, _INTERIOR.y0 + r)])
        hi = np.array([min(cx + half, _INTERIOR.x1 - r), min(cy + half, _INTERIOR.y1 - r)])
        out = np.empty((n, 2))
        for i in range(n):  # rejection sampling; overlaps left after 20 tries pymunk resolves
            for _ in range(20):
                p = lo + rng.random(2) * (hi - lo)
                if i == 0 or np.min(np.sum((out[:i] - p) ** 2, axis=1)) >= (2 * r) ** 2:
                    break
            out[i] = p
        return out

    def _spawn_parts(self, rng: np.random.Generator) -> FloatArray:
        def uniform(rect: Rect, k: int) -> FloatArray:
            lo = np.array([rect.x0, rect.y0])
            hi = np.array([rect.x1, rect.y1])
            out: FloatArray = lo + rng.random((k, 2)) * (hi - lo)
            return out

        k = self.parts_per_type
        return np.concatenate([uniform(_GOOD, k), uniform(_SCRAP, k)])

    # -- the tick ---------------------------------------------------------------------------

    def _init_tick_state(self) -> None:
        R = self.R
        self.th = np.zeros(R, dtype=np.int8)  # reference: held type this tick (0, 1 good, 2 scrap)
        self.tpicked = np.zeros(R, dtype=bool)
        self.tclaim = np.zeros(R, dtype=np.int8)
        self.tdrop_init = np.zeros(R, dtype=bool)
        self.tdrop_claim = np.zeros(R, dtype=bool)
        self.tlast = np.zeros(R, dtype=np.int8)
        self._tick_dirty = False

    def held_types(self) -> npt.NDArray[np.int8]:
        """Per robot: 0 empty, 1 good, 2 scrap."""
        out = np.zeros(self.R, dtype=np.int8)
        h = self.held >= 0
        out[h] = self.part_type[self.held[h]] + 1
        return out

    def begin_tick(self) -> None:
        self._areas: list[int] | None = None
        self._det: tuple[int, int] | None = None
        self._scan: tuple[FloatArray, npt.NDArray[np.bool_]] | None = None
        if self.executor == "vector":
            self.v_hold_g, self.v_hold_s = self._hold_masks
            self.v_picked = self.v_claim_g = self.v_claim_s = 0
            self.v_drop_init = self.v_drop_claim = 0
            self.v_last_g = self.v_last_s = 0
            self.v_modes = list(self._mode_masks)
        else:
            if self._tick_dirty:
                self.tpicked[:] = False
                self.tclaim[:] = 0
                self.tdrop_init[:] = False
                self.tdrop_claim[:] = False
                self._tick_dirty = False
            self.th[:] = self.held_types()
            self.tlast[:] = 0

    def end_tick(self) -> None:
        if self.executor == "vector":
            if self.v_picked or self.v_drop_init:
                unpack = self.packer.unpack
                claim = unpack(self.v_claim_g).astype(np.int8)
                claim += 2 * unpack(self.v_claim_s).astype(np.int8)
                self._resolve(unpack(self.v_drop_init), claim, unpack(self.v_drop_claim))
            if self.v_modes != self._mode_masks:
                # a robot whose mode changed joined exactly one mode: write just those
                for k, (now, before) in enumerate(zip(self.v_modes, self._mode_masks, strict=True)):
                    joined = now & ~before
                    if joined:
                        self.mode[self.packer.unpack(joined)] = k
                self._mode_masks = self.v_modes
                self._mode_changed = True
        elif self.tpicked.any() or self.tdrop_init.any():
            self._resolve(self.tdrop_init, self.tclaim, self.tdrop_claim)

    def set_executor(self, executor: Literal["vector", "reference"]) -> None:
        """Choose how the next ticks run (the state carries over either way)."""
        self.executor = executor
        self._mode_changed = True
        self._mode_masks = [self.packer.pack(self.mode == k) for k in range(N_MODES)]
        ht = self.held_types()
        self._hold_masks = (self.packer.pack(ht == 1), self.packer.pack(ht == 2))

    def advance(self) -> None:
        """Move every robot one step; carried parts move with their robots."""
        vel = self.motion.velocities(self.mode, self.pos, self.t, changed=self._mode_changed)
        self._mode_changed = False
        if self.motion._moving:
            self.physics.step(vel, self.pos)
            if self._any_held:
                self.part_pos[self._carried] = self.pos[self._carriers]
        self.t += 1

    def _resolve(
        self,
        drop_init: npt.NDArray[np.bool_],
        claim: npt.NDArray[np.int8],
        drop_claim: npt.NDArray[np.bool_],
    ) -> None:
        N, P = self.agents, self.P
        claimers = np.flatnonzero(claim)
        targets = np.empty(0, dtype=np.intp)
        winners = np.zeros(claimers.size, dtype=bool)
        if claimers.size:
            sims = claimers // N
            idx = sims[:, None] * P + np.arange(P)[None, :]
            z = self.pos.view(np.complex128)[claimers, 0][:, None]
            dist = np.abs(z - self.part_pos.view(np.complex128)[idx, 0])
            ok = (
                (dist <= self.detection_radius)
                & (self.part_state[idx] == FLOOR)
                & (self.part_type[idx] == (claim[claimers] - 1)[:, None])
            )
            best = np.where(ok, dist, np.inf).argmin(axis=1)
            rows = np.arange(claimers.size)
            valid = ok[rows, best]
            targets = idx[rows, best]
            _, first = np.unique(targets, return_index=True)
            winners[first] = True
            winners &= valid
        dropping = np.flatnonzero(drop_init)
        if dropping.size:
            self._place(self.held[dropping], self.pos[dropping])
            np.add.at(self.drop_events, dropping // N, 1)
            self.held[dropping] = -1
        if claimers.size:
            w = claimers[winners]
            got = targets[winners]
            self.part_picked[got] = True
            np.add.at(self.pickup_events, w // N, 1)
            again = drop_claim[w]
            if again.any():
                self._place(got[again], self.pos[w[again]])
                np.add.at(self.drop_events, w[again] // N, 1)
            keep = ~again
            self.part_state[got[keep]] = CARRIED
            self.part_pos[got[keep]] = self.pos[w[keep]]
            self.held[w[keep]] = got[keep]
        ht = self.held_types()
        self._hold_masks = (self.packer.pack(ht == 1), self.packer.pack(ht == 2))
        self._any_held = bool(ht.any())
        self._carriers = np.flatnonzero(self.held >= 0)
        self._carried = self.held[self._carriers]
        self._update_sense()

    def _update_sense(self) -> None:
        far = complex(_FAR, _FAR)
        z = self.part_pos.view(np.complex128).reshape(-1)
        self._sense = np.where(self.part_state == FLOOR, z, far).reshape(self.n_sims, 1, self.P)

    def _place(self, parts: npt.NDArray[np.int64], xy: FloatArray) -> None:
        iy, ix = _cells(xy)
        code = PLACE_GRID[iy, ix]
        self.part_pos[parts] = xy
        self.part_area[parts] = code
        self.part_state[parts] = np.where(code > 0, PLACED, FLOOR).astype(np.int8)

    # -- sensing shared by both executors -------------------------------------------------

    def _scan_all(self) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        """Distances robot → part of its simulation, (B, N, P), and the in-range floor parts."""
        if self._scan is None:
            z = self.pos.view(np.complex128).reshape(self.n_sims, self.agents, 1)
            dist = np.abs(z - self._sense)
            inr = dist <= self.detection_radius
            self._scan = (dist, inr)
        return self._scan

    # -- vectorised primitives ------------------------------------------------------------

    def _v_areas(self) -> list[int]:
        if self._areas is None:
            flags = area_flags(self.pos)
            if self.R <= 64:  # a short Python loop beats five numpy calls
                masks = [0, 0, 0, 0, 0]
                bit = 1
                for f in flags.tolist():
                    if f:
                        for k in range(5):
                            if f >> k & 1:
                                masks[k] |= bit
                    bit <<= 1
                self._areas = masks
            else:
                bits = np.unpackbits(
                    flags[None, :], axis=0, count=len(AREA_NAMES), bitorder="little"
                ).view(np.bool_)
                self._areas = self.packer.pack_rows(bits)
        return self._areas

    def _v_detect(self) -> tuple[int, int]:
        if self._det is None:
            if not self.P:
                self._det = (0, 0)
                return self._det
            _dist, inr = self._scan_all()
            B, N, k = self.n_sims, self.agents, self.parts_per_type
            # parts are laid out good then scrap: one reduction gives both
            seen = inr.reshape(B, N, 2, k).any(axis=3).reshape(self.R, 2)
            good, scrap = self.packer.pack_columns(seen)
            self._det = (good, scrap)
        return self._det

    def _v_nearest_good(self, candidates: int) -> int:
        """Of ``candidates`` (robots with a part in range), those whose nearest part is good."""
        dist, inr = self._scan_all()
        best = np.where(inr, dist, np.inf).argmin(axis=2)  # (B, N)
        near_good = self.part_type[: self.P][best] == GOOD
        return candidates & self.packer.pack(near_good.reshape(-1))

    def vector_primitives(self) -> dict[str, Program]:
        """The 18 primitives as mask programs over every robot of the batch."""
        from .swarm import vector_primitives

        return vector_primitives(self)

    # -- the tick state the per-robot reference primitives (robot.py) use ------------------

    def ref_mark(self) -> None:
        """A reference primitive acted on the parts this tick."""
        self._tick_dirty = True

    def ref_set_mode(self, g: int, mode: int) -> bool:
        if self.mode[g] != mode:
            self.mode[g] = mode
            self._mode_changed = True
        return True

    def teleport(self, g: int, x: float, y: float) -> None:
        """Put robot ``g`` at (x, y) (for tests and tools); what it carries goes along."""
        self.pos[g] = (x, y)
        self.physics.teleport(g, x, y)
        if self.held[g] >= 0:
            self.part_pos[self.held[g]] = (x, y)

    def move_part(self, p: int, x: float, y: float) -> None:
        """Put floor part ``p`` at (x, y) (for tests and tools)."""
        self.part_pos[p] = (x, y)
        self._update_sense()

    # -- reading it out ----------------------------------------------------------------------

    def sim_slice(self, s: int) -> tuple[slice, slice]:
        """The robot and part slices of simulation ``s``."""
        N, P = self.agents, self.P
        return slice(s * N, (s + 1) * N), slice(s * P, (s + 1) * P)

    def frame(self, s: int = 0) -> Frame:
        rs, ps = self.sim_slice(s)
        holding = (self.held_types()[rs] - 1).astype(np.int8)
        return Frame(
            self.t,
            self.pos[rs].copy(),
            holding,
            self.mode[rs].copy(),
            self.part_pos[ps].copy(),
            self.part_type[ps].copy(),
            self.part_state[ps].copy(),
            self.robot_radius,
            self.detection_radius,
        )

    def metrics(self, s: int = 0) -> dict[str, Any]:
        """The metrics of simulation ``s`` (JSON-able)."""
        from .metrics import world_metrics

        return world_metrics(self, s)


"""Each StateAction's motion mode."""
