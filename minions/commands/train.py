"""``minions train sft|rft|adapt|grpo|goals|export``: LoRA fine-tuning, rejection sampling, the
task-adaptive loop, GRPO, goals-first models, export.

Every option of ``sft``, ``rft``, ``adapt`` and ``grpo`` is a field of
:class:`trainers.config.SFTConfig` / :class:`~trainers.config.RFTConfig` /
:class:`~trainers.config.AdaptConfig` / :class:`~trainers.config.GRPOConfig`; ``--config FILE``
reads the same keys from TOML, and options given on the command line override the file.
"""

from __future__ import annotations

import argparse
import json
from typing import Any


def register(sub: Any) -> None:
    from trainers.config import AdaptConfig, GRPOConfig, RFTConfig, SFTConfig, add_config_args

    parser = sub.add_parser(
        "train",
        help="fine-tune a model on trees (SFT, rejection sampling) and export it",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    tsub = parser.add_subparsers(dest="train_command", metavar="STEP")

    sft = tsub.add_parser(
        "sft",
        help="LoRA SFT on a dataset (loss on the tree only)",
        description="Supervised LoRA fine-tuning on a dataset of (task, tree) rows. Writes "
        "the adapter (peft + GGUF), checkpoints, loss.png, history.json and dev.json into "
        "DIR; --model DIR then serves it.",
    )
    sft.add_argument("--data", required=False, metavar="FILE", help="JSONL dataset")
    sft.add_argument("-o", "--output-dir", dest="output_dir", metavar="DIR", help="output")
    sft.add_argument("--config", metavar="FILE", help="TOML config (keys: the options below)")
    sft.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    sft.add_argument("--no-eval", dest="evaluate", action="store_false", help="skip dev trees")
    add_config_args(sft, SFTConfig, skip=("data", "output_dir"))
    sft.set_defaults(func=run_sft)

    rft = tsub.add_parser(
        "rft",
        help="rejection-sampling fine-tuning with the simulator as reward",
        description="Each iteration: sample K trees per training prompt under the grammar, "
        "simulate every tree, keep the best per prompt above the threshold and the prompt's "
        "mean, merge with earlier iterations' rows, fine-tune, evaluate. Writes "
        "iterations.json, iterations.md and iterations.png into DIR.",
    )
    _loop_args(rft, RFTConfig, skip=())

    adapt = tsub.add_parser(
        "adapt",
        help="adapt a model to new tasks from their specs alone, the simulator as teacher",
        description="Task-adaptive RFT: give task specs (--tasks 'good:waste,scrap:storage;"
        "good:waste'), no trees, no prompts. Each iteration writes prompts for the specs, "
        "samples K trees per prompt under the grammar, keeps the best distinct trees that "
        "succeed on --min-success of the training seeds, trains the current model on them beside "
        "a replay of --replay's rows, evaluates. Writes iterations.json/.md/.png and model/.",
    )
    _loop_args(adapt, AdaptConfig, skip=("prompts", "data"))

    grpo = tsub.add_parser(
        "grpo",
        help="GRPO (trl) with the simulator as reward, sampling under the grammar",
        description="Each step: G trees per prompt from the policy being trained, decoded "
        "under the grammar (forced tokens carry no loss), simulated; the rewards normalised "
        "per prompt drive trl's GRPO update of the LoRA adapter. --time-budget stops it at a "
        "wall-clock limit. Writes steps.jsonl, grpo.png, model/, eval.json, summary.json "
        "into DIR.",
    )
    grpo.add_argument("-o", "--output-dir", dest="output_dir", metavar="DIR", help="output")
    grpo.add_argument("--config", metavar="FILE", help="TOML config (keys: the options below)")
    grpo.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    add_config_args(grpo, GRPOConfig, skip=("output_dir",))
    grpo.set_defaults(func=run_grpo)

    goals = tsub.add_parser(
        "goals",
        help="a goals-first model: an adapter that names a task's goals, searched trees for them",
        description="Builds a goals-first model directory from a suite's task specs alone: a "
        "LoRA adapter trained on template prompts (never a hand-written test prompt) to answer "
        "a task's goal string, and goals.json, the simulator-guided search's best tree per goal "
        "string on training seeds. At run time the model writes the goal string under a grammar "
        "of the library's goal strings, and the library's tree is the answer. Resumable.",
    )
    goals.add_argument("-o", "--output-dir", dest="output_dir", required=True, metavar="DIR")
    goals.add_argument(
        "--resume", action="store_true", help="keep a written adapter and replay the search's cache"
    )
    _goal_args(goals)
    goals.set_defaults(func=run_goals)

    export = tsub.add_parser(
        "export",
        help="export a trained model (LoRA GGUF, merged GGUF, merged transformers dir)",
        description="lora-gguf: the adapter as llama.cpp's LoRA GGUF (runs over the shipped "
        "quantised base); gguf: base and adapter merged into one quantised GGUF file that "
        "carries its prompt format; hf: base and adapter merged into a transformers "
        "directory. --model accepts each.",
    )
    export.add_argument("dir", metavar="DIR", help="a trained model directory")
    export.add_argument("-o", "--out", required=True, metavar="OUT")
    export.add_argument("--format", default="lora-gguf", choices=("lora-gguf", "gguf", "hf"))
    export.add_argument(
        "--quant",
        choices=("q8_0", "f16", "q4_1"),
        help="--format gguf: the merged weights' type (default q8_0; q4_1, the base's own, "
        "is refused when it would round the adapter's update away)",
    )
    export.set_defaults(func=run_export)
    parser.set_defaults(func=lambda args: _usage(parser))


def _loop_args(parser: argparse.ArgumentParser, cls: Any, *, skip: tuple[str, ...]) -> None:
    """The options of a sampling loop (``rft``, ``adapt``): its config's fields, ``-o``, ``-k``,
    ``--config``, ``--resume``; ``func`` runs :func:`trainers.rft.run_rft` on ``cls``."""
    from trainers.config import add_config_args

    parser.add_argument("-o", "--output-dir", dest="output_dir", metavar="DIR", help="output")
    parser.add_argument("-k", dest="k", default=None, metavar="K", help="samples per prompt")
    parser.add_argument("--config", metavar="FILE", help="TOML config (keys: the options below)")
    parser.add_argument("--resume", action="store_true", help="continue after a kill")
    add_config_args(parser, cls, skip=("output_dir", "k", *skip))
    parser.set_defaults(func=lambda args: run_loop(cls, args))


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def run_sft(args: argparse.Namespace) -> int:
    from trainers.config import SFTConfig, config_from_args
    from trainers.sft import main_process, train_sft

    cfg = config_from_args(SFTConfig, args, data=args.data, output_dir=args.output_dir)
    result = train_sft(cfg, resume=args.resume, evaluate=args.evaluate)
    if not main_process():  # one of several processes of `accelerate launch`: rank 0 says it
        return 0
    print(
        json.dumps(
            {
                "output_dir": str(result.output_dir),
                "rows": result.rows,
                "tokens_per_epoch": result.tokens,
                "steps": result.steps,
                "train_seconds": round(result.train_seconds, 1),
                "train_tokens_per_second": round(result.tokens_per_second, 1),
                "first_loss": result.first_loss,
                "last_loss": result.last_loss,
                "dev": {k: v for k, v in (result.dev or {}).items() if k != "rows"} or None,
            },
            indent=2,
        )
    )
    return 0


def run_loop(cls: Any, args: argparse.Namespace) -> int:
    """``train rft`` (``cls`` = :class:`~trainers.config.RFTConfig`) or ``train adapt``
    (:class:`~trainers.config.AdaptConfig`): the rejection-sampling loop, its table printed."""
    from trainers.config import config_from_args
    from trainers.rft import run_rft as loop

    cfg = config_from_args(cls, args, output_dir=args.output_dir, k=args.k)
    print(json.dumps(loop(cfg, resume=args.resume), indent=2))
    return 0


def _goal_args(parser: argparse.ArgumentParser) -> None:
    from dataclasses import fields

    from trainers.goals import GoalsConfig

    helps = {
        "env": "the environment",
        "suite": "the suite whose specs the model is built for",
        "model": "the base model",
        "specs": "all: train tasks and test specs (as adapt is given them); train: train only",
        "per_style": "template prompts per spec and prompt style",
        "search_seeds": "seeds the search simulates candidates on (comma separated)",
        "epochs": "epochs over the goal rows",
        "lr": "learning rate",
        "batch": "rows per step",
        "lora_r": "LoRA rank (alpha is twice it)",
        "seed": "seed of the rows and the training",
        "initial": "search: sampled trees to start from",
        "generations": "search: generations of mutants",
        "children": "search: mutants per spec and generation",
        "rounds": "search rounds (each later one for the specs whose tree fails a final or "
        "judge seed)",
        "retry_seeds": "seeds a later round's search simulates candidates on (comma separated)",
        "retry_keep": "a later round's candidates per spec, judged on training seeds 200-211",
        "adapt_from": "a goals-first model (a directory, foraging-goals, zones-goals) to adapt "
        "to the goal strings of --tasks it lacks: its library kept, only those searched, its "
        "adapter trained on",
        "replay": "with --adapt-from: rows of the model's own goal strings replayed per new row",
        "library_from": "a goals-first model whose trees the library takes for the goal strings "
        "it has instead of searching them (a new adapter over a known library)",
    }
    for f in fields(GoalsConfig):
        flag = "--" + f.name.replace("_", "-")
        kind = type(f.default)
        if f.name in ("search_seeds", "retry_seeds"):
            default = ",".join(str(v) for v in f.default)  # type: ignore[union-attr]
            parser.add_argument(flag, default=None, help=f"{helps[f.name]} (default: {default})")
            continue
        if f.name == "tasks":
            parser.add_argument(
                flag, default=None, metavar="T;T", help="only these test tasks (default: all)"
            )
            continue
        if f.name == "composed":
            parser.add_argument(
                "--no-composed",
                dest="composed",
                action="store_const",
                const=False,
                default=None,
                help="do not start from the environment's composed trees of the train tasks "
                "(where it has a composer, as foraging does; a test spec's tree always comes "
                "from the search)",
            )
            continue
        if f.name in ("adapt_from", "library_from"):
            parser.add_argument(
                flag, dest=f.name, default=None, metavar="MODEL", help=helps[f.name]
            )
            continue
        parser.add_argument(
            flag,
            dest=f.name,
            type=kind,
            default=None,
            help=f"{helps.get(f.name, f.name.replace('_', ' '))} (default: {f.default})",
        )


def run_goals(args: argparse.Namespace) -> int:
    from dataclasses import fields

    from minions.core.errors import ConfigError
    from trainers.goals import GoalsConfig, build_goals_model

    given: dict[str, Any] = {}
    for f in fields(GoalsConfig):
        value = getattr(args, f.name, None)
        if value is None:
            continue
        if f.name in ("search_seeds", "retry_seeds"):
            flag = "--" + f.name.replace("_", "-")
            try:
                value = tuple(int(v) for v in str(value).split(",") if v.strip())
            except ValueError:
                raise ConfigError(f"{flag} takes integers, got {value!r}") from None
        if f.name == "tasks":
            value = tuple(t.strip() for t in str(value).split(";") if t.strip())
        given[f.name] = value
    build_goals_model(GoalsConfig(**given), args.output_dir, resume=args.resume)
    return 0


def run_grpo(args: argparse.Namespace) -> int:
    from trainers.config import GRPOConfig, config_from_args
    from trainers.grpo import run_grpo as train

    cfg = config_from_args(GRPOConfig, args, output_dir=args.output_dir)
    print(json.dumps(train(cfg, resume=args.resume), indent=2))
    return 0


def run_export(args: argparse.Namespace) -> int:
    from trainers.export import export

    out = export(args.dir, args.out, format=args.format, quant=args.quant)
    print(f"wrote {out}")
    return 0
