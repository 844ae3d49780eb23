"""``minions bench grammar``: compile time, sampled and validated trees per second (one core).

Every figure is also given as a ratio against a baseline measured in the same run: compiling
against loading the grammar, sampling against drawing the same number of codons from numpy, and
validating against a bare lxml parse of the same XML (what any tool must pay to read the tree).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from typing import Any

from lxml import etree

from ..core.compile import compile_grammar
from ..core.grammar import load_grammar
from ..core.sampling import Sampler
from ..core.tree import to_xml
from ..core.validate import Validator
from ._common import add_agent_arg, add_grammar_arg, resolve_agent


def _best(fn: Callable[[], object], repeat: int) -> float:
    """Best wall time of ``repeat`` runs (the least disturbed by other processes)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def measure(
    agent: type, grammar_spec: str | None = None, *, trees: int = 2000, repeat: int = 3
) -> dict[str, Any]:
    grammar = load_grammar(grammar_spec)
    load_s = _best(lambda: load_grammar(grammar_spec), 20)
    gbnf_s = _best(lambda: compile_grammar(grammar, agent, format="gbnf"), 20)
    lark_s = _best(lambda: compile_grammar(grammar, agent, format="lark"), 20)
    sampler = Sampler(grammar, primitives=agent)
    samples = sampler.sample_many(trees, seed=0)
    sample_s = _best(lambda: sampler.sample_many(trees, seed=0), repeat)
    codons = sum(len(s.genotype) for s in samples)
    import numpy as np

    def draw() -> None:
        rng = np.random.default_rng(0)
        for _ in range(codons):
            rng.integers(0, 10)

    codon_s = _best(draw, repeat)
    texts = [to_xml(s.tree, pretty=False) for s in samples]
    validator = Validator(grammar, agent)
    assert all(validator.validate(t).valid for t in texts)
    validate_s = _best(lambda: [validator.validate(t) for t in texts], repeat)
    parser = etree.XMLParser(resolve_entities=False, no_network=True)
    parse_s = _best(lambda: [etree.fromstring(t.encode(), parser) for t in texts], repeat)
    return {
        "trees": trees,
        "grammar_load_ms": load_s * 1e3,
        "compile_gbnf_ms": gbnf_s * 1e3,
        "compile_lark_ms": lark_s * 1e3,
        "compile_vs_load": gbnf_s / load_s,
        "sampled_trees_per_s": trees / sample_s,
        "sampling_vs_codon_draws": sample_s / codon_s,
        "validated_trees_per_s": trees / validate_s,
        "validation_vs_lxml_parse": validate_s / parse_s,
        "targets": {"compile_ms": 10, "validated_trees_per_s": 10_000},
    }


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "grammar", help="grammar compile time, sampled / validated trees/s", description=__doc__
    )
    parser.add_argument("--trees", type=int, default=2000, help="trees to sample and validate")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    add_agent_arg(parser)
    add_grammar_arg(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    figures = measure(resolve_agent(args.agent), args.grammar, trees=args.trees)
    if args.json:
        print(json.dumps(figures, indent=2))
        return 0
    print(f"grammar load        {figures['grammar_load_ms']:8.3f} ms")
    print(
        f"compile GBNF        {figures['compile_gbnf_ms']:8.3f} ms  "
        f"({figures['compile_vs_load']:.1f}x loading the grammar; target < 10 ms)"
    )
    print(f"compile Lark        {figures['compile_lark_ms']:8.3f} ms")
    print(
        f"sampling            {figures['sampled_trees_per_s']:8.0f} trees/s  "
        f"({figures['sampling_vs_codon_draws']:.1f}x the cost of drawing the codons alone)"
    )
    print(
        f"validation          {figures['validated_trees_per_s']:8.0f} trees/s  "
        f"({figures['validation_vs_lxml_parse']:.1f}x the cost of a bare lxml parse; "
        "target > 10,000/s)"
    )
    return 0
