"""``minions bench decode``: constrained vs unconstrained decoding, measured in the same run.

For each backend available, the same prompts (task texts through the same prompt builder) and
the same model are decoded, interleaved round by round so that machine noise hits every mode
alike, greedy, with the same token budget:

* ``constrained`` — our loop under the grammar (llguidance masks, forced tokens appended
  without sampling, several per forward pass);
* ``unconstrained`` — the same loop without a grammar (free text, then extraction and
  validation: the paper's baseline);
* ``gbnf`` — llama.cpp's own GBNF grammar sampler (llama backend only): the baseline that
  costs 45% of the speed;
* ``native`` — llama.cpp's own sampler without a grammar (llama backend only): shows that our
  loop is not slower than llama-cpp-python's.

Figures: tokens/s (every token appended, forced ones included, over the whole call), the share
of forced tokens, valid trees/s, and the ratios the targets are stated in
(constrained/unconstrained >= 0.95, constrained valid trees/s >= 2x GBNF's).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

DEFAULT_TASKS: tuple[str, ...] = (
    "Find good parts and pick them up.",
    "Collect the scrap and bring it to the waste area",
    "Bring every good part you find to the storage area.",
    "stay in the base and do nothing",
)


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "decode",
        help="constrained vs unconstrained tokens/s, valid trees/s",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument(
        "--model",
        default="default",
        metavar="M",
        help="model name or path (default: the embedded SmolLM2-135M)",
    )
    parser.add_argument(
        "--backends",
        default="llama,hf",
        metavar="B,B",
        help="backends to measure where installed (default: llama,hf)",
    )
    parser.add_argument("--rounds", type=int, default=2, help="rounds over the tasks (2)")
    parser.add_argument("--shots", type=int, default=1, help="shots in the prompts (1)")
    parser.add_argument("--max-tokens", type=int, default=384, help="token budget (384)")
    parser.add_argument(
        "--repetition-penalty",
        type=float,
        default=1.3,
        help="for every mode (1.3, the generation default)",
    )
    parser.add_argument("--quick", action="store_true", help="one round, one task, 128 tokens")
    parser.set_defaults(func=run)


def _modes(backend_name: str, model: str) -> tuple[dict[str, Any], float]:
    """Backends per mode; the load time of the first one."""
    from ..backends import load_backend

    started = time.perf_counter()
    main = load_backend(backend_name, model)
    load = time.perf_counter() - started
    modes: dict[str, Any] = {"constrained": main, "unconstrained": main}
    if backend_name == "llama":
        modes["gbnf"] = load_backend("llama", model, engine="gbnf")
        modes["native"] = modes["gbnf"]
    return modes, load


def _native(backend: Any, prompt: Any, max_tokens: int, penalty: float) -> tuple[int, float]:
    started = time.perf_counter()
    result: Any = backend.llm.create_completion(
        prompt=backend.tokenize(prompt),
        max_tokens=max_tokens,
        temperature=0.0,
        repeat_penalty=penalty,
        top_k=0,
        min_p=0.0,
        top_p=1.0,
    )
    return int(result["usage"]["completion_tokens"]), time.perf_counter() - started


def measure_backend(
    name: str,
    *,
    model: str = "default",
    tasks: tuple[str, ...] = DEFAULT_TASKS,
    rounds: int = 2,
    shots: int = 1,
    max_tokens: int = 384,
    penalty: float = 1.3,
) -> dict[str, Any]:
    from ..backends import SamplingParams
    from ..generate import TreeGenerator

    modes, load = _modes(name, model)
    params = SamplingParams(temperature=0.0, max_tokens=max_tokens, repetition_penalty=penalty)
    gens = {
        mode: TreeGenerator(b, shots=shots, constrain=mode != "unconstrained", params=params)
        for mode, b in modes.items()
        if mode != "native"
    }
    first = time.perf_counter()
    gens["constrained"].generate(tasks[0])  # warm-up: caches the prompt prefix and the grammar
    first_tree = load + time.perf_counter() - first
    for mode in ("unconstrained", "gbnf"):
        if mode in gens:
            gens[mode].generate(tasks[0])
    totals = {m: {"tokens": 0, "forced": 0, "seconds": 0.0, "valid": 0, "trees": 0} for m in modes}
    for _ in range(rounds):
        for task in tasks:
            for mode in modes:
                t = totals[mode]
                if mode == "native":
                    n, secs = _native(modes[mode], gens["gbnf"].prompt(task), max_tokens, penalty)
                    t["tokens"] += n
                    t["seconds"] += secs
                    continue
                started = time.perf_counter()
                gen = gens[mode].generate(task)
                t["seconds"] += time.perf_counter() - started  # parse + validate included
                t["tokens"] += gen.tokens_generated
                t["forced"] += gen.tokens_forced
                t["valid"] += int(gen.valid)
                t["trees"] += 1
    out: dict[str, Any] = {
        "backend": name,
        "model": model,
        "prompts": len(tasks),
        "rounds": rounds,
        "shots": shots,
        "max_tokens": max_tokens,
        "load_seconds": round(load, 3),
        "load_and_first_tree_seconds": round(first_tree, 3),
    }
    for mode, t in totals.items():
        secs = float(t["seconds"]) or 1e-9
        out[f"{mode}_tokens_per_s"] = round(t["tokens"] / secs, 2)
        if mode != "native":
            out[f"{mode}_valid_trees_per_s"] = round(t["valid"] / secs, 4)
            out[f"{mode}_validity"] = round(t["valid"] / max(1, t["trees"]), 4)
            out[f"{mode}_tokens_per_tree"] = round(t["tokens"] / max(1, t["trees"]), 1)
    c = totals["constrained"]
    out["forced_share"] = round(c["forced"] / max(1, c["tokens"]), 4)
    out["speed_ratio"] = round(
        out["constrained_tokens_per_s"] / max(1e-9, out["unconstrained_tokens_per_s"]), 3
    )
    if "gbnf" in totals:
        out["gbnf_speed_ratio"] = round(
            out["gbnf_tokens_per_s"] / max(1e-9, out["unconstrained_tokens_per_s"]), 3
        )
        gbnf_trees = out["gbnf_valid_trees_per_s"]
        out["valid_trees_vs_gbnf"] = (
            round(out["constrained_valid_trees_per_s"] / gbnf_trees, 3) if gbnf_trees else None
        )
    return out


def available(name: str) -> bool:
    import importlib.util

    need = {"llama": ("llama_cpp", "llguidance"), "hf": ("torch", "transformers", "llguidance")}
    return all(importlib.util.find_spec(m) is not None for m in need.get(name, ()))


def report(figures: dict[str, Any]) -> str:
    lines = []
    for name, f in figures["backends"].items():
        lines.append(
            f"backend {name} · model {f['model']} · {f['prompts']} prompts × "
            f"{f['rounds']} rounds · {f['shots']}-shot · max {f['max_tokens']} tokens · "
            f"load {f['load_seconds']:.2f} s, load + first tree "
            f"{f['load_and_first_tree_seconds']:.2f} s"
        )
        lines.append(
            f"  {'mode':16s} {'tokens/s':>9s} {'valid trees/s':>14s} {'validity':>9s} "
            f"{'tokens/tree':>12s}"
        )
        for mode in ("constrained", "unconstrained", "gbnf", "native"):
            if f"{mode}_tokens_per_s" not in f:
                continue
            trees = f.get(f"{mode}_valid_trees_per_s")
            validity = f.get(f"{mode}_validity")
            per_tree = f.get(f"{mode}_tokens_per_tree")
            lines.append(
                f"  {mode:16s} {f[f'{mode}_tokens_per_s']:9.1f} "
                + (
                    f"{trees:14.3f} {validity:9.0%} {per_tree:12.1f}"
                    if trees is not None
                    else f"{'-':>14s} {'-':>9s} {'-':>12s}"
                )
            )
        lines.append(f"  forced tokens: {f['forced_share']:.0%} of the constrained output")
        lines.append(
            f"  constrained / unconstrained tokens/s: {f['speed_ratio']:.2f}x (target >= 0.95)"
        )
        if "gbnf_speed_ratio" in f:
            lines.append(f"  llama.cpp GBNF / unconstrained tokens/s: {f['gbnf_speed_ratio']:.2f}x")
            ratio = f["valid_trees_vs_gbnf"]
            lines.append(
                "  valid trees/s, constrained vs GBNF: "
                + (f"{ratio:.2f}x" if ratio is not None else "GBNF finished no tree")
                + " (target >= 2)"
            )
    for name, why in figures.get("skipped", {}).items():
        lines.append(f"backend {name}: skipped ({why})")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..backends import backend_name

    tasks, rounds, max_tokens = DEFAULT_TASKS, args.rounds, args.max_tokens
    if args.quick:
        tasks, rounds, max_tokens = DEFAULT_TASKS[:1], 1, 128
    figures: dict[str, Any] = {"backends": {}, "skipped": {}}
    for raw in args.backends.split(","):
        name = backend_name(raw.strip())
        if name == "openai":
            figures["skipped"][name] = "measure a server with its own tools"
            continue
        if not available(name):
            figures["skipped"][name] = "not installed"
            continue
        figures["backends"][name] = measure_backend(
            name,
            model=args.model,
            tasks=tasks,
            rounds=rounds,
            shots=args.shots,
            max_tokens=max_tokens,
            penalty=args.repetition_penalty,
        )
    print(json.dumps(figures, indent=2) if args.json else report(figures))
    return 0
