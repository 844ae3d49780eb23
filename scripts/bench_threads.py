"""llama.cpp's decoding threads on this machine: ms per token at 1 and at every core, on idle
cores and beside a busy process, for the base, the adapter at run time and the merged file.

    python scripts/bench_threads.py [--tokens 60] [--model default]

Each row decodes one token at a time (after a short prompt) with a fixed thread count, so the
figures compare thread counts and weight files in the same process; the "busy" rows start a
process that spins on one core first. This is what the llama backend's thread count
(:mod:`minions.generation.decoding.cores`) and the cached merge
(:mod:`minions.generation.merge`) rest on.
"""

from __future__ import annotations

import argparse
import multiprocessing
import time
from typing import Any

PROMPT = b"You are a robot. Write a behavior tree: bring the scrap to the waste area."


def _spin() -> None:
    while True:
        pass


def per_token_ms(path: str, threads: int, tokens: int, lora: str | None = None) -> float:
    import llama_cpp

    extra: dict[str, Any] = {"lora_path": lora} if lora else {}
    llm = llama_cpp.Llama(
        model_path=path, n_ctx=512, n_threads=threads, n_threads_batch=threads, verbose=False,
        **extra,
    )  # fmt: skip
    try:
        ids = llm.tokenize(PROMPT)
        llm.eval(ids)
        started = time.perf_counter()
        for i in range(tokens):
            llm.eval([ids[i % len(ids)]])
        return (time.perf_counter() - started) / tokens * 1000
    finally:
        llm.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tokens", type=int, default=60, help="tokens decoded per row (60)")
    parser.add_argument("--model", default="default", help="a trained model (default: shipped)")
    args = parser.parse_args()

    from minions.generation.backends import llama_weights
    from minions.generation.decoding.cores import cpu_count
    from minions.generation.models import resolve_model

    ref = resolve_model(args.model)
    merged, _ = llama_weights(ref, merge=True) if ref.adapter else (ref.path, None)
    files: list[tuple[str, str, str | None]] = [("base", ref.path, None)]
    if ref.adapter:
        files += [("adapter at run time", ref.path, ref.lora_gguf), ("merged", merged, None)]
    every = cpu_count()
    rows = []
    for load in ("idle", "busy"):
        spinner = None
        if load == "busy":
            spinner = multiprocessing.Process(target=_spin, daemon=True)
            spinner.start()
            time.sleep(0.5)
        try:
            for name, path, lora in files:
                for threads in sorted({1, every}):
                    ms = per_token_ms(path, threads, args.tokens, lora)
                    rows.append((load, name, threads, ms))
                    print(f"{load:5s} {name:20s} {threads} thread(s): {ms:6.1f} ms per token")
        finally:
            if spinner is not None:
                spinner.terminate()
                spinner.join()
    print()
    for load in ("idle", "busy"):
        for name, _, _ in files:
            one = next(ms for ld, n, t, ms in rows if (ld, n, t) == (load, name, 1))
            all_ = next(ms for ld, n, t, ms in rows if (ld, n, t) == (load, name, every))
            print(f"{load:5s} {name:20s} {every} threads / 1 thread: {all_ / one:.2f}x the time")


if __name__ == "__main__":
    main()
