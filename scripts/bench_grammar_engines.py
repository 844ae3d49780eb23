"""Grammar engines for the transformers backend: llguidance vs xgrammar, same grammar, same trees.

Run: ``.venv/bin/python scripts/bench_grammar_engines.py [--model default] [--trees 40]``
(xgrammar is optional: ``pip install xgrammar --no-deps`` with its small dependencies).

For the agent's compiled grammar (Lark for llguidance, GBNF for xgrammar) and the embedded
model's tokenizer, it measures grammar compilation, then replays the token sequences of
grammar-sampled trees through each engine: the time to compute the next-token mask at every
sampled position, and the share of tokens the engine forces (llguidance
``compute_ff_tokens``; xgrammar ``find_jump_forward_tokens`` where available). Both engines see
the same positions, so the figures compare like with like.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="default")
    parser.add_argument("--trees", type=int, default=40)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    import llguidance as llg
    import llguidance.hf
    import numpy as np

    from minions.core.compile import compile_grammar
    from minions.core.primitives import load_agent
    from minions.core.sampling import sample_trees
    from minions.core.tree import to_xml
    from minions.generation.backends.hf import TransformersBackend

    agent = load_agent("sim.robot:RobotAgent")
    backend = TransformersBackend(args.model, device="cpu")
    tok = backend.tokenizer
    n_vocab = backend.n_vocab
    lark = compile_grammar(None, agent, format="lark").text
    gbnf = compile_grammar(None, agent, format="gbnf").text
    trees = [
        to_xml(s.tree, pretty=False) for s in sample_trees(args.trees, seed=0, primitives=agent)
    ]
    figures: dict[str, Any] = {"trees": len(trees), "vocab": n_vocab}

    started = time.perf_counter()
    lltok = llguidance.hf.from_tokenizer(tok, n_vocab=n_vocab)
    grammar = llg.LLMatcher.grammar_from_lark(lark)
    figures["llguidance_compile_s"] = round(time.perf_counter() - started, 3)
    steps = forced = total = 0
    mask_s = 0.0
    for xml in trees:
        ids = lltok.tokenize_str(xml)
        m = llg.LLMatcher(lltok, grammar, log_level=0)
        i = 0
        while i < len(ids):
            t0 = time.perf_counter()
            ff = m.compute_ff_tokens()
            if ff and ids[i : i + len(ff)] == ff:
                m.consume_tokens(ff)
                forced += len(ff)
                i += len(ff)
                mask_s += time.perf_counter() - t0
                continue
            np.frombuffer(m.compute_bitmask(), dtype=np.uint8)
            mask_s += time.perf_counter() - t0
            steps += 1
            m.consume_token(ids[i])
            i += 1
        total += len(ids)
    figures["llguidance_us_per_sampled_token"] = round(1e6 * mask_s / max(1, steps), 1)
    figures["llguidance_forced_share"] = round(forced / max(1, total), 3)

    try:
        import torch
        import xgrammar as xgr
    except ImportError:
        figures["xgrammar"] = "not installed"
    else:
        started = time.perf_counter()
        info = xgr.TokenizerInfo.from_huggingface(tok, vocab_size=n_vocab)
        compiled = xgr.GrammarCompiler(info).compile_grammar(gbnf)
        figures["xgrammar_compile_s"] = round(time.perf_counter() - started, 3)
        bitmask = xgr.allocate_token_bitmask(1, n_vocab)
        xsteps = xforced = 0
        xmask_s = 0.0
        jump = hasattr(xgr.GrammarMatcher, "find_jump_forward_tokens")
        for xml in trees:
            ids = lltok.tokenize_str(xml)
            m = xgr.GrammarMatcher(compiled)
            i = 0
            while i < len(ids):
                t0 = time.perf_counter()
                if jump:
                    ff = list(m.find_jump_forward_tokens())  # type: ignore[attr-defined]
                    if ff and ids[i : i + len(ff)] == ff:
                        for t in ff:
                            m.accept_token(t)
                        xforced += len(ff)
                        i += len(ff)
                        xmask_s += time.perf_counter() - t0
                        continue
                m.fill_next_token_bitmask(bitmask)
                xmask_s += time.perf_counter() - t0
                xsteps += 1
                if not m.accept_token(ids[i]):
                    raise SystemExit(f"xgrammar rejected a valid tree at token {i}: {xml}")
                i += 1
        figures["xgrammar_us_per_sampled_token"] = round(1e6 * xmask_s / max(1, xsteps), 1)
        figures["xgrammar_forced_share"] = round(xforced / max(1, total), 3)
        del torch
    print(
        json.dumps(figures, indent=2)
        if args.json
        else "\n".join(f"{k:34s} {v}" for k, v in figures.items())
    )


if __name__ == "__main__":
    main()
