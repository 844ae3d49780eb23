"""The ``minions`` command line: one console script, one module per subcommand.

Each module in :mod:`minions.commands` exposes ``register(subparsers)``, which adds its parser
and sets ``func(args) -> int`` on it. ``main(argv)`` returns the exit status: 0 success, 1 a
failure of the thing checked (an invalid tree, a failed run), 2 a usage error.

``main`` imports only the module of the command it runs: the others are listed by name and
help line (:data:`COMMANDS`) without being imported, so ``minions --help`` loads no numpy, lxml
or model code (``tests/test_cli.py`` checks both the import set and that each module's help line
is the one listed here).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .core.errors import MinionsError

COMMANDS = {
    "validate": "validate behavior trees (.xml files, or .jsonl with a 'tree' key)",
    "grammar": "compile a grammar, sample trees from it, check it",
    "tree": "draw a tree, convert it to/from BehaviorTree.CPP, write its prompts",
    "simulate": "run a tree in the simulator and print its metrics",
    "generate": "write behavior trees for tasks with an LLM",
    "run": "the main job: task → tree → simulation → picture",
    "experiment": "the paper's experiment grid and its tables",
    "train": "fine-tune a model on trees (SFT, rejection sampling) and export it",
    "serve": "serve tree generation, validation and simulation over HTTP",
    "bench": "run a benchmark and print its figures",
    "dataset": "build, check and describe training datasets",
    "env": "list the simulation environments, or show one's primitives, tasks and suites",
    "pipeline": "the whole loop: dataset → SFT → adapt → the suite's experiment, resumable",
}
"""Subcommand modules under :mod:`minions.commands` and their help lines, in the order
``--help`` lists them."""

ALL = "*"
"""``build_parser(ALL)``: every subcommand's module imported and its parser registered."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(command: str | None = ALL) -> argparse.ArgumentParser:
    """The parser with ``command``'s module registered (:data:`ALL`: every module); the other
    subcommands are listed by name and help line only."""
    parser = _Parser(prog="minions", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_line in COMMANDS.items():
        if command not in (ALL, name):
            sub.add_parser(name, help=help_line, add_help=False)
            continue
        try:
            module = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__package__}.commands.{name}":
                continue  # a subcommand not written yet
            raise
        module.register(sub)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word that is not an option), if any."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return first if first in COMMANDS else None


def _load_env(args: argparse.Namespace) -> None:
    """``--env path/to/file.py:MyEnv``: import the user's environment and go on with its id
    (``args.env_spec`` keeps what was given, for the child processes a command starts)."""
    env = getattr(args, "env", None)
    if isinstance(env, str) and ":" in env:
        from sim.env import load_env

        args.env_spec = env
        args.env = load_env(env)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the program is, so that its cleanup runs as for Ctrl-C: resumable
    writers flush, and a simulation pool stops its workers instead of orphaning them."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        return _main(argv)
    finally:
        if main_thread and before is not None:
            signal.signal(signal.SIGTERM, before)


def _main(argv: Sequence[str] | None) -> int:
    words = list(argv) if argv is not None else sys.argv[1:]
    parser = build_parser(_command_of(words))
    args = parser.parse_args(words)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        _load_env(args)
        return int(func(args))
    except MinionsError as exc:
        print(f"minions {args.command}: error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, (ValueError, ImportError)) else 1
    except Terminated:
        print("terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
