"""Contacts between robots and walls, with pymunk.

Numpy holds the robots' state; pymunk only moves them: every step the world hands it the
velocities the robots want, pymunk resolves contacts (robots with the walls and with each
other) and hands back positions. Each simulation of a batch has its own :class:`pymunk.Space`,
so a simulation's trajectory never depends on which batch it ran in.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
import numpy.typing as npt
import pymunk

from .geometry import INTERIOR, WALLS

FloatArray = npt.NDArray[np.float64]


class Physics:
    """``n_sims`` independent spaces of ``n_robots`` circles in the walled arena."""

    def __init__(
        self, positions: FloatArray, *, n_sims: int, radius: float, substeps: int = 2
    ) -> None:
        n_total = positions.shape[0]
        if n_sims <= 0 or n_total % n_sims:
            raise ValueError("positions must hold n_sims equal groups of robots")
        self.n_sims = n_sims
        self.n_robots = n_total // n_sims
        self.radius = radius
        # chipmunk moves bodies before it resolves contacts, and the world overwrites the
        # velocities every step: with one substep robots sink ~2 px into each other, with two
        # under 1 px (the second substep moves with the solver's corrected velocities)
        self.substeps = max(1, int(substeps))
        self._dt = 1.0 / self.substeps
        self.spaces: list[pymunk.Space] = []
        self.bodies: list[pymunk.Body] = []
        for s in range(n_sims):
            self.spaces.append(self._build(positions[s * self.n_robots : (s + 1) * self.n_robots]))
        self._setup_fast()

    def _build(self, positions: FloatArray) -> pymunk.Space:
        space = pymunk.Space()
        space.iterations = 4
        if self.n_robots > 64:
            space.use_spatial_hash(4 * self.radius, 4 * self.n_robots)
        static = space.static_body
        half_x = (INTERIOR.x0 - WALLS.x0) / 2
        half_y = (INTERIOR.y0 - WALLS.y0) / 2
        top = WALLS.y0 + half_y
        bottom = INTERIOR.y1 + (WALLS.y1 - INTERIOR.y1) / 2
        left = WALLS.x0 + half_x
        right = INTERIOR.x1 + (WALLS.x1 - INTERIOR.x1) / 2
        segments = [
            pymunk.Segment(static, (WALLS.x0, top), (WALLS.x1, top), half_y),
            pymunk.Segment(
                static, (WALLS.x0, bottom), (WALLS.x1, bottom), (WALLS.y1 - INTERIOR.y1) / 2
            ),
            pymunk.Segment(static, (left, WALLS.y0), (left, WALLS.y1), half_x),
            pymunk.Segment(
                static, (right, WALLS.y0), (right, WALLS.y1), (WALLS.x1 - INTERIOR.x1) / 2
            ),
        ]
        for seg in segments:
            seg.friction = 0.0
            seg.elasticity = 0.0
            space.add(seg)
        for x, y in positions:
            body = pymunk.Body(1.0, float("inf"))
            body.position = (float(x), float(y))
            shape = pymunk.Circle(body, self.radius)
            shape.friction = 0.0
            shape.elasticity = 0.0
            space.add(body, shape)
            self.bodies.append(body)
        return space

    def teleport(self, g: int, x: float, y: float) -> None:
        """Put robot ``g`` at (x, y) at rest (for tests and tools)."""
        body = self.bodies[g]
        body.position = (float(x), float(y))
        body.velocity = (0.0, 0.0)

    def step(self, velocities: FloatArray, out: FloatArray) -> None:
        """Move every robot one step at ``velocities`` (px/step); write positions to ``out``."""
        n = self.n_robots
        if self._fast is not None:
            self._vel_all[:, :n] = velocities.reshape(self.n_sims, n, 2)
            step, each, set_fn, get_fn = self._fast
            dt, k = self._dt, self.substeps
            for space, set_data, get_data in self._handles:
                set_data.floatArray.num = 0
                each(space, set_fn, set_data)
                step(space, dt)
                if k > 1:
                    for _ in range(k - 1):
                        step(space, dt)
                get_data.floatArray.num = 0
                each(space, get_fn, get_data)
            out.reshape(self.n_sims, n, 2)[:] = self._pos_all[:, :n]
            return
        for s, space in enumerate(self.spaces):  # pymunk's public API, one body at a time
            lo = s * n
            bodies = self.bodies[lo : lo + n]
            for body, (vx, vy) in zip(bodies, velocities[lo : lo + n].tolist(), strict=True):
                body.velocity = (vx, vy)
            for _ in range(self.substeps):
                space.step(self._dt)
            out[lo : lo + n] = [tuple(body.position) for body in bodies]

    def _setup_fast(self) -> None:
        """Bind chipmunk's batch iterators to numpy buffers once (pymunk >= 7 internals).

        Each step then costs a few C calls per space and no Python objects; without these
        internals :meth:`step` sets and reads the bodies one by one (slower, same numbers).
        The static body comes last in chipmunk's body order, after the robots.
        """
        self._fast: tuple[Any, Any, Any, Any] | None = None
        try:
            from pymunk._chipmunk_cffi import ffi, lib
            from pymunk.batch import BodyFields

            vel_field, pos_field = BodyFields.VELOCITY, BodyFields.POSITION

            n = self.n_robots + 1
            # room to spare: chipmunk's push grows an array that is full, which it must not
            self._vel_all = np.zeros((self.n_sims, n + 4, 2))
            self._pos_all = np.zeros((self.n_sims, n + 4, 2))
            self._keep: list[Any] = []
            handles = []
            for s, space in enumerate(self.spaces):
                space.step(0.0)  # runs pymunk's checks of the bodies once
                pieces = []
                for arr, field in ((self._vel_all[s], vel_field), (self._pos_all[s], pos_field)):
                    farr = lib.pmFloatArrayNew(0)
                    iarr = lib.pmIntArrayNew(0)
                    view = ffi.from_buffer("cpFloat[]", arr)
                    own = farr.arr
                    farr.arr = view
                    farr.max = 2 * (n + 4)
                    farr.num = 0
                    data = ffi.new("pmBatchedData *")
                    data.fields = field.value
                    data.floatArray = farr
                    data.intArray = iarr
                    self._keep.extend([view, data])
                    # give chipmunk its own buffer back before it frees the arrays
                    weakref.finalize(self, _free, lib, farr, own, iarr)
                    pieces.append(data)
                handles.append((space._space, pieces[0], pieces[1]))
            self._handles = handles
            self._fast = (
                lib.cpSpaceStep,
                lib.cpSpaceEachBody,
                ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched"),
                ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched"),
            )
        except (ImportError, AttributeError):  # pragma: no cover - other pymunk versions
            self._fast = None


def _free(lib: Any, farr: Any, own: Any, iarr: Any) -> None:
    farr.arr = own
    lib.pmFloatArrayFree(farr)
    lib.pmIntArrayFree(iarr)
