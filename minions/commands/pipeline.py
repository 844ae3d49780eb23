"""``minions pipeline --env E -o DIR``: the whole loop in one command, resumable at every stage.

Stages, each one ``minions`` command run in a child process (so that its time and peak memory are
its own, and a crash in one stage loses nothing of the others):

1. ``dataset`` — ``minions dataset recipe`` over the environment's training tasks (the suite's
   train split and the compositions no suite holds out): ``compose`` where the environment has a
   composer of readable trees (Foraging), else ``default``, the simulator-guided search from
   sampled trees (no hand-written trees), each tree then cut to the smallest one that does its
   task as well (``--simplify``);
2. ``sft`` — ``minions train sft`` from the untrained embedded model on ``dataset/train.jsonl``;
3. ``eval-sft`` — ``minions experiment run`` on the suite's test split, 0-shot, the untrained base
   beside the SFT model (the floors, best constant tree and random trees, and the ceiling go to
   ``floors.json`` there);
4. ``adapt`` — ``minions train adapt`` from the SFT model on the test tasks' specs (task names
   only: its prompts are written from templates, its seeds lie below the evaluation range; the
   test prompts stay hidden), one iteration at a time while the time budget allows another;
   a spec no sample solves gets a simulator-guided search seeded with the samples (its
   ``--search-generations``), and each iteration trains beside ``adapt_replay_rows`` (100)
   rows of ``dataset/train.jsonl``, so the training tasks keep their trees;
5. ``eval-adapt`` — the same experiment on the adapted model (its table names the adapted tasks).

``--goals-first`` runs two other stages instead: ``goals`` — ``minions train goals`` (an adapter
trained on template prompts of the suite's specs to answer a task's goal string, and the
simulator-guided search's tree for each goal string: :mod:`trainers.goals`) — and
``eval-goals``, the same experiment on that model beside the untrained base.

``DIR/pipeline.json`` records each stage's command, status, seconds and peak memory (the child's
maximum resident set); ``DIR/pipeline.md`` is the same as a table with each stage's figure (rows,
final loss, exact success on the test split). ``DIR/model`` is the last stage's model, which
``minions run --model DIR/model`` and ``minions serve --model DIR/model`` accept. ``--resume``
continues a killed run: finished stages are skipped and the stage that was running continues
where it stopped (every stage resumes on its own: the dataset's simulation cache, the trainer's
checkpoints, the experiment's finished cells).

``--budget-hours H`` is checked before each adapt iteration: another one runs only when the time
spent so far plus the last iteration's and the evaluation's fit in ``H`` hours. ``--tiny`` shrinks
every stage to a smoke test (a few rows, two training steps, one adapt iteration, one test task),
which the tests run end to end.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError

STAGES = ("dataset", "sft", "eval-sft", "adapt", "eval-adapt")
GOAL_STAGES = ("goals", "eval-goals")
BASE = "smollm2-135m"


@dataclass(frozen=True)
class Settings:
    """What each stage gets (the defaults: the shipped Foraging model's recipe and training)."""

    recipe: str = ""
    """``compose`` or ``default``; empty: compose where the environment has a composer."""
    trees: int = 1
    prompts: int = 6
    sim_steps: int = 1000
    cover: bool = True
    epochs: float = 1.0
    max_steps: int = -1
    learning_rate: float = 1e-3
    batch_size: int = 4
    lora_r: int = 8
    threads: int = 2
    adapt_iterations: int = 3
    adapt_k: int = 8
    adapt_max_steps: int = -1
    adapt_learning_rate: float = 5e-4
    adapt_epochs: float = 1.0
    adapt_search_generations: int = 20
    """generations of the adapt loop's search for the specs no sample solves (0: none)"""
    adapt_replay_rows: int = 100
    """rows of the dataset stage's ``train.jsonl`` trained on beside each adapt iteration's
    rows, drawn afresh each iteration, so the training tasks keep their trees (0: none)"""
    eval_seeds: int = 3
    eval_steps: int = 0
    """Simulation steps of the evaluations (0: the suite's own)."""
    eval_tasks: tuple[str, ...] = ()
    """A subset of the test tasks to evaluate and adapt on (empty: all of them)."""
    eval_registers: tuple[str, ...] = ()
    min_success: float = 0.0
    """dataset trees must succeed exactly on this share of the final seeds (0: the best found)"""
    simplify: bool = False
    """the dataset's trees cut to the smallest ones that do as well (``dataset recipe
    --simplify``); the adapt stage simplifies what it keeps either way (its default)"""
    search: tuple[str, ...] = ()
    """extra ``dataset recipe`` arguments for the simulator-guided search"""
    dev: str | None = None
    """``--dev`` of the dataset recipe (None: its default draw; empty: no dev tasks)"""
    extra: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Extra arguments per stage, passed through."""
    goals_first: bool = False
    """the ``goals`` and ``eval-goals`` stages instead of dataset → SFT → adapt"""
    goals: tuple[str, ...] = ()
    """extra ``minions train goals`` arguments"""


TINY_GOALS = (
    "--per-style", "1", "--epochs", "0.5", "--initial", "16", "--generations", "1",
    "--children", "2", "--search-seeds", "0", "--rounds", "1",
)  # fmt: skip
"""``minions train goals`` at smoke-test size."""
TINY = Settings(
    trees=1,
    prompts=1,
    sim_steps=500,
    cover=False,
    max_steps=2,
    batch_size=2,
    lora_r=4,
    threads=1,
    adapt_iterations=1,
    adapt_k=2,
    adapt_max_steps=1,
    adapt_search_generations=1,
    adapt_replay_rows=2,
    eval_seeds=1,
    eval_steps=300,
    eval_registers=("terse",),
    goals=TINY_GOALS,
)


def for_env(settings: Settings, env: str, suite: Any, *, tiny: bool = False) -> Settings:
    """``settings`` for ``env``: an environment without the (part, area) composer gets its
    trees from the simulator-guided search (no hand-written trees), simulated for its suite's
    steps, several successful trees per task and every training task in train (no dev split:
    each task is one of few)."""
    from trainers.datasets.compose import has_composer

    if has_composer(env) or settings.recipe:
        return settings
    # four search seeds: a tree that crosses the hazard on one start in four loses to one
    # that skirts it, so the constraint tasks' trees carry the avoidance
    search: tuple[str, ...] = (
        "--search-seeds", "0,1,2,3", "--initial", "800", "--generations", "80",
        "--children", "32",
    )  # fmt: skip
    if tiny:
        search = ("--initial", "40", "--generations", "2", "--children", "4")
    return replace(
        settings,
        recipe="default",
        cover=False,
        sim_steps=settings.sim_steps if tiny else int(suite.steps),
        trees=settings.trees if tiny else 3,
        prompts=settings.prompts if tiny else 3,
        epochs=settings.epochs if tiny else 3.0,
        min_success=0.0 if tiny else 0.75,
        simplify=True,
        search=search,
        dev="",
        adapt_search_generations=settings.adapt_search_generations if tiny else 40,
        adapt_epochs=settings.adapt_epochs if tiny else 3.0,
    )


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "pipeline",
        help="the whole loop: dataset → SFT → adapt → the suite's experiment, resumable",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--env", default="Foraging-v1", metavar="E", help="environment id")
    parser.add_argument("-o", "--out", required=True, metavar="DIR", help="run directory")
    parser.add_argument("--suite", default=None, help="benchmark suite (default: the env's)")
    parser.add_argument(
        "--budget-hours", type=float, default=3.0, metavar="H", help="time budget (3 h)"
    )
    parser.add_argument("--resume", action="store_true", help="continue a killed run in DIR")
    parser.add_argument("--tiny", action="store_true", help="a smoke test of every stage")
    parser.add_argument(
        "--stop-after", choices=(*STAGES, *GOAL_STAGES), default=None, help="end after this stage"
    )
    parser.add_argument(
        "--goals-first",
        action="store_true",
        help="a goals-first model (train goals, then the experiment) instead of SFT and adapt",
    )
    parser.add_argument(
        "--adapt-iterations", type=int, default=None, metavar="N", help="at most N (3)"
    )
    parser.add_argument(
        "--tasks", default=None, metavar="T;T", help="test tasks to adapt on and evaluate (all)"
    )
    parser.set_defaults(func=run)


# -- the stages' commands -------------------------------------------------------------------


def _suite(env: str, name: str | None) -> Any:
    from sim.suites import get_suite, suites_of

    if name:
        suite = get_suite(name)
        if suite.env != env:
            raise ConfigError(f"suite {name!r} is {suite.env}'s, not {env}'s")
        return suite
    suites = suites_of(env)
    if not suites:
        raise ConfigError(f"{env} has no benchmark suite; the pipeline evaluates on one")
    return suites[0]


def _test_tasks(suite: Any, s: Settings) -> list[str]:
    names = [t.task.name for t in suite.tasks if t.split == "test"]
    if s.eval_tasks:
        unknown = sorted(set(s.eval_tasks) - set(names))
        if unknown:
            raise ConfigError(
                f"not test tasks of {suite.name}: {', '.join(unknown)}; its test tasks: "
                + "; ".join(names)
            )
        names = [n for n in names if n in s.eval_tasks]
    return names


def commands(
    env: str, out: Path, suite: Any, s: Settings, env_arg: str | None = None
) -> dict[str, list[str]]:
    """Each stage's ``minions`` arguments (the adapt stage's ``--iterations`` is set per run);
    ``env_arg`` is what the stages get as ``--env`` (a user's ``file.py:MyEnv``, which each
    child process imports again), by default ``env``."""
    spec = env_arg or env
    from trainers.datasets.compose import has_composer

    recipe = s.recipe or ("compose" if has_composer(env) else "default")
    dataset = [
        "dataset", "recipe", recipe, "-o", str(out / "dataset"), "--trees", str(s.trees),
        "--prompts", str(s.prompts), "--steps", str(s.sim_steps), "--quiet",
    ]  # fmt: skip
    if env != "Foraging-v1":
        dataset += ["--env", spec]
    if s.cover:
        dataset.append("--cover")
    if recipe == "default":
        dataset.append("--from-scratch")
    if s.min_success:
        dataset += ["--min-success", str(s.min_success)]
    if s.simplify:
        dataset.append("--simplify")
    if s.dev is not None:
        dataset += ["--dev", s.dev]
    dataset += list(s.search)
    dev = out / "dataset" / "dev.jsonl"
    has_dev = dev.is_file() and dev.stat().st_size > 0
    sft = [
        "train", "sft", "--data", str(out / "dataset" / "train.jsonl"),
        *(["--dev-data", str(dev)] if has_dev else []), "-o", str(out / "sft"),
        "--model", BASE, "--prompt-format", "compact", "--shots", "0",
        "--epochs", str(s.epochs), "--max-steps", str(s.max_steps),
        "--learning-rate", str(s.learning_rate), "--batch-size", str(s.batch_size),
        "--lora-r", str(s.lora_r), "--lora-alpha", str(2 * s.lora_r),
        "--threads", str(s.threads), "--no-eval",
    ]  # fmt: skip
    if env != "Foraging-v1":
        sft += ["--env", spec]
    tasks = _test_tasks(suite, s)

    def experiment(folder: str, models: str) -> list[str]:
        cmd = [
            "experiment", "run", "-o", str(out / folder), "--suite", suite.name,
            "--split", "test", "--models", models, "--conditions", "constrained",
            "--shots", "0", "--seeds", str(s.eval_seeds), "--env", spec, "--no-progress",
        ]  # fmt: skip
        if s.eval_steps:
            cmd += ["--steps", str(s.eval_steps)]
        if s.eval_tasks:
            cmd += ["--tasks", ";".join(tasks) + ";"]  # ';' splits: compositions hold commas
        if s.eval_registers:
            cmd += ["--registers", ",".join(s.eval_registers)]
        return cmd

    adapt = [
        "train", "adapt", "-o", str(out / "adapt"), "--model", str(out / "sft"),
        "--tasks", ";".join(tasks) + ";", "-k", str(s.adapt_k), "--steps", str(s.sim_steps),
        "--max-steps", str(s.adapt_max_steps), "--learning-rate", str(s.adapt_learning_rate),
        "--lora-r", str(s.lora_r), "--lora-alpha", str(2 * s.lora_r),
        "--threads", str(s.threads), "--dev-trees", "0",
        "--search-generations", str(s.adapt_search_generations), "--epochs", str(s.adapt_epochs),
    ]  # fmt: skip
    if s.adapt_replay_rows:
        adapt += ["--replay", str(out / "dataset" / "train.jsonl")]
        adapt += ["--replay-rows", str(s.adapt_replay_rows)]
    if env != "Foraging-v1":
        adapt += ["--env", spec]
    goals = [
        "train", "goals", "-o", str(out / "goals"), "--suite", suite.name, "--env", spec,
        *s.goals,
    ]  # fmt: skip
    if s.eval_tasks:
        goals += ["--tasks", ";".join(tasks) + ";"]
    cmds = {
        "dataset": dataset,
        "sft": sft,
        "eval-sft": experiment("eval-sft", f"{BASE},{out / 'sft'}"),
        "adapt": adapt,
        "eval-adapt": experiment("eval-adapt", str(out / "adapt" / "model")),
        "goals": goals,
        "eval-goals": experiment("eval-goals", f"{BASE},{out / 'goals'}"),
    }
    for stage, more in s.extra.items():
        cmds[stage] = [*cmds[stage], *more]
    return cmds


# -- running a stage --------------------------------------------------------------------------


def run_child(argv: list[str]) -> tuple[int, float, float]:
    """``minions ARGV`` in a child process: its exit status, seconds and peak memory (MB)."""
    started = time.perf_counter()
    child = subprocess.Popen([sys.executable, "-m", "minions.cli", *argv])
    try:
        _, status, usage = os.wait4(child.pid, 0)
    except BaseException:
        child.kill()
        child.wait()
        raise
    child.returncode = os.waitstatus_to_exitcode(status)
    return child.returncode, time.perf_counter() - started, usage.ru_maxrss / 1024


class Pipeline:
    """The state in ``DIR/pipeline.json`` and the stages run against it."""

    def __init__(
        self,
        out: Path,
        env: str,
        suite: Any,
        settings: Settings,
        budget_h: float,
        env_arg: str | None = None,
    ):
        self.out = out
        self.env = env
        self.env_arg = env_arg or env
        self.suite = suite
        self.settings = settings
        self.budget_s = budget_h * 3600
        self.path = out / "pipeline.json"
        self.cmds = commands(env, out, suite, settings, self.env_arg)
        self.state: dict[str, Any] = {
            "env": env,
            "suite": suite.name,
            "settings": _jsonable(settings),
            "stages": {},
        }

    def load(self) -> None:
        if self.path.is_file():
            saved = json.loads(self.path.read_text())
            if saved.get("env") != self.env or saved.get("suite") != self.suite.name:
                raise ConfigError(
                    f"{self.out} holds a pipeline for {saved.get('env')} / {saved.get('suite')}, "
                    f"not {self.env} / {self.suite.name}"
                )
            # more adapt iterations continue the loop; every other setting must match
            mine = {k: v for k, v in self.state["settings"].items() if k != "adapt_iterations"}
            theirs = {k: v for k, v in saved.get("settings", {}).items() if k != "adapt_iterations"}
            if theirs != mine:
                raise ConfigError(
                    f"{self.out} was started with other settings; resume it with the same "
                    "options (--tiny, --tasks)"
                )
            wanted = self.state["settings"].get("adapt_iterations")
            self.state = saved
            self.state["settings"]["adapt_iterations"] = wanted
            self._more_iterations(int(wanted or 0))

    def _more_iterations(self, wanted: int) -> None:
        """A resume that asks for more adapt iterations than were run reopens the adapt stage;
        the evaluation of the earlier adapted model moves to ``eval-adapt-<iterations>`` (its
        cells name the same model directory, which the new iterations overwrite)."""
        adapt = self.state["stages"].get("adapt", {})
        ran = int(adapt.get("iterations", 0))
        if adapt.get("status") != "done" or wanted <= ran:
            return
        adapt["status"] = "running"
        evaluation = self.state["stages"].pop("eval-adapt", None)
        old = self.out / "eval-adapt"
        if old.exists():
            keep = self.out / f"eval-adapt-{ran}"
            if keep.exists():
                shutil.rmtree(keep)
            old.rename(keep)
        if evaluation is not None:
            self.state["stages"][f"eval-adapt-{ran}"] = {**evaluation, "status": "moved"}

    def save(self) -> None:
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.state, indent=2))
        tmp.replace(self.path)
        (self.out / "pipeline.md").write_text(self.table())

    def spent(self) -> float:
        return sum(float(st.get("seconds", 0.0)) for st in self.state["stages"].values())

    def done(self, stage: str) -> bool:
        return bool(self.state["stages"].get(stage, {}).get("status") == "done")

    def run_stage(self, stage: str, argv: list[str], *, resume: bool) -> None:
        entry = self.state["stages"].setdefault(stage, {"seconds": 0.0, "peak_mb": 0.0, "runs": 0})
        if resume and stage in ("dataset", "sft", "adapt", "goals"):
            argv = [*argv, "--resume"]
        entry.update(status="running", command=["minions", *argv])
        self.save()
        _banner(f"{stage}: minions {' '.join(argv)}")
        code, seconds, peak = run_child(argv)
        entry["seconds"] = round(entry["seconds"] + seconds, 1)
        entry["peak_mb"] = round(max(entry["peak_mb"], peak), 1)
        entry["runs"] += 1
        if code != 0:
            entry["status"] = "failed"
            entry["exit"] = code
            self.save()
            raise StageFailed(f"stage {stage} failed (exit {code}); fix it and rerun with --resume")
        entry["status"] = "done"
        entry.update(self.figures(stage))
        self.save()

    def run_adapt(self, *, resume: bool, max_iterations: int) -> None:
        """Adapt iterations one run at a time while the budget allows another."""
        entry = self.state["stages"].get("adapt", {})
        last = float(entry.get("last_iteration_seconds", 0.0))
        evaluation = float(self.state["stages"].get("eval-sft", {}).get("seconds", 0.0))
        done_iters = int(entry.get("iterations", 0))
        for it in range(done_iters + 1, max_iterations + 1):
            if it > 1 and self.spent() + last + evaluation > self.budget_s:
                _banner(
                    f"adapt: the budget leaves no room for iteration {it}; stopping at {it - 1}"
                )
                break
            before = self.state["stages"].get("adapt", {}).get("seconds", 0.0)
            argv = [*self.cmds["adapt"], "--iterations", str(it)]
            self.run_stage("adapt", argv, resume=resume or it > 1)
            entry = self.state["stages"]["adapt"]
            last = entry["seconds"] - before
            entry.update(iterations=it, last_iteration_seconds=round(last, 1))
            self.save()
        self.state["stages"].setdefault("adapt", {})["status"] = "done"
        self.save()

    # -- figures --------------------------------------------------------------------------

    def figures(self, stage: str) -> dict[str, Any]:
        out = self.out
        try:
            if stage == "dataset":
                rows = (out / "dataset" / "train.jsonl").read_text().count("\n")
                return {"figure": f"{rows} training rows"}
            if stage == "sft":
                history = json.loads((out / "sft" / "history.json").read_text())
                log = history.get("log", []) if isinstance(history, dict) else history
                losses = [h.get("loss", h.get("train_loss")) for h in log]
                losses = [x for x in losses if x is not None]
                return {"figure": f"training loss {losses[-1]:.3f}" if losses else ""}
            if stage in ("eval-sft", "eval-adapt", "eval-goals"):
                return {"figure": _exact(out / stage)}
            if stage == "goals":
                library = json.loads((out / "goals" / "goals.json").read_text())
                rows = json.loads((out / "goals" / "goals-train.json").read_text())["rows"]
                return {"figure": f"{rows} goal rows, {len(library['trees'])} searched trees"}
            if stage == "adapt":
                table = json.loads((out / "adapt" / "iterations.json").read_text())
                rows = table.get("rows", [])
                kept = [r.get("kept_new", r.get("kept", 0)) for r in rows]
                won = [f"{100 * float(r.get('success', 0)):.0f}%" for r in rows]
                return {
                    "figure": f"{len(kept)} iterations, trees kept {kept}, "
                    f"samples succeeding {', '.join(won)}"
                }
        except (OSError, ValueError, KeyError, IndexError, TypeError):
            return {"figure": ""}
        return {}

    def table(self) -> str:
        lines = [
            f"# pipeline: {self.env}, suite {self.suite.name}",
            "",
            "| stage | status | seconds | peak memory (MB) | figure |",
            "| --- | --- | --- | --- | --- |",
        ]
        ordered = (*GOAL_STAGES, *STAGES)
        shown = [*ordered, *(s for s in self.state["stages"] if s not in ordered)]  # moved evals
        for stage in shown:
            st = self.state["stages"].get(stage)
            if st is None:
                continue
            lines.append(
                f"| {stage} | {st.get('status', '')} | {st.get('seconds', 0):.0f} | "
                f"{st.get('peak_mb', 0):.0f} | {st.get('figure', '')} |"
            )
        lines += ["", f"total: {self.spent():.0f} s of a {self.budget_s / 3600:g} h budget", ""]
        return "\n".join(lines)


class StageFailed(RuntimeError):
    """A stage's command exited with an error."""


def _exact(folder: Path) -> str:
    """Exact success per model on the test split, from the experiment's trials."""
    path = folder / "trials.jsonl"
    per: dict[str, list[float]] = {}
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        trial = json.loads(line)
        exact = trial.get("exact") or [False]
        model = Path(str(trial["model"]))
        name = (
            str(model.relative_to(folder.parent))
            if model.is_relative_to(folder.parent)
            else str(model)
        )
        per.setdefault(name, []).append(sum(exact) / len(exact))
    return "; ".join(f"{m}: {100 * sum(v) / len(v):.1f}% exact" for m, v in per.items())


def _jsonable(s: Settings) -> dict[str, Any]:
    """The settings as ``pipeline.json`` holds them (tuples as lists), to compare on resume."""
    value: dict[str, Any] = json.loads(json.dumps(asdict(s)))
    return value


def _banner(text: str) -> None:
    print(f"\n== {text}", flush=True)


def _final_model(out: Path, state: dict[str, Any]) -> Path | None:
    """``DIR/model``: a copy of the adapted model, else the SFT model, else the goals-first
    model."""
    for src in (out / "adapt" / "model", out / "sft", out / "goals"):
        if (src / "minions.json").is_file():
            dst = out / "model"
            if dst.exists():
                shutil.rmtree(dst)
            skip = shutil.ignore_patterns("checkpoints", "checkpoint-*", "search-cache.jsonl")
            shutil.copytree(src, dst, ignore=skip)
            state["model"] = str(src)
            return dst
    return None


def run(args: argparse.Namespace) -> int:
    from sim.env import registry

    if args.env not in registry:
        raise ConfigError(f"unknown environment {args.env!r}; see `minions env list`")
    if args.budget_hours <= 0:
        raise ConfigError(f"--budget-hours must be > 0, got {args.budget_hours}")
    settings = TINY if args.tiny else Settings()
    if getattr(args, "goals_first", False):
        settings = replace(settings, goals_first=True)
    if args.adapt_iterations is not None:
        if args.adapt_iterations < 0:
            raise ConfigError("--adapt-iterations must be >= 0")
        settings = replace(settings, adapt_iterations=args.adapt_iterations)
    if args.tasks:
        settings = replace(settings, eval_tasks=tuple(t.strip() for t in args.tasks.split(";")))
    elif args.tiny:
        suite = _suite(args.env, args.suite)
        first = next(t.task.name for t in suite.tasks if t.split == "test")
        settings = replace(settings, eval_tasks=(first,))
    suite = _suite(args.env, args.suite)
    settings = for_env(settings, args.env, suite, tiny=args.tiny)
    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.resume:
        raise ConfigError(f"{out} is not empty; pass --resume to continue the pipeline there")
    out.mkdir(parents=True, exist_ok=True)
    env_arg = getattr(args, "env_spec", None)
    pipe = Pipeline(out, args.env, suite, settings, args.budget_hours, env_arg)
    if args.resume:
        pipe.load()
    try:
        for stage in GOAL_STAGES if settings.goals_first else STAGES:
            if pipe.done(stage):
                _banner(f"{stage}: done earlier, skipped")
            elif stage == "adapt":
                if settings.adapt_iterations > 0:
                    was = pipe.state["stages"].get("adapt", {}).get("status")
                    pipe.run_adapt(resume=was is not None, max_iterations=settings.adapt_iterations)
            elif stage == "eval-adapt" and not (out / "adapt" / "model" / "minions.json").is_file():
                _banner("eval-adapt: no adapted model, skipped")
            else:
                was = pipe.state["stages"].get(stage, {}).get("status")
                pipe.cmds = commands(args.env, out, suite, settings, pipe.env_arg)  # as written now
                pipe.run_stage(stage, pipe.cmds[stage], resume=was is not None)
            if args.stop_after == stage:
                break
    except StageFailed as exc:
        print(f"minions pipeline: {exc}", file=sys.stderr)
        return 1
    model = _final_model(out, pipe.state)
    pipe.save()
    print("\n" + pipe.table())
    if model is not None:
        print(f'model: {model} (minions run "TASK" --model {model} --env {args.env})')
    return 0


__all__ = ["GOAL_STAGES", "STAGES", "TINY", "Settings", "commands", "run"]
