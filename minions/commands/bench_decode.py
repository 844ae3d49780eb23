"""``minions bench decode``: the cost of the grammar per sampled token, measured in the same run.

For each backend available, the same prompts (task texts through the same prompt builder) and
the same model are decoded in every mode, interleaved round by round so that machine noise hits
every mode alike, under ONE decoding policy: greedy, repetition penalty P over the last 64 tokens
of the completion (llama.cpp's ``repeat_last_n`` rule, forced tokens included), the same token
budget, stop at the grammar's end or the end token. Modes:

* ``constrained`` — our loop under the grammar (llguidance masks; the tokens the grammar forces
  are appended without sampling, evaluated in the forward pass of the token sampled before them);
* ``unconstrained`` — the same loop without a grammar (free text, then extraction and
  validation: the paper's baseline);
* ``gbnf`` — llama.cpp's own sampler under its GBNF grammar (llama backend);
* ``native`` — llama.cpp's own sampler without a grammar (llama backend);
* ``outlines`` — outlines' CFG type fed our compiled Lark grammar, on the transformers
  backend's own model object (hf backend, when outlines is installed).

Headline: milliseconds per SAMPLED token (forward pass + mask + pick; the prompt's evaluation
excluded), constrained vs unconstrained, and the grammar's part of it on the decoding path: the
mask (computed on a worker thread while the model evaluates, so the step only waits for what is
left of it; the time the masks took to compute is reported beside it) and the forced-token
lookup. A constrained step's forward pass also evaluates the tokens the grammar forced, so the
step is split into the forward pass and the loop around it, and one forward pass is timed by the
number of new tokens in it (llama backend): on a CPU a pass costs about one token's time more for
every forced token in it, which is the model's work, not the grammar's. Forced tokens get their
own line (their share of the output, and the sampling steps they saved) instead of being folded
into tokens/s. Valid trees/s (the whole call) and how many trees hit the token limit are kept
per mode.

First tree: load + first tree with an empty prompt-prefix cache (``first_tree_cold_seconds``: the
system prompt and the shots are evaluated, then written to disk) and, in a new backend, with that
cache present (``first_tree_warm_seconds``: only the task is evaluated), in the same run. The
benchmark keeps its prefix files in a temporary folder, not in the user's cache.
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
LAST_N = 64
"""The penalty window of the policy: llama.cpp's default ``repeat_last_n``."""
MODES = ("constrained", "unconstrained", "gbnf", "native", "outlines")


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "decode",
        help="ms per sampled token and mask ms, constrained vs unconstrained; valid trees/s",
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
        help=f"for every mode, over the last {LAST_N} tokens (1.3, the generation default)",
    )
    parser.add_argument(
        "--no-outlines", action="store_true", help="skip the outlines baseline (hf backend)"
    )
    parser.add_argument("--quick", action="store_true", help="one round, one task, 128 tokens")
    parser.set_defaults(func=run)


def _modes(
    backend_name: str, model: str, outlines: bool, store: Any
) -> tuple[dict[str, Any], float]:
    """Backends per mode; the load time of the first one."""
    from ..generation.backends import load_backend

    started = time.perf_counter()
    main = load_backend(backend_name, model, prefix_store=store)
    load = time.perf_counter() - started
    modes: dict[str, Any] = {"constrained": main, "unconstrained": main}
    if backend_name == "llama":
        # a second context: llama.cpp's sampler keeps its own prompt cache
        modes["gbnf"] = load_backend("llama", model, engine="gbnf", prefix_store=store)
        modes["native"] = modes["gbnf"]
    if backend_name == "hf" and outlines:
        from .bench_outlines import outlines_available

        if outlines_available():
            modes["outlines"] = main
    return modes, load


def _valid(validator: Any, text: str, constrained: bool) -> bool:
    from ..generation.generate import extract_tree

    found = text.strip() if constrained else extract_tree(text)
    return bool(found) and bool(validator.validate(found).valid)


class _Runner:
    """One mode's generation call and its totals."""

    def __init__(self, mode: str, backend: Any, gen: Any, params: Any) -> None:
        self.mode = mode
        self.backend = backend
        self.gen = gen
        self.params = params
        self.totals: dict[str, float] = dict.fromkeys(
            (
                "trees",
                "valid",
                "length",
                "tokens",
                "forced",
                "sampled",
                "seconds",
                "prefill",
                "mask",
                "mask_compute",
                "forced_lookup",
                "forward",
            ),
            0,
        )
        self._outlines: Any = None
        if mode == "outlines":
            from .bench_outlines import OutlinesBaseline

            self._outlines = OutlinesBaseline(backend, gen.constraint.lark)
        self._grammar: Any = None
        if mode == "gbnf":
            from llama_cpp.llama_grammar import LlamaGrammar

            self._grammar = LlamaGrammar.from_string(gen.constraint.gbnf, verbose=False)

    def call(self, task: str) -> Any:
        prompt = self.gen.prompt(task)
        if self.mode == "outlines":
            return self._outlines.generate(prompt, self.params)
        if self.mode in ("gbnf", "native"):
            tokens = self.backend.tokenize(prompt)
            budget = min(self.params.max_tokens, self.backend.n_ctx - len(tokens))
            grammar = self._grammar if self.mode == "gbnf" else None
            return self.backend.native_completion(tokens, self.params, budget, grammar)
        grammar = self.gen.constraint if self.mode == "constrained" else None
        return self.backend.generate(prompt, grammar=grammar, params=self.params)

    def run(self, task: str) -> None:
        c = self.call(task)
        t = self.totals
        t["trees"] += 1
        free = self.mode in ("unconstrained", "native")
        t["valid"] += _valid(self.gen.validator, c.text, constrained=not free)
        t["length"] += c.finish_reason == "length"
        t["tokens"] += c.tokens_generated
        t["forced"] += c.tokens_forced
        t["sampled"] += c.tokens_sampled
        t["seconds"] += c.seconds
        t["prefill"] += c.prefill_seconds
        t["mask"] += c.mask_seconds
        t["mask_compute"] += c.mask_compute_seconds
        t["forced_lookup"] += c.forced_lookup_seconds
        t["forward"] += c.forward_seconds

    def figures(self) -> dict[str, Any]:
        t = self.totals
        sampled = max(1.0, t["sampled"])
        decode = t["seconds"] - t["prefill"]
        has_mask = self.mode in ("constrained", "outlines")
        return {
            "trees": int(t["trees"]),
            "valid": int(t["valid"]),
            "hit_token_limit": int(t["length"]),
            "tokens": int(t["tokens"]),
            "sampled_tokens": int(t["sampled"]),
            "forced_tokens": int(t["forced"]),
            "ms_per_sampled_token": round(decode / sampled * 1e3, 3),
            "mask_ms_per_sampled_token": round(t["mask"] / sampled * 1e3, 4) if has_mask else None,
            "forced_lookup_ms_per_sampled_token": (
                round(t["forced_lookup"] / sampled * 1e3, 4) if has_mask else None
            ),
            "mask_compute_ms_per_sampled_token": (
                round(t["mask_compute"] / sampled * 1e3, 4) if t["mask_compute"] else None
            ),
            # the model's forward passes after the prompt, and what the loop adds around them
            "forward_ms_per_sampled_token": (
                round(t["forward"] / sampled * 1e3, 3) if t["forward"] else None
            ),
            "loop_ms_per_sampled_token": (
                round((decode - t["forward"]) / sampled * 1e3, 3) if t["forward"] else None
            ),
            "tokens_per_forward_pass": round(t["tokens"] / sampled, 2),
            "prefill_seconds_per_tree": round(t["prefill"] / max(1.0, t["trees"]), 3),
            "seconds_per_tree": round(t["seconds"] / max(1.0, t["trees"]), 3),
            "valid_trees_per_s": round(t["valid"] / t["seconds"], 4) if t["seconds"] else 0.0,
            "tokens_per_s": round(t["tokens"] / t["seconds"], 2) if t["seconds"] else 0.0,
            "tokens_per_tree": round(t["tokens"] / max(1.0, t["trees"]), 1),
        }


def first_tree_seconds(
    name: str, model: str, root: Any, *, shots: int, params: Any, task: str
) -> tuple[float, int]:
    """Load a fresh backend whose prefix store is ``root``, generate one tree: the seconds, and
    how many prompt prefixes it read from disk."""
    from ..generation.backends import load_backend
    from ..generation.decoding.prefix_store import PrefixStore
    from ..generation.generate import TreeGenerator

    started = time.perf_counter()
    backend: Any = load_backend(name, model, prefix_store=PrefixStore(root))
    TreeGenerator(backend, shots=shots, params=params).generate(task)
    return time.perf_counter() - started, int(backend.prefix_loads)


def measure_backend(
    name: str,
    *,
    model: str = "default",
    tasks: tuple[str, ...] = DEFAULT_TASKS,
    rounds: int = 2,
    shots: int = 1,
    max_tokens: int = 384,
    penalty: float = 1.3,
    outlines: bool = True,
) -> dict[str, Any]:
    import shutil
    import tempfile
    from pathlib import Path

    from ..generation.backends import DecodingParams
    from ..generation.decoding.prefix_store import PrefixStore

    params = DecodingParams(
        temperature=0.0, max_tokens=max_tokens, repetition_penalty=penalty, repetition_last_n=LAST_N
    )
    tmp = Path(tempfile.mkdtemp(prefix="minions-bench-prefix-"))
    try:
        root = tmp / "prefix"
        cold, _ = first_tree_seconds(name, model, root, shots=shots, params=params, task=tasks[0])
        warm, loads = first_tree_seconds(
            name, model, root, shots=shots, params=params, task=tasks[0]
        )
        out = _measure_modes(name, model, tasks, rounds, shots, params, outlines, PrefixStore(root))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["first_tree_cold_seconds"] = round(cold, 3)
    out["first_tree_warm_seconds"] = round(warm, 3)
    out["first_tree_warm_read_prefix"] = bool(loads)
    return out


def _measure_modes(
    name: str,
    model: str,
    tasks: tuple[str, ...],
    rounds: int,
    shots: int,
    params: Any,
    outlines: bool,
    store: Any,
) -> dict[str, Any]:
    from ..generation.generate import TreeGenerator

    penalty, max_tokens = params.repetition_penalty, params.max_tokens
    modes, load = _modes(name, model, outlines, store)
    runners = []
    for mode, backend in modes.items():
        gen = TreeGenerator(backend, shots=shots, params=params)
        runners.append(_Runner(mode, backend, gen, params))
    for r in runners:
        r.call(tasks[0])  # each mode's warm-up: the prompt prefix, the grammar, outlines' setup
    for _ in range(rounds):
        for task in tasks:
            for r in runners:
                r.run(task)
    per = {r.mode: r.figures() for r in runners}
    c, u = per["constrained"], per["unconstrained"]
    out: dict[str, Any] = {
        "backend": name,
        "model": model,
        "prompts": len(tasks),
        "rounds": rounds,
        "shots": shots,
        "policy": {
            "temperature": 0.0,
            "repetition_penalty": penalty,
            "repetition_last_n": LAST_N,
            "max_tokens": max_tokens,
            "stop": "end of grammar or end token",
        },
        "load_seconds": round(load, 3),
        "modes": per,
        "constrained_ms_per_sampled_token": c["ms_per_sampled_token"],
        "unconstrained_ms_per_sampled_token": u["ms_per_sampled_token"],
        "mask_ms_per_sampled_token": c["mask_ms_per_sampled_token"],
        "forced_lookup_ms_per_sampled_token": c["forced_lookup_ms_per_sampled_token"],
        "mask_compute_ms_per_sampled_token": c["mask_compute_ms_per_sampled_token"],
        "ms_per_sampled_token_ratio": round(
            c["ms_per_sampled_token"] / max(1e-9, u["ms_per_sampled_token"]), 3
        ),
        "forced_share": round(c["forced_tokens"] / max(1, c["tokens"]), 4),
        "tokens_per_forward_pass": c["tokens_per_forward_pass"],
        # a forced token is one sampling step not taken; each would have cost about one
        # constrained step (their evaluation inside the sampled steps' passes is counted there)
        "forced_seconds_saved_per_tree": round(
            c["forced_tokens"] * c["ms_per_sampled_token"] / 1e3 / max(1, c["trees"]), 3
        ),
    }
    if c["forward_ms_per_sampled_token"] and u["loop_ms_per_sampled_token"] is not None:
        # the grammar's own cost: a constrained step against the same forward passes with the
        # free loop's overhead around them (the forced tokens' evaluation is the model's work)
        same = c["forward_ms_per_sampled_token"] + u["loop_ms_per_sampled_token"]
        out["ratio_at_equal_forward_passes"] = round(c["ms_per_sampled_token"] / same, 3)
        out["constraint_loop_ms_per_sampled_token"] = round(
            c["loop_ms_per_sampled_token"] - u["loop_ms_per_sampled_token"], 3
        )
    if name == "llama":
        out["forward_ms_by_batch"] = forward_ms_by_batch(modes["constrained"])
    for base in ("gbnf", "outlines"):
        if base in per and per[base]["valid_trees_per_s"]:
            out[f"valid_trees_vs_{base}"] = round(
                c["valid_trees_per_s"] / per[base]["valid_trees_per_s"], 3
            )
        elif base in per:
            out[f"valid_trees_vs_{base}"] = None
    return out


def forward_ms_by_batch(
    backend: Any, sizes: tuple[int, ...] = (1, 2, 3, 4), reps: int = 9
) -> dict[str, float]:
    """Milliseconds of one llama.cpp forward pass over ``b`` new tokens after a 128-token
    context (the median of ``reps``): what evaluating a sampled token with its forced tokens
    costs on this machine, which sets the floor of a constrained step."""
    import statistics

    llm = backend.llm
    text = " ".join(DEFAULT_TASKS) * 8
    tokens = list(llm.tokenize(text.encode("utf-8"), add_bos=True, special=False))
    ctx, extra = 128, max(sizes)
    tokens = tokens[: ctx + extra]
    with backend._lock:
        backend._truncate(0)
        llm.eval(tokens[:ctx])
        out = {}
        for b in sizes:
            times = []
            for _ in range(reps):
                backend._truncate(ctx)
                started = time.perf_counter()
                llm.eval(tokens[ctx : ctx + b])
                times.append(time.perf_counter() - started)
            out[str(b)] = round(statistics.median(times) * 1e3, 2)
        backend._truncate(0)
    return out


def available(name: str) -> bool:
    import importlib.util

    need = {"llama": ("llama_cpp", "llguidance"), "hf": ("torch", "transformers", "llguidance")}
    return all(importlib.util.find_spec(m) is not None for m in need.get(name, ()))


def _cell(value: Any, fmt: str) -> str:
    return "-" if value is None else format(value, fmt)


def report(figures: dict[str, Any]) -> str:
    lines = []
    for name, f in figures["backends"].items():
        pol = f["policy"]
        lines.append(
            f"backend {name} · model {f['model']} · {f['prompts']} prompts × {f['rounds']} rounds"
            f" · {f['shots']}-shot · policy: greedy, repetition penalty "
            f"{pol['repetition_penalty']} over the last {pol['repetition_last_n']} tokens, max "
            f"{pol['max_tokens']} tokens, every mode · load {f['load_seconds']:.2f} s"
        )
        lines.append(
            f"  {'mode':14s} {'ms/sampled':>10s} {'mask ms':>8s} {'valid':>7s} {'limit':>6s} "
            f"{'valid trees/s':>13s} {'tokens/tree':>11s} {'sampled/tree':>12s} {'prefill s':>9s}"
        )
        for mode in MODES:
            m = f["modes"].get(mode)
            if m is None:
                continue
            lines.append(
                f"  {mode:14s} {m['ms_per_sampled_token']:10.1f} "
                f"{_cell(m['mask_ms_per_sampled_token'], '8.2f'):>8s} "
                f"{m['valid']:>3d}/{m['trees']:<3d} {m['hit_token_limit']:>6d} "
                f"{m['valid_trees_per_s']:13.3f} {m['tokens_per_tree']:11.1f} "
                f"{m['sampled_tokens'] / max(1, m['trees']):12.1f} "
                f"{m['prefill_seconds_per_tree']:9.2f}"
            )
        lines.append(
            f"  per sampled token, constrained / unconstrained: "
            f"{f['ms_per_sampled_token_ratio']:.2f}x "
            f"({f['constrained_ms_per_sampled_token']:.1f} vs "
            f"{f['unconstrained_ms_per_sampled_token']:.1f} ms); the grammar on the decoding "
            f"path: mask {f['mask_ms_per_sampled_token']:.3f} ms (computed beside the forward "
            f"pass: {_cell(f['mask_compute_ms_per_sampled_token'], '.3f')} ms), forced-token "
            f"lookup {_cell(f['forced_lookup_ms_per_sampled_token'], '.3f')} ms"
        )
        if "ratio_at_equal_forward_passes" in f:
            c = f["modes"]["constrained"]
            lines.append(
                f"  of a constrained step: forward pass {c['forward_ms_per_sampled_token']:.1f} ms"
                f" ({f['tokens_per_forward_pass']:.1f} tokens per pass), the loop "
                f"{c['loop_ms_per_sampled_token']:.2f} ms (the free loop's: "
                f"{f['modes']['unconstrained']['loop_ms_per_sampled_token']:.2f} ms); at equal "
                f"forward passes constrained / unconstrained = "
                f"{f['ratio_at_equal_forward_passes']:.3f}x"
            )
        if "forward_ms_by_batch" in f:
            cells = ", ".join(f"{b}: {ms:.1f}" for b, ms in f["forward_ms_by_batch"].items())
            lines.append(f"  one forward pass, ms by new tokens in it: {cells}")
        lines.append(
            f"  forced tokens: {f['forced_share']:.0%} of the constrained output, appended "
            f"without sampling: about {f['forced_seconds_saved_per_tree']:.2f} s of sampling "
            "steps saved per tree"
        )
        for base in ("gbnf", "outlines"):
            key = f"valid_trees_vs_{base}"
            if key in f:
                ratio = f[key]
                lines.append(
                    f"  valid trees/s, constrained vs {base}: "
                    + (f"{ratio:.2f}x" if ratio is not None else f"{base} finished no valid tree")
                )
        if "first_tree_cold_seconds" in f:
            lines.append(
                f"  load + first tree: {f['first_tree_cold_seconds']:.2f} s with an empty "
                f"prompt-prefix cache, {f['first_tree_warm_seconds']:.2f} s with it on disk"
                + ("" if f["first_tree_warm_read_prefix"] else " (the prefix was NOT read back)")
            )
    for name, why in figures.get("skipped", {}).items():
        lines.append(f"backend {name}: skipped ({why})")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..generation.backends import backend_name

    tasks, rounds, max_tokens = DEFAULT_TASKS, args.rounds, args.max_tokens
    if args.quick:
        tasks, rounds, max_tokens = DEFAULT_TASKS[:1], 1, 128
    figures: dict[str, Any] = {"backends": {}, "skipped": {}}
    for raw in args.backends.split(","):
        name = backend_name(raw.strip())
        if name == "openai":
            figures["skipped"][name] = "measure a server with scripts/bench_server.py"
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
            outlines=not args.no_outlines,
        )
    print(json.dumps(figures, indent=2) if args.json else report(figures))
    return 0
