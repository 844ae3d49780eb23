"""``minions grammar compile|sample|check``: the grammar's compiled forms and sampled trees."""

from __future__ import annotations

import argparse
import json
from typing import Any

from ..core.analysis import analyze
from ..core.compile import FORMATS, compile_grammar
from ..core.sampling import GenotypeParams, Sampler
from ._common import add_agent_arg, add_grammar_arg, resolve_agent, resolve_grammar


def register(sub: Any) -> None:
    parser = sub.add_parser("grammar", help="compile a grammar, sample trees from it, check it")
    gsub = parser.add_subparsers(dest="grammar_command", metavar="ACTION")

    comp = gsub.add_parser("compile", help="print the grammar compiled for an agent (GBNF/Lark)")
    comp.add_argument("--format", choices=FORMATS, default="gbnf")
    comp.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    add_agent_arg(comp)
    add_grammar_arg(comp)
    comp.set_defaults(func=_compile)

    samp = gsub.add_parser("sample", help="print N sampled trees as JSONL")
    samp.add_argument("-n", type=int, default=10, metavar="N", help="number of trees")
    samp.add_argument("--seed", type=int, default=0, metavar="S")
    samp.add_argument("--params", metavar="P.json", help="sampling parameters (JSON)")
    samp.add_argument(
        "--placeholders",
        action="store_true",
        help="leave leaves as placeholders instead of random primitives",
    )
    samp.add_argument("--pretty", action="store_true", help="pretty XML inside the JSON")
    add_agent_arg(samp)
    add_grammar_arg(samp)
    samp.set_defaults(func=_sample)

    check = gsub.add_parser("check", help="load and check a grammar, print what it defines")
    add_grammar_arg(check)
    check.set_defaults(func=_check)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _compile(args: argparse.Namespace) -> int:
    compiled = compile_grammar(
        resolve_grammar(args.grammar), resolve_agent(args.agent), format=args.format
    )
    if args.output:
        with open(args.output, "w", encoding="utf-8") as handle:
            handle.write(compiled.text)
    else:
        print(compiled.text, end="")
    return 0


def _sample(args: argparse.Namespace) -> int:
    if args.n < 0:
        from ..core.errors import ConfigError

        raise ConfigError("-n must be >= 0")
    params = GenotypeParams.load(args.params) if args.params else None
    agent = None if args.placeholders else resolve_agent(args.agent)
    sampler = Sampler(resolve_grammar(args.grammar), params, agent)
    for sample in sampler.sample_many(args.n, args.seed, placeholders=args.placeholders):
        print(json.dumps(sample.to_dict(pretty=args.pretty)))
    return 0


def _check(args: argparse.Namespace) -> int:
    grammar = resolve_grammar(args.grammar)
    info = {
        "name": grammar.name,
        "start": grammar.start,
        "nonterminals": list(grammar.rules),
        "terminals": {k: t.kind for k, t in grammar.terminals.items()},
        "lists": sorted(grammar.lists),
        "max_depth": analyze(grammar).max_depth(),  # None: recursive
    }
    print(json.dumps(info, indent=2))
    return 0
