"""``minions bench ...``: benchmarks that print figures as ratios against a baseline."""

from __future__ import annotations

import argparse
import importlib
from typing import Any

BENCHES = ("bench_grammar", "bench_sim", "bench_decode", "bench_suite")
"""Modules under :mod:`minions.commands` with ``register(bench_subparsers)``."""


def register(sub: Any) -> None:
    parser = sub.add_parser("bench", help="run a benchmark and print its figures")
    bench_sub = parser.add_subparsers(dest="bench", metavar="BENCH")
    for name in BENCHES:
        try:
            module = importlib.import_module(f".{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__package__}.{name}":
                continue
            raise
        module.register(bench_sub)
    parser.set_defaults(func=lambda args: _no_bench(parser, args))


def _no_bench(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    parser.print_help()
    return 2
