"""A small bootstrap dataset for the foraging robot: task compositions, trees the simulator
chose, prompts in three styles — none of them the paper's evaluation prompts.

For each composition (what happens to good parts and to scrap: picked up, or delivered to an
area) a few candidate trees are built from the primitives (deliver what you hold, else pick up
what you see, else move), every candidate is simulated on several seeds, and the best one is
kept if every goal of the composition happened. Prompts are written from templates in the
layman, technical and spoon-fed styles; any prompt close to one of the paper's nine
(``difflib`` ratio at or above ``NEAR``) is dropped.

``python -m trainers.bootstrap -o data.jsonl`` writes the rows (issue 9's row fields).
"""

from __future__ import annotations

import argparse
import difflib
import itertools
import json
import random
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .data import _norm, evaluation_prompts

AREAS = ("base", "storage", "construction", "source", "waste")
NEAR = 0.8
ENV = "Foraging-v0"

Goal = str | None
"""None: the part type is left alone; "pick": picked up; an area: delivered there."""


@dataclass(frozen=True)
class Composition:
    good: Goal
    scrap: Goal

    @property
    def name(self) -> str:
        parts = []
        for kind, goal in (("good", self.good), ("scrap", self.scrap)):
            if goal == "pick":
                parts.append(kind)
            elif goal is not None:
                parts.append(f"{kind}:{goal}")
        return ",".join(parts)


COMPOSITIONS = (
    Composition("pick", None),
    Composition(None, "pick"),
    Composition("pick", "pick"),
    Composition("storage", None),
    Composition("construction", None),
    Composition("base", None),
    Composition("source", None),
    Composition(None, "waste"),
    Composition(None, "base"),
    Composition(None, "storage"),
    Composition("storage", "waste"),
    Composition("construction", "waste"),
    Composition("base", "waste"),
    Composition("pick", "waste"),
    Composition("storage", "pick"),
    Composition("construction", "base"),
)


def _seq(*leaves: str) -> str:
    return "<Sequence>" + "".join(leaves) + "</Sequence>"


def _c(name: str) -> str:
    return f"<Condition>{name}</Condition>"


def _a(name: str) -> str:
    return f"<ActuatorAction>{name}</ActuatorAction>"


def _s(name: str) -> str:
    return f"<StateAction>{name}</StateAction>"


def candidates(comp: Composition) -> list[str]:
    """Trees for a composition: deliveries first, then pick-ups, then a motion."""
    deliver, pick = [], []
    for kind, goal in (("good", comp.good), ("scrap", comp.scrap)):
        if goal is None:
            continue
        if goal != "pick":
            hold = _c(f"is_agent_holding_{kind}_part")
            deliver.append(_seq(hold, _c(f"is_agent_in_{goal}_area"), _a("drop_part")))
            deliver.append(_seq(hold, _s(f"state_seek_{goal}_area")))
        pick.append(_seq(_c(f"is_{kind}_part_detected"), _a("pick_up_part")))
    trees = []
    for order in {tuple(pick), tuple(reversed(pick))}:
        for motion in ("state_random_walk", "state_seek_source_area"):
            body = "".join([*deliver, *order, _s(motion)])
            trees.append(f"<BehaviorTree><Selector>{body}</Selector></BehaviorTree>")
    return trees


def composition_score(comp: Composition, metrics: dict[str, Any]) -> tuple[bool, float]:
    """Success (every goal happened at least once) and the mean share of parts that did."""
    ok, shares = True, []
    n = max(1, int(metrics.get("n_parts", 20)) // 2)
    for i, (kind, goal) in enumerate((("good", comp.good), ("scrap", comp.scrap))):
        if goal is None:
            continue
        picked = float(metrics.get(f"{kind}_parts_picked_up", 0))
        if goal == "pick":
            value = picked
        else:
            value = float(metrics.get(f"parts_dropped_in_{goal}", [0, 0])[i])
            ok &= picked > 0
        ok &= value > 0
        shares.append(min(1.0, value / n))
    return ok, sum(shares) / len(shares) if shares else 0.0


def best_tree(
    comp: Composition, *, seeds: Sequence[int] = (0, 1), steps: int = 1000
) -> tuple[str, float, list[dict[str, Any]]] | None:
    """The simulator's pick among :func:`candidates`, or None when none succeeds on every seed."""
    import sim

    best: tuple[str, float, list[dict[str, Any]]] | None = None
    for tree in candidates(comp):
        runs = [dict(sim.simulate(tree, env=ENV, seed=s, steps=steps)) for s in seeds]
        results = [composition_score(comp, m) for m in runs]
        if not all(ok for ok, _ in results):
            continue
        score = sum(v for _, v in results) / len(results)
        if best is None or score > best[1]:
            best = (tree, score, runs)
    return best


# ----- prompts ---------------------------------------------------------------------------------

_AREA = {
    "base": "the base",
    "storage": "the storage area",
    "construction": "the construction area",
    "source": "the source area",
    "waste": "the waste area",
}
_PART = {"good": "good part", "scrap": "scrap part"}


def _layman(kind: str, goal: str, rng: random.Random) -> str:
    part = _PART[kind]
    if goal == "pick":
        return rng.choice(
            [
                f"look for {part}s and grab them",
                f"collect every {part} you come across",
                f"pick up the {part}s lying around",
                f"search for a {part} and lift it",
                f"find {part}s and pick them up",
            ]
        )
    area = _AREA[goal]
    return rng.choice(
        [
            f"take the {part}s to {area}",
            f"carry {part}s over to {area} and leave them there",
            f"move each {part} you find into {area}",
            f"gather {part}s and drop them off at {area}",
            f"bring the {part}s you find to {area}",
            f"find as many {part}s as you can and take them to {area}",
        ]
    )


def _technical(kind: str, goal: str, rng: random.Random) -> str:
    part = _PART[kind]
    if goal == "pick":
        return rng.choice(
            [f"pick up a {part} when you detect one", f"pick up {part}s if you detect them"]
        )
    area = _AREA[goal]
    return rng.choice(
        [
            f"pick up {part}s and drop each one in {area}",
            f"pick up a {part} when you detect one, and when holding it seek {area} "
            "and drop it there",
            f"pick up {part}s, and while holding a {part} go to {area} and drop it",
        ]
    )


def _spoonfed(kind: str, goal: str, rng: random.Random) -> list[str]:
    part = _PART[kind]
    see = rng.choice(["see", "detect", "find"])
    hold = rng.choice(["carry", "are holding", "hold"])
    steps = [f"If you {see} a {part}, pick it up."]
    if goal != "pick":
        area = _AREA[goal]
        go = rng.choice(["move to", "go to", "head for"])
        steps += [
            f"If you {hold} a {part}, {go} {area}.",
            f"If you {hold} a {part} and you are in {area}, drop it.",
        ]
    return steps


def prompts_for(comp: Composition, rng: random.Random) -> list[tuple[str, str]]:
    """(style, prompt) pairs: two layman, two technical, one spoon-fed."""
    goals = [(k, g) for k, g in (("good", comp.good), ("scrap", comp.scrap)) if g is not None]
    out: list[tuple[str, str]] = []
    for _ in range(2):
        parts = [_layman(k, g, rng) for k, g in goals]
        rng.shuffle(parts)
        text = (", and " if rng.random() < 0.5 else "; also ").join(parts)
        out.append(("layman", text[0].upper() + text[1:] + "."))
    for _ in range(2):
        parts = [_technical(k, g, rng) for k, g in goals]
        lead = rng.choice(["The robots must ", "Your task is to ", "Your job: "])
        out.append(("technical", lead + "; also ".join(parts) + "."))
    motion = rng.choice(["Walk around at random.", "Roam the arena.", "Wander around."])
    lead = rng.choice(["Do this step by step.", "Your task is as follows.", "Follow these steps."])
    steps = [s for k, g in goals for s in _spoonfed(k, g, rng)]
    out.append(("spoonfed", " ".join([lead, motion, *steps])))
    return out


def near_evaluation(text: str, held: Sequence[str]) -> bool:
    norm = _norm(text)
    return any(difflib.SequenceMatcher(None, norm, h).ratio() >= NEAR for h in held)


def build_rows(
    compositions: Sequence[Composition] = COMPOSITIONS,
    *,
    seed: int = 0,
    seeds: Sequence[int] = (0, 1),
    steps: int = 1000,
    repeats: int = 1,
) -> list[dict[str, Any]]:
    rng = random.Random(seed)
    held = sorted(evaluation_prompts())
    rows = []
    for comp in compositions:
        found = best_tree(comp, seeds=seeds, steps=steps)
        if found is None:
            continue
        tree, _score, runs = found
        seen: set[str] = set()
        for style, prompt in itertools.chain.from_iterable(
            prompts_for(comp, rng) for _ in range(repeats)
        ):
            if prompt in seen or near_evaluation(prompt, held):
                continue
            seen.add(prompt)
            rows.append(
                {
                    "tree": tree,
                    "task": comp.name,
                    "style": style,
                    "prompt": prompt,
                    "method": "bootstrap",
                    "env": ENV,
                    "steps": steps,
                    "seeds": list(seeds),
                    "metrics": runs,
                }
            )
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("-o", "--out", required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args(argv)
    rows = build_rows(seed=args.seed, repeats=args.repeats)
    Path(args.out).write_text("".join(json.dumps(r) + "\n" for r in rows))
    print(f"{len(rows)} rows, {len({r['task'] for r in rows})} compositions -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
