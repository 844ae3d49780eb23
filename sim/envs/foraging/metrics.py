"""The foraging world's metrics: unique parts picked up and placed per area, events beside them,
and how far parts were carried toward each area (for the task scores).

For every part type ``P`` (good, scrap) and area ``A`` (base, storage, construction, source,
waste) the flat keys that :mod:`sim.tasks` reads: ``P_parts_picked_up``, ``P_parts_in_A`` (placed
there; the base is storage ∪ construction), ``P_progress_to_A`` (mean over the type's parts: 1
when placed in ``A``, the share of the way carried toward ``A``'s centre when picked up, else 0)
and ``n_P_parts``; where every part of the type ended: ``P_parts_placed`` (in any area),
``P_parts_on_floor`` (picked up at some point, then dropped outside every area) and
``P_parts_carried`` (still held at the end). The exact task rules (:mod:`sim.tasks`) read them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .geometry import AREAS, PLACE_AREAS, Rect
from .motion import Mode
from .parts import CARRIED, FLOOR, GOOD, PART_TYPES, PLACED, SCRAP

if TYPE_CHECKING:
    from .world import ForagingWorld

FloatArray = npt.NDArray[np.float64]


def world_metrics(w: ForagingWorld, s: int = 0) -> dict[str, Any]:
    """The metrics of simulation ``s`` of ``w`` (JSON-able)."""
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
    codes: dict[str, tuple[int, ...]] = {n: (c,) for c, n in enumerate(PLACE_AREAS, start=1)}
    codes["base"] = (codes["storage"][0], codes["construction"][0])
    for kind, kind_name in enumerate(PART_TYPES):
        sel = types == kind
        for target_name in AREAS:
            here = placed[sel] & np.isin(area[sel], codes[target_name])
            key = f"{kind_name}_parts_in_{target_name}"
            if key not in out:
                out[key] = int(here.sum())
            out[f"{kind_name}_progress_to_{target_name}"] = _progress(
                w.part_spawn[ps][sel], w.part_pos[ps][sel], picked[sel], here, AREAS[target_name]
            )
        out[f"n_{kind_name}_parts"] = int(sel.sum())
        out[f"{kind_name}_parts_placed"] = int(placed[sel].sum())
        out[f"{kind_name}_parts_on_floor"] = int(((state[sel] == FLOOR) & picked[sel]).sum())
        out[f"{kind_name}_parts_carried"] = int((state[sel] == CARRIED).sum())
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
