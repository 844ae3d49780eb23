"""Goals-first models: the model names a task's goals, the simulator's search supplies the tree.

A goals-first model directory is a trained adapter directory (``minions.json``, ``adapter.gguf``,
peft files) with a *goal library* beside it (``goals.json``, :data:`minions.generation.goals.
LIBRARY_FILE`): for each task spec the model was built for, the best tree the simulator-guided
search (:class:`trainers.datasets.search.Search`, ``specs=True``) found on training seeds. Asked
for a tree, the model writes a goal string under a grammar that admits the library's goal
strings only; the tree is the library's tree for it (:class:`minions.generation.generate.
TreeGenerator` does both steps). So every answer is a tree the simulator found for the goals
named, validated like any other.

It is built from task specs alone, as ``minions train adapt`` is: template prompts for each
spec (``trainers.datasets.templates``, never a suite's hand-written test prompt nor a near-copy
of one) teach the adapter the goal strings, and the search, on seeds 0-3 and its own final
seeds (never an evaluation seed), finds the trees. :func:`build_goals_model` is ``minions train
goals``; every stage resumes (the search from its cache, the adapter when it is written).
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Callable, Sequence, Set
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import minions
from minions.core.errors import ConfigError
from minions.generation.backends.lora import GGUF_ARCHS, GGUF_FILE, AdapterInfo, export_peft_dir
from minions.generation.goals import LIBRARY_FILE, GoalLibrary, goal_messages

LORA_TARGETS = ("q_proj", "k_proj", "v_proj", "o_proj", "gate_proj", "up_proj", "down_proj")


@dataclass(frozen=True)
class GoalsConfig:
    """How a goals-first model is built (``minions train goals``)."""

    env: str = "Zones-v0"
    suite: str = ""
    """the benchmark suite whose specs the model is built for (empty: the environment's first)"""
    model: str = "smollm2-135m"
    specs: str = "all"
    """``all``: the suite's train tasks and its test specs (as ``adapt`` is given them);
    ``train``: the train tasks only (every test goal string is then new to the model)"""
    per_style: int = 8
    """template prompts per spec and prompt style"""
    epochs: float = 3.0
    lr: float = 1e-3
    batch: int = 8
    lora_r: int = 16
    seed: int = 0
    initial: int = 800
    generations: int = 80
    children: int = 32
    search_seeds: tuple[int, ...] = (0, 1, 2, 3)
    rounds: int = 2
    """search rounds: each after the first searches again, from the trees found, for the specs
    whose tree fails on one of the search's final seeds or of :data:`JUDGE_SEEDS`"""
    retry_seeds: tuple[int, ...] = (0, 1, 2, 3, 4, 5, 6, 7)
    """the seeds a later round's search simulates candidates on (more than round 1's: a tree
    that passes four seeds by luck is what a later round is for)"""
    retry_keep: int = 6
    """a later round's candidates per spec, each judged on :data:`JUDGE_SEEDS` against the tree
    it would replace"""
    tasks: tuple[str, ...] = ()
    """with ``all``: only these of the suite's test tasks (empty: every one)"""
    composed: bool = True
    """where the environment composes readable trees (:func:`trainers.datasets.compose.
    has_composer`: foraging), a *train* spec takes its composed tree when that succeeds on every
    final seed, and the search starts from the train tasks' composed trees; a test spec's tree
    always comes from the search"""
    adapt_from: str = ""
    """a goals-first model (its directory, or a shipped one's name: ``foraging-goals``,
    ``zones-goals``) to adapt to the goal strings it lacks: its library is kept, only the new
    goal strings are searched (starting from its trees as well), and its adapter goes on training
    on the new specs' template rows beside a replay of its own (``replay``)"""
    replay: float = 1.0
    """with ``adapt_from``: template rows of the model's own goal strings replayed, per new row,
    so that what it knew is not forgotten"""
    library_from: str = ""
    """a goals-first model (directory or shipped name) whose trees the library takes for the goal
    strings it has, instead of searching them (a later round still searches any of them that
    fails a final or a judge seed): a new adapter over a known library"""

    def __post_init__(self) -> None:
        from sim.env import registry

        if self.env not in registry:
            raise ConfigError(f"unknown environment {self.env!r}; see `minions env list`")
        if not self.suite:
            from sim.suites import suites_of

            suites = suites_of(self.env)
            if not suites:
                raise ConfigError(f"{self.env} has no benchmark suite; name one with --suite")
            object.__setattr__(self, "suite", suites[0].name)
        if self.specs not in ("all", "train"):
            raise ConfigError(f"specs must be 'all' or 'train', got {self.specs!r}")
        for name in (
            "per_style",
            "batch",
            "lora_r",
            "initial",
            "generations",
            "children",
            "rounds",
            "retry_keep",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.epochs <= 0 or self.lr <= 0:
            raise ConfigError("epochs and lr must be > 0")
        if not self.replay >= 0:
            raise ConfigError(f"replay must be >= 0, got {self.replay}")
        if not self.search_seeds or not self.retry_seeds:
            raise ConfigError("search_seeds and retry_seeds must name at least one seed")
        from sim.suites import check_train_seeds

        check_train_seeds([*self.search_seeds, *self.retry_seeds], what="search seeds")


def canonical(text: str, env: str) -> str | None:
    """The composition a goal string names, or None when it does not parse."""
    from sim.tasks import get_task

    try:
        return str(get_task(text.strip(), env=env).composition)
    except (ConfigError, ValueError, KeyError):
        return None


def suite_specs(cfg: GoalsConfig) -> list[Any]:
    """The suite tasks the model is built for (train tasks, and the test specs with ``all``)."""
    from sim.suites import get_suite

    suite = get_suite(cfg.suite)
    if suite.env != cfg.env:
        raise ConfigError(f"suite {cfg.suite!r} is for {suite.env}, not {cfg.env}")
    test = list(suite.split("test")) if cfg.specs == "all" else []
    if cfg.tasks:
        unknown = sorted(set(cfg.tasks) - {t.name for t in test})
        if unknown:
            raise ConfigError(f"not test tasks of {cfg.suite} here: {', '.join(unknown)}")
        test = [t for t in test if t.name in cfg.tasks]
    return [*suite.split("train"), *test]


def goal_rows(
    tasks: Sequence[Any], cfg: GoalsConfig, *, seed: int | None = None, skip: Set[str] = frozenset()
) -> list[tuple[str, str]]:
    """(template prompt, goal string) rows: ``per_style`` prompts per task and register (the
    three styles, and the extra registers where the world's writer has them:
    :func:`sim.tasks.prompt_styles`), none in ``skip`` nor a near-copy of one (the dataset
    templates' leakage rule)."""
    from sim.tasks import prompt_styles
    from trainers.datasets.recipe import task_seed
    from trainers.datasets.templates import prompts_for

    rows = []
    avoid = tuple(skip)
    base = cfg.seed if seed is None else seed
    for task in tasks:
        answer = canonical(task.name, cfg.env)
        if answer is None:
            raise ConfigError(f"task {task.name!r} has no goal string in {cfg.env}")
        for style in prompt_styles(cfg.env):
            s = task_seed(base, f"spec/{task.name}/{style}")
            for text in prompts_for(
                task.task, style, cfg.per_style, env=cfg.env, seed=s, avoid=avoid
            ):
                if text not in skip:
                    rows.append((text, answer))
    return rows


def test_prompts(suite: str) -> set[str]:
    from sim.suites import get_suite

    return {p.text for _, p in get_suite(suite).test_prompts()}


# ----- the library: one searched tree per goal string ------------------------------------------


def composed_start(tasks: Sequence[Any], cfg: GoalsConfig) -> tuple[dict[str, Any], list[str]]:
    """The environment's composed trees for the *train* tasks among ``tasks``: per goal string,
    the one that succeeds on every final seed (a :class:`~trainers.datasets.search.Found`), and
    every composed variant, the search's starting trees. Nothing without a composer or with
    ``composed`` off; a test task is never composed for."""
    from sim.suites import get_suite
    from trainers.datasets.compose import candidates, compose, has_composer
    from trainers.datasets.search import SearchConfig, resolve

    if not cfg.composed or not has_composer(cfg.env):
        return {}, []
    train = [t.task for t in tasks if t.split == "train"]
    if not train:
        return {}, []
    steps = get_suite(cfg.suite).steps
    kept = compose(
        train, env=cfg.env, seeds=SearchConfig().final_seeds, steps=steps, min_success=1.0
    )
    found = {str(canonical(name, cfg.env)): items[0] for name, items in kept.items() if items}
    _, _, prims = resolve(None, None, cfg.env)
    donors = list(dict.fromkeys(x for t in train for x in candidates(t, prims, cfg.env)))
    return found, donors


def goals_model_dir(name: str) -> Path:
    """A goals-first model directory: a shipped one's name (``foraging-goals``) or a path."""
    from minions.generation.models import SHIPPED_GOALS

    return SHIPPED_GOALS.get(name, Path(name))


def library_start(cfg: GoalsConfig, specs: Sequence[str]) -> dict[str, Any]:
    """``cfg.library_from``'s trees for those of ``specs`` it has, as the search's start (each
    simulated on the search's final seeds here, not taken from the file)."""
    from sim.suites import get_suite
    from trainers.datasets.search import Found, SearchConfig
    from trainers.evaluate import simulate_all, task_scorer

    directory = goals_model_dir(cfg.library_from)
    library = GoalLibrary.of_model(directory) if directory.is_dir() else None
    if library is None:
        raise ConfigError(f"--library-from {cfg.library_from}: no {LIBRARY_FILE} there")
    if library.env != cfg.env:
        raise ConfigError(
            f"--library-from {cfg.library_from} is a library for {library.env}, not {cfg.env}"
        )
    pairs = [(s, library.trees[s]) for s in specs if s in library.trees]
    seeds = SearchConfig().final_seeds
    runs = simulate_all([t for _, t in pairs], seeds, get_suite(cfg.suite).steps, cfg.env)
    scorer = task_scorer(cfg.env)
    start = {}
    for (spec, tree), metrics in zip(pairs, runs, strict=True):
        success, score = _success_and_score(spec, metrics, scorer)
        start[spec] = Found(
            task=spec,
            xml=tree,
            score=score,
            success_rate=success,
            seeds=tuple(seeds),
            metrics=tuple(m or {} for m in metrics),
            nodes=0,
        )
    return start


def search_library(
    specs: Sequence[str],
    cfg: GoalsConfig,
    *,
    cache: Path | None = None,
    progress: bool = True,
    start: dict[str, Any] | None = None,
    donors: Sequence[str] = (),
    sources: dict[str, str] | None = None,
) -> GoalLibrary:
    """The best tree the search finds for each spec, on training seeds only.

    Round 1 searches every spec not in ``start`` (trees already found, e.g. the train specs'
    composed trees of :func:`composed_start`) at once, from the sampled trees and ``donors``;
    each later round (``cfg.rounds``) searches again the specs whose tree fails one of the final
    seeds or of :data:`JUDGE_SEEDS` (training seeds as well), with the next search seed, on
    ``cfg.retry_seeds`` and starting from the trees found; of its ``cfg.retry_keep`` trees per
    spec the best on the judge seeds replaces the old tree only when it does better there.
    ``info["found"][spec]["judge_success"]`` is each kept tree's success on the judge seeds, and
    ``["source"]`` where the tree came from (``sources``' label for a ``start`` tree, default
    ``composed``; ``search``)."""
    from sim.suites import get_suite
    from trainers.datasets.search import Search, SearchConfig

    suite = get_suite(cfg.suite)
    config = SearchConfig(
        steps=suite.steps,
        seeds=tuple(cfg.search_seeds),
        initial=cfg.initial,
        generations=cfg.generations,
        children=cfg.children,
        keep=1,
    )
    started = time.perf_counter()
    best: dict[str, Any] = {s: f for s, f in (start or {}).items() if s in specs}
    sources = {s: (sources or {}).get(s, "composed") for s in best}
    rounds: list[dict[str, Any]] = []
    judged_memo: Merits = {}  # each (spec, tree) simulated on the judge seeds once
    for r in range(1, cfg.rounds + 1):
        todo = [s for s in specs if s not in best] if r == 1 else []
        if not todo:
            judged = _judge(best, cfg, suite.steps, judged_memo)
            todo = [s for s in specs if _weak(best.get(s), judged.get(s))]
        if not todo:
            break
        t0 = time.perf_counter()
        later = r > 1 or all(s in best for s in todo)
        result = Search(
            todo,
            env=cfg.env,
            config=replace(config, seeds=tuple(cfg.retry_seeds), keep=cfg.retry_keep)
            if later
            else config,
            seed=r - 1,
            specs=True,
            cache=None if cache is None else cache.with_name(_round_name(cache.name, r)),
            progress=progress,
            initial_trees=list(dict.fromkeys([*donors, *(best[s].xml for s in todo if s in best)])),
        ).run()
        found = _all_found(result, todo, cfg.env)
        fresh = {s: items[0] for s, items in found.items() if s not in best}
        again = {s: items for s, items in found.items() if s in best}
        replaced = _keep_better(best, again, cfg, suite.steps, judged_memo) if again else []
        best.update(fresh)
        sources.update({s: "search" for s in [*fresh, *replaced]})
        rounds.append(
            {
                "round": r,
                "specs": todo,
                "seeds": list(cfg.retry_seeds if later else config.seeds),
                "replaced": replaced,
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
    judged = _judge(best, cfg, suite.steps, judged_memo)
    missing = sorted(set(specs) - set(best))
    if not best:
        raise ConfigError(f"the search found no tree for any of {missing}")
    return GoalLibrary(
        env=cfg.env,
        trees={k: v.xml for k, v in best.items()},
        info={
            "suite": cfg.suite,
            "steps": suite.steps,
            "search": {
                "seeds": list(config.seeds),
                "final_seeds": list(config.final_seeds),
                "judge_seeds": list(JUDGE_SEEDS),
                "initial": config.initial,
                "generations": config.generations,
                "children": config.children,
                "rounds": rounds,
                "seconds": round(time.perf_counter() - started, 1),
            },
            "found": {
                k: {
                    "success": v.success_rate,
                    "score": v.score,
                    "seeds": list(v.seeds),
                    "judge_success": judged[k][0],
                    "source": sources[k],
                }
                for k, v in best.items()
            },
            "donors": len(donors),
            "unsolved": missing,
        },
    )


JUDGE_SEEDS = tuple(range(200, 212))
"""Training seeds on which a later round's tree must beat the earlier one to replace it."""


def _round_name(name: str, r: int) -> str:
    if r == 1:
        return name
    stem, dot, ext = name.partition(".")
    return f"{stem}-round{r}{dot}{ext}"


def _weak(found: Any, judged: tuple[float, float] | None) -> bool:
    """A spec's tree is weak when it fails a final seed or a judge seed."""
    return found is None or found.success_rate < 1.0 or judged is None or judged[0] < 1.0


def _all_found(result: Any, specs: Sequence[str], env: str) -> dict[str, list[Any]]:
    """Each spec's :class:`~trainers.datasets.search.Found` trees, best first (the search
    names a registered task by its name, so its keys are mapped to goal strings)."""
    by_goals: dict[str | None, list[Any]] = {}
    for name, items in result.found.items():
        by_goals.setdefault(canonical(name, env), []).extend(items)
    return {
        spec: sorted(by_goals[spec], key=lambda f: (-f.success_rate, -f.score))
        for spec in specs
        if by_goals.get(spec)
    }


Merits = dict[tuple[str, str], tuple[float, float]]
"""(spec, tree) -> its (exact success, mean score) on :data:`JUDGE_SEEDS`."""


def _success_and_score(
    spec: str, metrics: Sequence[Any], scorer: Callable[[str, Any], tuple[bool, float]]
) -> tuple[float, float]:
    """(exact success, mean score) of one tree's runs on several seeds (a crashed run: neither)."""
    judged = [scorer(spec, m) if m is not None else (False, 0.0) for m in metrics]
    return (
        sum(ok for ok, _ in judged) / len(judged),
        sum(score for _, score in judged) / len(judged),
    )


def _merits(
    pairs: Sequence[tuple[str, str]], cfg: GoalsConfig, steps: int, memo: Merits | None = None
) -> list[tuple[float, float]]:
    """(exact success, mean score) of each (spec, tree) on :data:`JUDGE_SEEDS`: those not in
    ``memo`` simulated in one batch and added to it."""
    from trainers.evaluate import simulate_all, task_scorer

    memo = {} if memo is None else memo
    todo = list(dict.fromkeys(p for p in pairs if p not in memo))
    if todo:
        scorer = task_scorer(cfg.env)
        runs = simulate_all([tree for _, tree in todo], JUDGE_SEEDS, steps, cfg.env)
        for (spec, tree), metrics in zip(todo, runs, strict=True):
            memo[(spec, tree)] = _success_and_score(spec, metrics, scorer)
    return [memo[p] for p in pairs]


def _judge(
    best: dict[str, Any], cfg: GoalsConfig, steps: int, memo: Merits | None = None
) -> dict[str, tuple[float, float]]:
    """Every spec's tree on the judge seeds."""
    specs = sorted(best)
    merits = _merits([(s, best[s].xml) for s in specs], cfg, steps, memo)
    return dict(zip(specs, merits, strict=True))


def _keep_better(
    best: dict[str, Any],
    found: dict[str, list[Any]],
    cfg: GoalsConfig,
    steps: int,
    memo: Merits | None = None,
) -> list[str]:
    """Put a spec's best new tree in ``best`` where it beats the old one on the judge seeds."""
    pairs = [(spec, f.xml) for spec, items in found.items() for f in items]
    pairs += [(spec, best[spec].xml) for spec in found if spec in best]
    merit = dict(zip(pairs, _merits(pairs, cfg, steps, memo), strict=True))
    replaced = []
    for spec, items in found.items():
        old = merit[(spec, best[spec].xml)] if spec in best else (-1.0, -1.0)
        top = max(items, key=lambda f: merit[(spec, f.xml)])  # the first of equals: search order
        if merit[(spec, top.xml)] > old:
            best[spec] = top
            replaced.append(spec)
    return replaced


# ----- the adapter: task wording -> goal string -----------------------------------------------


def _encode(tok: Any, text: str, answer: str) -> tuple[list[int], list[int]]:
    """Token ids of the chat prompt and answer, and labels (-100 on the prompt)."""
    prompt = tok.apply_chat_template(
        goal_messages(text), tokenize=False, add_generation_prompt=True
    )
    p_ids = tok(prompt, add_special_tokens=False)["input_ids"]
    a_ids = tok(answer + tok.eos_token, add_special_tokens=False)["input_ids"]
    return p_ids + a_ids, [-100] * len(p_ids) + a_ids


def train_goal_adapter(
    lm: Any,
    tok: Any,
    rows: Sequence[tuple[str, str]],
    cfg: GoalsConfig,
    *,
    progress: bool = True,
) -> list[float]:
    """LoRA on ``rows`` (answers only in the loss), a linear decay; the loss of every step."""
    import torch
    from tqdm import tqdm

    data = [_encode(tok, text, answer) for text, answer in rows]
    if not data:
        raise ConfigError("no goal rows to train on")
    opt = torch.optim.AdamW([p for p in lm.parameters() if p.requires_grad], lr=cfg.lr)
    steps = max(1, int(cfg.epochs * len(data) / cfg.batch))
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: max(0.0, 1 - i / steps))
    rng = random.Random(cfg.seed)
    order: list[int] = []
    losses: list[float] = []
    lm.train()
    pad = tok.pad_token_id if tok.pad_token_id is not None else tok.eos_token_id
    for _ in tqdm(range(steps), desc="goals adapter", unit="step", disable=not progress):
        if len(order) < cfg.batch:
            more = list(range(len(data)))
            rng.shuffle(more)
            order += more
        pick, order = order[: cfg.batch], order[cfg.batch :]
        width = max(len(data[i][0]) for i in pick)
        ids = torch.full((len(pick), width), pad)
        labels = torch.full((len(pick), width), -100)
        mask = torch.zeros((len(pick), width), dtype=torch.long)
        for row, i in enumerate(pick):
            x, y = data[i]
            ids[row, : len(x)] = torch.tensor(x)
            labels[row, : len(y)] = torch.tensor(y)
            mask[row, : len(x)] = 1
        loss = lm(input_ids=ids, attention_mask=mask, labels=labels).loss
        loss.backward()
        opt.step()
        sched.step()
        opt.zero_grad()
        losses.append(float(loss.detach()))
    lm.eval()
    return losses


def peft_model(lm: Any, cfg: GoalsConfig) -> Any:
    from peft import LoraConfig, get_peft_model

    return get_peft_model(
        lm,
        LoraConfig(
            r=cfg.lora_r,
            lora_alpha=2 * cfg.lora_r,
            lora_dropout=0.0,
            task_type="CAUSAL_LM",
            target_modules=list(LORA_TARGETS),
        ),
    )


def save_goals_adapter(lm: Any, out: Path, cfg: GoalsConfig, **extra: Any) -> Path:
    """peft files, ``minions.json`` and ``adapter.gguf`` of a goals adapter into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    lm.save_pretrained(str(out))
    from .sft import _heads

    base = lm.get_base_model() if hasattr(lm, "get_base_model") else lm
    AdapterInfo(
        base=cfg.model,
        prompt_format="chat",
        version=minions.__version__,
        extra={
            "heads": _heads(base),
            "arch": GGUF_ARCHS.get(str(base.config.model_type)),
            "lora_r": cfg.lora_r,
            "lora_alpha": 2 * cfg.lora_r,
            "goals_first": True,
            "sampling": {"repetition_penalty": 1.0},
            **extra,
        },
    ).save(out)
    export_peft_dir(out, out / GGUF_FILE)
    return out


# ----- adapting a goals-first model to new goal strings ---------------------------------------


@dataclass(frozen=True)
class Source:
    """The goals-first model ``adapt_from`` names."""

    directory: Path
    library: GoalLibrary
    lora_r: int
    adapted_tasks: tuple[str, ...]


def adapt_source(cfg: GoalsConfig) -> Source:
    """The model to adapt, checked: a goals-first model of ``cfg.env`` over ``cfg.model``."""
    directory = goals_model_dir(cfg.adapt_from)
    library = GoalLibrary.of_model(directory) if directory.is_dir() else None
    if library is None or not (directory / GGUF_FILE).is_file():
        raise ConfigError(
            f"--adapt-from {cfg.adapt_from}: not a goals-first model directory (it needs "
            f"{LIBRARY_FILE} and {GGUF_FILE}; `minions train goals` writes one)"
        )
    if library.env != cfg.env:
        raise ConfigError(
            f"--adapt-from {cfg.adapt_from} is a model for {library.env}, not {cfg.env}"
        )
    info = AdapterInfo.load(directory)
    if info.base != cfg.model:
        raise ConfigError(f"--adapt-from {cfg.adapt_from} is over {info.base}, not {cfg.model}")
    try:
        lora_r = int(json.loads((directory / "adapter_config.json").read_text())["r"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{directory}/adapter_config.json: no LoRA rank ({exc})") from None
    extra = dict(info.extra or {})
    return Source(directory, library, lora_r, tuple(extra.get("adapted_tasks") or ()))


def replay_rows(
    source: Source, cfg: GoalsConfig, new_rows: int, *, skip: Set[str] = frozenset()
) -> list[tuple[str, str]]:
    """``cfg.replay`` × ``new_rows`` template rows of the goal strings ``source`` already names
    (the suite's tasks for them, with other template draws than a first build's), sampled."""
    from sim.suites import get_suite

    suite = get_suite(cfg.suite)
    known = set(source.library.trees)
    tasks = [t for t in suite.tasks if canonical(t.name, cfg.env) in known]
    rows = goal_rows(tasks, cfg, seed=cfg.seed + 1, skip=skip)
    want = min(len(rows), round(cfg.replay * new_rows))
    return random.Random(cfg.seed).sample(rows, want)


def _with_known(library: GoalLibrary, source: Source) -> GoalLibrary:
    """The adapted library: ``source``'s trees, and the new goal strings' searched ones."""
    info = dict(library.info)
    info["found"] = {**source.library.info.get("found", {}), **info.get("found", {})}
    info["adapted_from"] = {"model": str(source.directory), "specs": sorted(source.library.trees)}
    return GoalLibrary(env=library.env, trees={**source.library.trees, **library.trees}, info=info)


# ----- the whole build ------------------------------------------------------------------------


def build_goals_model(
    cfg: GoalsConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> Path:
    """Train the goals adapter and search the library into ``out`` (``minions train goals``).

    With ``cfg.adapt_from`` it adapts that model instead: the specs it has no goal string for
    (``--tasks``) get template rows and a search (from its trees too), its adapter trains on on
    those rows and a replay of its own specs' rows, and ``out`` holds its library with the new
    trees (``goals-build.json``: ``adapted_from``).

    Resumable: with ``resume`` a written adapter is kept, and the search replays its cache
    (``out/search-cache.jsonl``) without simulating again."""
    import torch

    from minions.generation.backends.hf import load_pretrained

    out = Path(out)
    if out.exists() and any(out.iterdir()) and not resume:
        raise ConfigError(f"{out} is not empty: pass --resume to go on with it")
    tasks = suite_specs(cfg)
    source = adapt_source(cfg) if cfg.adapt_from else None
    known: dict[str, str] = {} if source is None else dict(source.library.trees)
    if source is not None:
        cfg = replace(cfg, lora_r=source.lora_r)  # the adapter goes on training at its rank
        tasks = [t for t in tasks if canonical(t.name, cfg.env) not in known]
        if not tasks:
            raise ConfigError(
                f"{source.directory} already names every goal string asked for: name the test "
                "tasks to adapt it to with --tasks"
            )
    out.mkdir(parents=True, exist_ok=True)
    new_specs = sorted({str(canonical(t.name, cfg.env)) for t in tasks})
    specs = sorted({*known, *new_specs})
    started = time.perf_counter()
    record: dict[str, Any] = {"config": _jsonable(cfg), "specs": specs}
    if source is not None:
        record["adapted_from"] = {"model": str(source.directory), "new_specs": new_specs}

    if not (resume and (out / GGUF_FILE).is_file() and (out / "goals-train.json").is_file()):
        torch.manual_seed(cfg.seed)
        skip = test_prompts(cfg.suite)
        rows = goal_rows(tasks, cfg, skip=skip)
        replayed = [] if source is None else replay_rows(source, cfg, len(rows), skip=skip)
        log(
            f"goals adapter: {len(rows)} template rows over {len(new_specs)} specs"
            + (f", {len(replayed)} replayed of {source.directory}'s" if source else "")
        )
        tok, lm = load_pretrained(cfg.model)
        if source is None:
            lm = peft_model(lm, cfg)
        else:
            from minions.generation.backends.hf import lora_model

            lm = lora_model(lm, source.directory, trainable=True)
        t0 = time.perf_counter()
        losses = train_goal_adapter(lm, tok, [*rows, *replayed], cfg, progress=progress)
        test = {t.name for t in tasks if t.split == "test"}
        if source is not None:
            test |= set(source.adapted_tasks)
        # the test specs it was built for, as `adapt` lists them: the experiment marks them
        save_goals_adapter(lm, out, cfg, adapted_tasks=sorted(test))
        (out / "goals-train.json").write_text(
            json.dumps(
                {
                    "rows": len(rows) + len(replayed),
                    "new_rows": len(rows),
                    "replay_rows": len(replayed),
                    "seconds": time.perf_counter() - t0,
                    "losses": losses,
                },
                indent=1,
            )
        )
    else:
        log(f"goals adapter: kept ({out / GGUF_FILE})")

    start, donors = composed_start(tasks, cfg)
    donors = list(dict.fromkeys([*donors, *known.values()]))
    labels: dict[str, str] = {}
    if cfg.library_from:
        reused = library_start(cfg, new_specs)
        log(f"library: {len(reused)} goal strings take {cfg.library_from}'s tree")
        start = {**start, **reused}
        labels = {s: f"library:{cfg.library_from}" for s in reused}
    if start or donors:
        log(
            f"library: {len(start) - len(labels)} train goal strings keep their composed tree; "
            f"the search starts from {len(donors)} trees (composed ones, the adapted model's)"
        )
    log(f"library: searching {len(set(new_specs) - set(start))} goal strings")
    library = search_library(
        new_specs,
        cfg,
        cache=out / "search-cache.jsonl",
        progress=progress,
        start=start,
        donors=donors,
        sources=labels,
    )
    if source is not None:
        library = _with_known(library, source)
    library.save(out / LIBRARY_FILE)
    if library.info["unsolved"]:
        log(
            f"library: the search found no tree for {', '.join(library.info['unsolved'])}; "
            "the model cannot name those goals (search longer: --generations, --initial)"
        )
    record["seconds"] = round(time.perf_counter() - started, 1)
    (out / "goals-build.json").write_text(json.dumps(record, indent=1))
    log(f"wrote {out} ({len(library.trees)} goal strings) in {record['seconds']:.0f} s")
    return out


def _jsonable(cfg: GoalsConfig) -> dict[str, Any]:
    from dataclasses import asdict

    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}
