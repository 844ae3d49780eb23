"""The foraging world's metrics: unique parts picked up and placed per area, events beside them,
and how far parts were carried toward their target area (for the task scores)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .geometry import AREAS, PLACE_AREAS, Rect
from .motion import Mode

if TYPE_CHECKING:
    from .world import ForagingWorld

FloatArray = npt.NDArray[np.float64]


def world_metrics(w: ForagingWorld, s: int = 0) -> dict[str, Any]:
    """The metrics of simulation ``s`` of ``w`` (JSON-able)."""
    from .world import CARRIED, GOOD, PART_TYPES, PLACED, SCRAP

    rs, ps = w.sim_slice(s)
    types = w.part_type[ps]
    state = w.part_state[ps]
    area = w.part_area[ps]
    picked = w.part_picked[ps]
    out: dict[str, Any] = {
        "good_parts_picked_up": int((picked & (types == GOOD)).sum()),
        "scrap_parts_picked_up": int((picked & (types == SCRAP)).sum()),
    }
    placed = state == PLACED
    per_area: dict[str, list[int]] = {}
    for code, name in enumerate(PLACE_AREAS, start=1):
        here = placed & (area == code)
        per_area[name] = [int((here & (types == GOOD)).sum()), int((here & (types == SCRAP)).sum())]
    base = [
        per_area["storage"][0] + per_area["construction"][0],
        per_area["storage"][1] + per_area["construction"][1],
    ]
    out["good_parts_in_storage"] = per_area["storage"][0]
    out["scrap_parts_in_waste"] = per_area["waste"][1]
    out["parts_dropped_in_base"] = base
    for name in PLACE_AREAS:
        out[f"parts_dropped_in_{name}"] = per_area[name]
    out["total_parts_placed"] = int(placed.sum())
    out["parts_carried"] = int((state == CARRIED).sum())
    out["pickup_events"] = int(w.pickup_events[s])
    out["drop_events"] = int(w.drop_events[s])
    frozen = int((w.mode[rs] == Mode.FREEZE).sum())
    out["agents_frozen"] = frozen
    out["any_agent_frozen"] = frozen > 0
    for kind, target_name in ((GOOD, "storage"), (SCRAP, "waste")):
        target = AREAS[target_name]
        code = PLACE_AREAS.index(target_name) + 1
        sel = types == kind
        out[f"{PART_TYPES[kind]}_progress_to_{target_name}"] = _progress(
            w.part_spawn[ps][sel],
            w.part_pos[ps][sel],
            picked[sel],
            placed[sel] & (area[sel] == code),
            target,
        )
    out["n_parts"] = w.P
    out["n_agents"] = w.agents
    out["steps"] = w.t
    return out


def _progress(
    spawn: FloatArray,
    now: FloatArray,
    picked: npt.NDArray[np.bool_],
    delivered: npt.NDArray[np.bool_],
    target: Rect,
) -> float:
    """Mean over parts: 1 when delivered, the share of the way carried toward it when picked up."""
    if spawn.shape[0] == 0:
        return 0.0
    c = np.array(target.centre)
    d0 = np.hypot(*(spawn - c).T)
    d = np.hypot(*(now - c).T)
    frac = np.clip((d0 - d) / np.maximum(d0, 1e-9), 0.0, 1.0)
    score = np.where(delivered, 1.0, np.where(picked, frac, 0.0))
    return round(float(score.mean()), 6)
