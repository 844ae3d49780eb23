"""Load test: ``minions serve`` beside llama.cpp's own server, same model, same grammar, one run.

    python scripts/bench_server.py                 # 1, 4 and 16 clients, a few minutes
    python scripts/bench_server.py --levels 1,4 --json out.json

Each server runs on a loopback port chosen here, a fresh process per level, one at a time (never
two together, so they do not share the CPU), and is always stopped. Every request is an OpenAI
chat completion for a task from a fixed list: ``minions serve`` gets the task as the user message
and builds the prompt itself; llama.cpp's server gets the very prompt minions builds (system
message with the primitives, then the task) and the agent's GBNF grammar in its ``grammar``
field. Both get the same policy in every request: temperature 0 (greedy), ``repeat_penalty``
(``--repetition-penalty``, 1.3) over the last ``--repeat-last-n`` tokens (64, llama.cpp's rule:
its server is started with ``--last_n_tokens_size`` to match, minions gets ``repeat_last_n``),
and the same ``max_tokens``. Each returned tree is checked with the validator; "valid/s" counts
only valid trees, and the table says how many answers of each side were valid and how many hit
the token limit. The first request to each fresh server (the prompt's evaluation) is not timed.

Clients are closed loops (each sends its next request when the previous one returns) over a
shared number of requests per level (``--requests``, default ``max(4, clients)``). No request
starts after ``--max-seconds``; at ``--hard-seconds`` the level ends, and a request still running
counts as unfinished, with the time it had run as a lower bound of its latency (p99 is then
marked ``>``). Last, the same tasks are generated in this process with a warm
:class:`TreeGenerator` (what ``minions generate`` does after loading), for the p99 latency target
at one client. The default run (minions and llama.cpp) takes about five minutes on two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import httpx

HOST = "127.0.0.1"
TASKS = (
    "Find the good parts and bring them to the storage area.",
    "Collect the scrap and drop it in the waste area.",
    "Keep wandering until a good part is found, then pick it up.",
    "Clean the base: take any scrap you find there to the waste.",
    "Bring good parts from the source to the construction area.",
    "Stay in the base and stop moving.",
    "Pick up scrap parts and carry them away from the light.",
    "Search the arena for good parts and take them home.",
)


@dataclass(frozen=True)
class Level:
    server: str
    clients: int
    requests: int
    valid: int
    hit_limit: int
    errors: int
    unfinished: int
    seconds: float
    req_per_s: float
    valid_per_s: float
    p50_s: float
    p99_s: float


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0-100), linear between the two nearest ranks."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    k = (len(ordered) - 1) * q / 100
    lo, hi = int(k), min(int(k) + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (k - lo)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


@contextmanager
def server(name: str, cmd: list[str], port: int, ready: str, timeout: float) -> Iterator[str]:
    """Start a server process, wait until ``ready`` answers 200, always stop it."""
    log = tempfile.NamedTemporaryFile(  # noqa: SIM115 (kept open for the process's lifetime)
        prefix=f"bench-{name}-", suffix=".log", delete=False
    )
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://{HOST}:{port}"
    try:
        deadline = time.monotonic() + timeout
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with {proc.returncode}; log: {log.name}")
            try:
                if httpx.get(url + ready, timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"{name} not ready after {timeout:g} s; log: {log.name}")
            time.sleep(0.25)
        yield url
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        log.close()


def run_level(
    name: str,
    clients: int,
    total: int,
    max_seconds: float,
    hard_seconds: float,
    request: Callable[[httpx.Client, str, float], tuple[str, str] | None],
    is_valid: Callable[[str], bool],
) -> Level:
    """``clients`` closed-loop clients share ``total`` requests. No request starts after
    ``max_seconds``; one still running at ``hard_seconds`` is abandoned and counted unfinished,
    with ``hard_seconds`` as its (lower-bound) latency."""
    lock = threading.Lock()
    issued = 0
    latencies: list[float] = []
    valid = errors = unfinished = hit_limit = 0
    started = time.perf_counter()

    def client(index: int) -> None:
        nonlocal issued, valid, errors, unfinished, hit_limit
        with httpx.Client() as http:
            while True:
                with lock:
                    if issued >= total or time.perf_counter() - started > max_seconds:
                        return
                    task = TASKS[issued % len(TASKS)]
                    issued += 1
                t0 = time.perf_counter()
                left = max(1.0, hard_seconds - (t0 - started))
                try:
                    answer = request(http, task, left)
                except httpx.TimeoutException:
                    with lock:
                        unfinished += 1
                        latencies.append(hard_seconds - (t0 - started))
                    return
                except httpx.HTTPError as exc:
                    print(f"  {name}: request failed: {exc!r}", file=sys.stderr)
                    answer = None
                elapsed = time.perf_counter() - t0
                ok = answer is not None and is_valid(answer[0])
                with lock:
                    latencies.append(elapsed)
                    valid += ok
                    errors += answer is None
                    hit_limit += answer is not None and answer[1] == "length"

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = min(time.perf_counter() - started, hard_seconds)
    done = len(latencies) - unfinished
    return Level(
        name,
        clients,
        done,
        valid,
        hit_limit,
        errors,
        unfinished,
        round(wall, 2),
        round(done / wall, 3),
        round(valid / wall, 3),
        round(percentile(latencies, 50), 2),
        round(percentile(latencies, 99), 2),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--levels", default="1,4,16", help="concurrent clients (default 1,4,16)")
    parser.add_argument(
        "--requests", type=int, default=None, help="requests per level (default: max(4, clients))"
    )
    parser.add_argument(
        "--max-seconds",
        type=float,
        default=45.0,
        help="no request starts after this many seconds of a level",
    )
    parser.add_argument(
        "--hard-seconds",
        type=float,
        default=60.0,
        help="a level ends here; requests still running count as unfinished",
    )
    parser.add_argument(
        "--servers",
        default="minions,llama.cpp",
        help="comma list of minions, minions-batch (minions serve --batch-llama), "
        "minions-decoders (minions serve --decoders N), llama.cpp",
    )
    parser.add_argument("--max-tokens", type=int, default=384)
    parser.add_argument(
        "--repetition-penalty", type=float, default=1.3, help="for both servers (default 1.3)"
    )
    parser.add_argument(
        "--repeat-last-n",
        type=int,
        default=64,
        help="the penalty's window in tokens, for both servers (default 64, llama.cpp's)",
    )
    parser.add_argument("--max-batch", type=int, default=16, help="minions-batch: --max-batch")
    parser.add_argument(
        "--decoders",
        type=int,
        default=2,
        help="minions-decoders: minions serve --decoders N, sharing the cores (default 2)",
    )
    parser.add_argument("--model", default="default")
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="CPU threads for both servers (default: every core, for both: minions would "
        "otherwise count the free cores and llama.cpp's server take half of them)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    if args.threads is None:
        args.threads = os.cpu_count() or 1
    levels = [int(x) for x in args.levels.split(",")]

    from minions.core.compile import compile_grammar
    from minions.core.grammar import load_grammar
    from minions.core.primitives import load_agent, primitives_of
    from minions.core.validate import Validator
    from minions.generation.backends import llama_weights
    from minions.generation.models import resolve_model
    from minions.generation.prompts import PromptBuilder

    agent = load_agent("sim.robot:RobotAgent")
    grammar = load_grammar(None)
    gbnf = compile_grammar(grammar, primitives_of(agent), format="gbnf").text
    builder = PromptBuilder(primitives_of(agent), style="layman", shots=0)
    validator = Validator(grammar, agent)
    # llama.cpp's server runs the weights minions' server runs: the shipped model's cached merge
    gguf, lora = llama_weights(resolve_model(args.model))

    def is_valid(tree: str) -> bool:
        return validator.validate(tree).valid

    def content(r: httpx.Response) -> tuple[str, str] | None:
        """The answer's text and its finish reason."""
        if r.status_code != 200:
            print(f"  HTTP {r.status_code}: {r.text[:200]}", file=sys.stderr)
            return None
        choice = r.json()["choices"][0]
        return str(choice["message"]["content"]), str(choice.get("finish_reason"))

    policy = {
        "temperature": 0,
        "repeat_penalty": args.repetition_penalty,
        "repeat_last_n": args.repeat_last_n,
        "max_tokens": args.max_tokens,
    }

    def ask_minions(url: str) -> Callable[[httpx.Client, str, float], tuple[str, str] | None]:
        def ask(http: httpx.Client, task: str, timeout: float) -> tuple[str, str] | None:
            body = {"messages": [{"role": "user", "content": task}], **policy}
            return content(http.post(f"{url}/v1/chat/completions", json=body, timeout=timeout))

        return ask

    def ask_llama(url: str) -> Callable[[httpx.Client, str, float], tuple[str, str] | None]:
        def ask(http: httpx.Client, task: str, timeout: float) -> tuple[str, str] | None:
            body = {
                "messages": builder.build(task, format="chat"),
                "grammar": gbnf,
                **policy,
                "seed": 0,
            }
            return content(http.post(f"{url}/v1/chat/completions", json=body, timeout=timeout))

        return ask

    results: list[Level] = []

    def command(kind: str, port: int) -> tuple[list[str], str]:
        if kind.startswith("minions"):
            threads = ["--threads", str(args.threads)]
            extra: list[str] = []
            if kind == "minions-batch":
                extra = ["--batch-llama", "--max-batch", str(args.max_batch)]
            elif kind == "minions-decoders":  # the same threads, shared by the decoders
                extra = ["--decoders", str(args.decoders)]
            return [
                sys.executable,
                "-m",
                "minions.cli",
                "serve",
                "--host",
                HOST,
                "--port",
                str(port),
                "--model",
                args.model,
                "--max-queue",
                "256",
                "--log-level",
                "warning",
                *extra,
                *threads,
            ], "/health"
        cmd = [
            sys.executable,
            "-m",
            "llama_cpp.server",
            "--model",
            gguf,
            "--host",
            HOST,
            "--port",
            str(port),
            "--n_ctx",
            "4096",
            "--verbose",
            "False",
            "--last_n_tokens_size",
            str(args.repeat_last_n),
        ]
        if args.threads is not None:
            cmd += ["--n_threads", str(args.threads), "--n_threads_batch", str(args.threads)]
        if lora is not None:
            cmd += ["--lora_path", lora]
        return cmd, "/v1/models"

    t_start = time.perf_counter()
    kinds = [k.strip() for k in args.servers.split(",") if k.strip()]
    for kind in kinds:
        if kind not in ("minions", "minions-batch", "minions-decoders", "llama.cpp"):
            parser.error(
                f"unknown server {kind!r}; choose minions, minions-batch, minions-decoders, "
                "llama.cpp"
            )
        for clients in levels:
            # a fresh server per level: a level's abandoned requests cannot slow the next one
            port = free_port()
            cmd, ready = command(kind, port)
            with server(kind, cmd, port, ready, 300) as url:
                ask = ask_llama(url) if kind == "llama.cpp" else ask_minions(url)
                with httpx.Client() as http:
                    ask(http, TASKS[0], 300)  # the first request (prompt evaluation), not timed
                total = args.requests or max(4, clients)
                level = run_level(
                    kind, clients, total, args.max_seconds, args.hard_seconds, ask, is_valid
                )
            results.append(level)
            print(
                f"  {kind:13s} {clients:3d} clients: {level.requests} done, {level.valid} "
                f"valid, {level.hit_limit} hit the token limit, {level.unfinished} unfinished, "
                f"{level.valid_per_s:.3f} valid/s, "
                f"p50 {level.p50_s:.2f} s, p99 {level.p99_s:.2f} s",
                flush=True,
            )

    # `minions generate` in process: warm generator, one tree at a time
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator

    options: dict[str, Any] = {} if args.threads is None else {"n_threads": args.threads}
    gen = TreeGenerator(load_backend("llama", args.model, **options))
    same = {
        "max_tokens": args.max_tokens,
        "temperature": 0.0,
        "repetition_penalty": args.repetition_penalty,
        "repetition_last_n": args.repeat_last_n,
    }
    gen.generate(TASKS[0], **same)
    single: list[float] = []
    for task in TASKS[: max(4, args.requests or 4)]:
        t0 = time.perf_counter()
        gen.generate(task, **same)
        single.append(time.perf_counter() - t0)
    gen_p50, gen_p99 = percentile(single, 50), percentile(single, 99)

    print(
        f"\npolicy for both: greedy, repetition penalty {args.repetition_penalty} over the last "
        f"{args.repeat_last_n} tokens, max_tokens {args.max_tokens}"
    )
    print(
        f"{'server':13s} {'clients':>7s} {'done':>5s} {'valid':>5s} {'limit':>5s} {'unfin':>5s} "
        f"{'req/s':>7s} {'valid/s':>8s} {'p50 s':>7s} {'p99 s':>8s}"
    )
    for r in results:
        mark = ">" if r.unfinished else " "
        print(
            f"{r.server:13s} {r.clients:7d} {r.requests:5d} {r.valid:5d} {r.hit_limit:5d} "
            f"{r.unfinished:5d} "
            f"{r.req_per_s:7.3f} {r.valid_per_s:8.3f} {r.p50_s:7.2f} {mark}{r.p99_s:7.2f}"
        )
    ratios: dict[str, dict[int, float]] = {}
    by = {(r.server, r.clients): r for r in results}
    for name in ("minions", "minions-batch", "minions-decoders"):
        for c in levels:
            m, ll = by.get((name, c)), by.get(("llama.cpp", c))
            if m and ll and ll.valid_per_s > 0:
                ratios.setdefault(name, {})[c] = round(m.valid_per_s / ll.valid_per_s, 2)
    for name, row in ratios.items():
        print(
            f"valid trees/s, {name} / llama.cpp server: "
            + ", ".join(f"{c} clients {x:.2f}x" for c, x in row.items())
        )
    print(
        f"in-process generate (warm): p50 {gen_p50:.2f} s, p99 {gen_p99:.2f} s "
        f"over {len(single)} trees"
    )
    one = by.get(("minions", 1))
    if one:
        print(f"minions serve p99 at 1 client / generate p99: {one.p99_s / gen_p99:.2f}x")
    print(f"total {time.perf_counter() - t_start:.0f} s")
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "levels": [asdict(r) for r in results],
                    "ratios": ratios,
                    "generate": {"p50_s": gen_p50, "p99_s": gen_p99, "n": len(single)},
                    "max_tokens": args.max_tokens,
                    "threads": args.threads,
                    "decoders": args.decoders,
                    "policy": policy,
                    "model": gguf,
                },
                indent=2,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
