"""Decoding benchmark: constrained vs unconstrained tokens/s, forced tokens, valid trees/s.

Run: ``.venv/bin/python scripts/bench_decode.py [--json] [--model M] [--backends llama,hf]
[--rounds N] [--shots K] [--max-tokens N] [--quick]`` (the same as ``minions bench decode``).
Every mode decodes the same prompts with the same model in the same process, interleaved, so
the ratios hold on a noisy machine; llama.cpp's own GBNF sampler is the baseline.
"""

import sys

from minions.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "decode", *sys.argv[1:]]))
