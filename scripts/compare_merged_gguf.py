"""Merged GGUF (``minions train export --format gguf``) against the adapter over the base.

    python scripts/compare_merged_gguf.py [DIR] [--quant q8_0] [--hf]

Exports DIR (default: the shipped adapter) to a temporary merged GGUF, then prints the file
sizes, load times, the largest logit difference on a prompt, and for the paper's nine prompts
(0-shot, greedy, grammar-constrained) whether the two give the same tree. ``--hf`` adds the
transformers backend (the adapter merged in float32, no quantisation noise) as a third path.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from minions.generation.backends import load_backend
from minions.generation.generate import TreeGenerator
from minions.generation.models import SHIPPED_ADAPTER, resolve_model
from trainers.experiment.config import PromptFile
from trainers.export import export


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dir", nargs="?", default=str(SHIPPED_ADAPTER))
    parser.add_argument("--quant", default=None)
    parser.add_argument("--hf", action="store_true", help="also the float32 transformers merge")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "merged.gguf"
        started = time.perf_counter()
        export(args.dir, out, format="gguf", quant=args.quant)
        export_s = time.perf_counter() - started
        base = Path(resolve_model(args.dir).path)
        merged = load_backend("llama", str(out), persist_prefix=False)
        adapted = load_backend("llama", args.dir, persist_prefix=False)
        gens = {"merged": TreeGenerator(merged), "adapter": TreeGenerator(adapted)}
        if args.hf:
            gens["hf"] = TreeGenerator(load_backend("hf", args.dir))
        prompt = gens["adapter"].prompt("Take the scrap to the waste.")
        ids = adapted.tokenize(prompt)
        logits = {}
        for name, backend in (("merged", merged), ("adapter", adapted)):
            backend.llm.reset()
            backend.llm.eval(ids)
            logits[name] = np.array(backend._logits()).copy()
        rows = []
        for task, prompts in PromptFile.load().tasks.items():
            for style, text in prompts.prompts.items():
                trees = {k: g.generate(text, style=style, shots=0) for k, g in gens.items()}
                row: dict[str, object] = {
                    "prompt": f"{task}/{style}",
                    "same_tree": trees["merged"].xml == trees["adapter"].xml,
                    "merged_valid": trees["merged"].valid,
                    "adapter_valid": trees["adapter"].valid,
                }
                if args.hf:
                    row["merged_is_hf"] = trees["merged"].xml == trees["hf"].xml
                    row["adapter_is_hf"] = trees["adapter"].xml == trees["hf"].xml
                rows.append(row)
        report = {
            "quant": args.quant or "q8_0",
            "base_bytes": base.stat().st_size,
            "merged_bytes": out.stat().st_size,
            "export_seconds": round(export_s, 1),
            "load_seconds": {
                "merged": round(merged.load_seconds, 2),
                "adapter": round(adapted.load_seconds, 2),
            },
            "max_logit_diff": float(np.abs(logits["merged"] - logits["adapter"]).max()),
            "logit_range": float(np.ptp(logits["adapter"])),
            "same_argmax": int(logits["merged"].argmax()) == int(logits["adapter"].argmax()),
            "same_trees": sum(r["same_tree"] for r in rows),
            "valid_merged": sum(r["merged_valid"] for r in rows),
            "valid_adapter": sum(r["adapter_valid"] for r in rows),
            **(
                {
                    "merged_same_as_hf": sum(r["merged_is_hf"] for r in rows),
                    "adapter_same_as_hf": sum(r["adapter_is_hf"] for r in rows),
                }
                if args.hf
                else {}
            ),
            "prompts": rows,
        }
        print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
