"""The ``minions`` command line: one console script, one module per subcommand.

Each module in :mod:`minions.commands` exposes ``register(subparsers)``, which adds its parser
and sets ``func(args) -> int`` on it. ``main(argv)`` returns the exit status: 0 success, 1 a
failure of the thing checked (an invalid tree, a failed run), 2 a usage error.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .core.errors import MinionsError

COMMANDS = (
    "validate",
    "grammar",
    "tree",
    "simulate",
    "generate",
    "run",
    "experiment",
    "train",
    "serve",
    "bench",
    "dataset",
)
"""Subcommand modules under :mod:`minions.commands`, in the order ``--help`` lists them."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="minions", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__package__}.commands.{name}":
                continue  # a subcommand not written yet
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(list(argv) if argv is not None else None)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args))
    except MinionsError as exc:
        print(f"minions {args.command}: error: {exc}", file=sys.stderr)
        return 2 if isinstance(exc, (ValueError, ImportError)) else 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
