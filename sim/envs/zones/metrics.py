"""The zones world's metrics: flat, JSON-able numbers, each in a stated unit (see docs/zones.md).

For every area ``A`` (north, south, east, west, home, hazard): ``share_in_A`` (robots in it at
the end), ``A_time_share`` (the mean share of the steps a robot spent in it), ``share_entered_A``
(robots that were in it at some step); for every target ``T`` (the four zones, home, beacon)
``mean_dist_to_T`` (mean distance from a robot to the area, 0 inside, over the arena's diagonal).
Beside them: ``share_near_beacon``, ``nn_distance`` / ``nn_distance_min`` (mean and least
distance to the nearest other robot, over the arena's side), ``share_crowded`` (robots with
another within :data:`CROWD`), ``coverage`` and ``coverage_Z`` for the zones and home (share of
the grid cells visited by any robot), ``cohesion`` (mean distance to the swarm's centroid over
the side), ``alignment`` (length of the mean heading, 1 when all head the same way),
``moving_share`` (robots at least half their speed times 10 steps away from where they were
10 steps before the end: a robot jostling in a crowd does not count) and
``distance_travelled`` (mean per robot, in arena units).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .geometry import AREAS, DIAGONAL, SIDE, ZONES, Area, Disc, Rect, cells_of
from .motion import BEACON_NEAR, MOVE_WINDOW

if TYPE_CHECKING:
    from .world import ZonesWorld


FloatArray = npt.NDArray[np.float64]
CROWD = 16.0
"""A robot is crowded when another robot's centre is closer than this (dispersion's rule)."""
_CELLS = {name: cells_of(area) for name, area in {**ZONES, "home": AREAS["home"]}.items()}


def distance_to(area: Area, x: FloatArray, y: FloatArray) -> FloatArray:
    """Distance from each point to ``area`` (0 inside)."""
    if isinstance(area, Rect):
        dx = np.maximum(np.maximum(area.x0 - x, x - area.x1), 0.0)
        dy = np.maximum(np.maximum(area.y0 - y, y - area.y1), 0.0)
        out: FloatArray = np.hypot(dx, dy)
        return out
    assert isinstance(area, Disc)
    out = np.maximum(np.hypot(x - area.cx, y - area.cy) - area.r, 0.0)
    return out


def world_metrics(w: ZonesWorld, s: int = 0) -> dict[str, Any]:
    """The metrics of simulation ``s`` of ``w`` (JSON-able)."""
    rs = w.sim_slice(s)
    n, t = w.agents, w.t
    z, h = w.z[rs], w.h[rs]
    x, y = z.real, z.imag
    flags = w.areas()[:, rs]
    out: dict[str, Any] = {}
    for k, name in enumerate(AREAS):
        out[f"share_in_{name}"] = float(flags[k].mean())
    for k, name in enumerate(AREAS):
        out[f"{name}_time_share"] = float(w.area_steps[k, rs].sum() / (n * t)) if t else 0.0
    for k, name in enumerate(AREAS):
        out[f"share_entered_{name}"] = float(w.entered[k, rs].mean())
    beacon = w.beacon[s]
    to_beacon = np.abs(z - beacon)
    out["share_near_beacon"] = float((to_beacon <= BEACON_NEAR).mean())
    for name, area in {**ZONES, "home": AREAS["home"]}.items():
        out[f"mean_dist_to_{name}"] = float(distance_to(area, x, y).mean() / DIAGONAL)
    out["mean_dist_to_beacon"] = float(to_beacon.mean() / DIAGONAL)
    if n > 1:
        d = np.abs(z[:, None] - z[None, :])
        d[np.arange(n), np.arange(n)] = np.inf
        nearest = d.min(axis=1)
        out["nn_distance"] = float(nearest.mean() / SIDE)
        out["nn_distance_min"] = float(nearest.min() / SIDE)
        out["share_crowded"] = float((nearest < CROWD).mean())
    else:  # one robot has no neighbour: as far as the arena allows
        out["nn_distance"] = out["nn_distance_min"] = 1.0
        out["share_crowded"] = 0.0
    visited = w.visited[s]
    out["coverage"] = float(visited.mean())
    for name, cells in _CELLS.items():
        out[f"coverage_{name}"] = float(visited[cells].mean())
    out["cohesion"] = float(np.abs(z - z.mean()).mean() / SIDE)
    out["alignment"] = float(abs(h.mean()))
    window = min(t, MOVE_WINDOW)
    moved = w.window_move[rs] >= 0.5 * w.speed * window
    out["moving_share"] = float(moved.mean()) if t else 0.0
    out["distance_travelled"] = float(w.travelled[rs].mean())
    out["beacon_x"] = float(beacon.real)
    out["beacon_y"] = float(beacon.imag)
    out["n_agents"] = n
    out["steps"] = t
    return out
