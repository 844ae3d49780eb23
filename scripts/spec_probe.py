"""Can the model tell which goals a wording names? A probe of the first half of the problem.

The test-split misses of the tree models look like wording: "patrol the east zone" gets the
tree of ``aggregate:east``. This probe takes the trees away. It trains a LoRA adapter on the
embedded base to answer a task's *goal string* (``cover:east``, ``aggregate:beacon,avoid:hazard``)
for template prompts of every task spec of a suite (train split and test specs, as the adapt
loop sees them: specs, never the hand-written prompts), then reads, with greedy decoding, the
goal string it writes for

* the suite's hand-written test prompts (never trained on),
* fresh template prompts of the test specs and of the train specs (other seeds, none trained on),

beside the floors: the most frequent answer, and the untrained base on the same chat prompt.
A written answer counts when it parses (``sim.tasks.get_task``) to the prompt's task. Nothing is
simulated and no tree is written: a high figure on the hand-written prompts says a model that
first names the goals and then writes a tree for them could reach it; a low one says the words
themselves are what a model this size does not learn from these templates.

    python scripts/spec_probe.py --env Zones-v0 --suite zones-v0 --per-style 8 --epochs 3 \\
        --out runs/spec-probe

prints the table and writes ``--out``/probe.json (and the adapter under ``--out``/adapter).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter, defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from minions.generation.goals import goal_messages as messages
from sim.suites import get_suite
from trainers.goals import GoalsConfig, canonical, goal_rows, train_goal_adapter


def template_rows(
    tasks: Sequence[Any], per_style: int, env: str, seed: int, skip: set[str]
) -> list[tuple[str, str]]:
    """``trainers.goals.goal_rows``: the answer is the task's composition, never its name."""
    return goal_rows(tasks, GoalsConfig(env=env, per_style=per_style, seed=seed), skip=skip)


def train(
    lm: Any, tok: Any, rows: list[tuple[str, str]], epochs: float, lr: float, batch: int, seed: int
) -> list[float]:
    """``trainers.goals.train_goal_adapter`` (what ``minions train goals`` trains)."""
    return train_goal_adapter(
        lm, tok, rows, GoalsConfig(epochs=epochs, lr=lr, batch=batch, seed=seed)
    )


def goal_strings(env: str) -> list[str]:
    """Every goal string of a (part, area) world: each part absent, picked up, delivered to an
    area or never touched, with one goal at least that is not a negation."""
    import itertools

    from sim.tasks import env_goals

    parts, areas = env_goals(env)
    if not parts:
        raise SystemExit(f"--constrain: {env} has no (part, area) goals to enumerate")
    choices = [[None, p, f"!{p}", *(f"{p}:{a}" for a in areas)] for p in parts]
    out = set()
    for pick in itertools.product(*choices):
        goals = [g for g in pick if g]
        if goals and any(not g.startswith("!") for g in goals):
            name = canonical(",".join(goals), env)
            if name:
                out.add(name)
    return sorted(out)


def trie_of(tok: Any, strings: list[str]) -> dict[tuple[int, ...], set[int]]:
    """Prefix (token ids) -> the tokens that may follow it, over ``strings`` then the end."""
    allowed: dict[tuple[int, ...], set[int]] = {}
    for text in strings:
        ids = tok(text, add_special_tokens=False)["input_ids"] + [tok.eos_token_id]
        for i in range(len(ids)):
            allowed.setdefault(tuple(ids[:i]), set()).add(ids[i])
    return allowed


def answers(
    lm: Any, tok: Any, texts: list[str], desc: str, only: list[str] | None = None
) -> list[str]:
    """Greedy answers; with ``only``, each is one of those strings (a token trie)."""
    import torch

    trie = trie_of(tok, only) if only else None
    out = []
    for text in tqdm(texts, desc=desc, unit="prompt"):
        prompt = tok.apply_chat_template(messages(text), tokenize=False, add_generation_prompt=True)
        ids = tok(prompt, return_tensors="pt", add_special_tokens=False)
        start = ids["input_ids"].shape[1]
        extra: dict[str, Any] = {}
        if trie is not None:

            def allow(_: int, sofar: Any, start: int = start) -> list[int]:
                assert trie is not None
                return sorted(trie.get(tuple(sofar[start:].tolist()), {tok.eos_token_id}))

            extra["prefix_allowed_tokens_fn"] = allow
        with torch.no_grad():
            gen = lm.generate(
                **ids, max_new_tokens=24, do_sample=False, pad_token_id=tok.eos_token_id, **extra
            )
        out.append(tok.decode(gen[0, ids["input_ids"].shape[1] :], skip_special_tokens=True))
    return out


def score(written: list[str], truth: list[str], env: str) -> dict[str, Any]:
    per_task: dict[str, list[int]] = defaultdict(list)
    for text, task in zip(written, truth, strict=True):
        per_task[task].append(int(canonical(text, env) == canonical(task, env)))
    hits = sum(sum(v) for v in per_task.values())
    return {
        "accuracy": hits / max(1, len(truth)),
        "n": len(truth),
        "per_task": {t: sum(v) / len(v) for t, v in sorted(per_task.items())},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--env", default="Zones-v0")
    ap.add_argument("--suite", default="zones-v0")
    ap.add_argument("--model", default="smollm2-135m", help="the base (embedded GGUF or a dir)")
    ap.add_argument("--per-style", type=int, default=8, help="training prompts per spec and style")
    ap.add_argument("--probe-per-style", type=int, default=2, help="fresh probe prompts per style")
    ap.add_argument("--epochs", type=float, default=3.0)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--lora-r", type=int, default=16)
    ap.add_argument(
        "--specs",
        choices=["all", "train"],
        default="all",
        help="train on the train split's specs and the test specs (all, as the adapt loop "
        "sees them) or on the train split's alone (train: every test goal string is new)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--out", type=Path, default=Path("runs/spec-probe"))
    ap.add_argument(
        "--load-adapter",
        type=Path,
        default=None,
        help="read this trained adapter instead of training one (the same rows are built)",
    )
    ap.add_argument(
        "--constrain",
        action="store_true",
        help="answers restricted to the world's goal strings (every valid composition of its "
        "parts and areas, not the suite's specs); (part, area) worlds only",
    )
    args = ap.parse_args()

    import torch
    from peft import LoraConfig, get_peft_model

    from minions.generation.backends.hf import load_pretrained

    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    suite = get_suite(args.suite)
    hand = [(p.text, t.name) for t, p in suite.test_prompts()]
    skip = {text for text, _ in hand}
    specs = [*suite.split("train"), *(suite.split("test") if args.specs == "all" else [])]
    rows = template_rows(specs, args.per_style, args.env, args.seed, skip)
    skip |= {text for text, _ in rows}
    fresh_test = template_rows(suite.split("test"), args.probe_per_style, args.env, 777, skip)
    fresh_train = template_rows(suite.split("train"), args.probe_per_style, args.env, 778, skip)
    print(
        f"{len(rows)} training rows over {len(specs)} specs; probes: {len(hand)} hand-written, "
        f"{len(fresh_test)} fresh test-spec templates, {len(fresh_train)} fresh train-spec"
    )

    tok, lm = load_pretrained(args.model)
    sets = {
        "hand-written": hand,
        "template, test specs": fresh_test,
        "template, train specs": fresh_train,
    }
    figures: dict[str, Any] = {}
    only = goal_strings(args.env) if args.constrain else None
    base_hand = answers(lm, tok, [t for t, _ in hand], "base", only)
    figures["base"] = {
        "hand-written": score(base_hand, [a for _, a in hand], args.env),
        "examples": base_hand[:5],
    }
    common = Counter(answer for _, answer in rows).most_common(1)[0][0]
    figures["most frequent"] = {
        name: score([common] * len(items), [a for _, a in items], args.env)
        for name, items in sets.items()
    }
    lora = LoraConfig(
        r=args.lora_r,
        lora_alpha=2 * args.lora_r,
        lora_dropout=0.0,
        task_type="CAUSAL_LM",
        target_modules=[
            "q_proj",
            "k_proj",
            "v_proj",
            "o_proj",
            "gate_proj",
            "up_proj",
            "down_proj",
        ],
    )
    losses: list[float] = []
    train_s = 0.0
    args.out.mkdir(parents=True, exist_ok=True)
    if args.load_adapter is not None:
        from peft import PeftModel

        lm = PeftModel.from_pretrained(lm, str(args.load_adapter)).eval()
    else:
        lm = get_peft_model(lm, lora)
        started = time.perf_counter()
        losses = train(lm, tok, rows, args.epochs, args.lr, args.batch, args.seed)
        train_s = time.perf_counter() - started
        lm.save_pretrained(args.out / "adapter")
    trained: dict[str, Any] = {}
    written: dict[str, list[str]] = {}
    for name, items in sets.items():
        written[name] = answers(lm, tok, [t for t, _ in items], name, only)
        trained[name] = score(written[name], [a for _, a in items], args.env)
    figures["trained"] = trained
    misses = [
        {"prompt": t, "task": a, "wrote": w}
        for (t, a), w in zip(hand, written["hand-written"], strict=True)
        if canonical(w, args.env) != canonical(a, args.env)
    ]
    print(
        f"\ntrained {train_s:.0f} s, {len(losses)} steps, last loss "
        f"{sum(losses[-10:]) / max(1, min(10, len(losses))):.3f}"
    )
    print("| answers | " + " | ".join(sets) + " |\n|" + " --- |" * (len(sets) + 1))
    for label in ("trained", "most frequent"):
        cells = [
            f"{100 * figures[label][n]['accuracy']:.1f} ({figures[label][n]['n']})" for n in sets
        ]
        print(f"| {label} | " + " | ".join(cells) + " |")
    print(f"| untrained base | {100 * figures['base']['hand-written']['accuracy']:.1f} | | |")
    print("\nhand-written, per task:")
    for task, acc in trained["hand-written"]["per_task"].items():
        print(f"  {task}: {100 * acc:.0f}%")
    (args.out / "probe.json").write_text(
        json.dumps(
            {
                "args": {k: str(v) for k, v in vars(args).items()},
                "rows": len(rows),
                "train_seconds": train_s,
                "losses": losses[::10],
                **figures,
                "misses": misses,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
