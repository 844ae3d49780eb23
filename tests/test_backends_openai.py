"""The OpenAI-compatible backend against a real llama.cpp server (llama-cpp-python's) on a free
loopback port, started and always stopped by the tests."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

from minions.core.errors import BackendError, ConfigError
from minions.core.primitives import load_agent
from minions.generation.backends import DecodingParams, load_backend
from minions.generation.generate import TreeGenerator
from minions.generation.models import smollm2_path

pytestmark = pytest.mark.slow

ROBOT = load_agent("sim.robot:RobotAgent")
PARAMS = DecodingParams(max_tokens=160, repetition_penalty=1.3)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture(scope="module")
def server_url() -> Iterator[str]:
    # llama.cpp's server needs these (the dev extra installs them); missing, the test fails
    import httpx
    import pydantic_settings  # noqa: F401
    import sse_starlette  # noqa: F401
    import starlette_context  # noqa: F401

    port = _free_port()
    cmd = [
        sys.executable,
        "-m",
        "llama_cpp.server",
        "--model",
        str(smollm2_path()),
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--n_ctx",
        "4096",
        "--n_threads",
        "1",
        "--n_threads_batch",
        "1",
        "--verbose",
        "False",
    ]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    url = f"http://127.0.0.1:{port}/v1"
    try:
        deadline = time.monotonic() + 90
        while True:
            if proc.poll() is not None:
                err = proc.stderr.read().decode()[-2000:] if proc.stderr else ""
                pytest.fail(f"llama.cpp server exited with {proc.returncode}: {err}")
            try:
                if httpx.get(f"{url}/models", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                pytest.fail("llama.cpp server did not start in 90 s")
            time.sleep(0.3)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        if proc.stderr:
            proc.stderr.close()


def test_grammar_is_sent_and_verified(server_url: str) -> None:
    # the first request of the session warms a cold server: give a loaded machine time
    backend = load_backend("openai", "smollm2", base_url=server_url, timeout=240)
    gen = TreeGenerator(backend, agent=ROBOT, shots=1, params=PARAMS)
    out = gen.generate("Find good parts and pick them up.")
    assert out.valid, (out.reason, out.text)
    assert out.constrained and out.attempts == 1
    assert backend.takes_grammar is True  # type: ignore[attr-defined]
    assert out.tokens_generated > 0 and out.prompt_tokens > 0


def test_raw_prompt_goes_to_completions(server_url: str) -> None:
    backend = load_backend("openai", "smollm2", base_url=server_url, grammar_mode="gbnf")
    gen = TreeGenerator(backend, agent=ROBOT, shots=2, prompt_format="modular", params=PARAMS)
    out = gen.generate("Collect the scrap")
    assert out.valid and out.constrained


def test_without_grammar_it_validates_and_retries(server_url: str) -> None:
    backend = load_backend("openai", "smollm2", base_url=server_url, grammar_mode="none")
    gen = TreeGenerator(
        backend, agent=ROBOT, shots=2, retries=1, params=DecodingParams(max_tokens=120)
    )
    out = gen.generate("fly to the moon")
    assert not out.constrained
    assert out.extra["validity_guaranteed"] is False
    assert out.attempts == (1 if out.valid else 2)
    if not out.valid:
        assert out.report.issues and out.reason


def test_batch_is_in_order(server_url: str) -> None:
    backend = load_backend("openai", "smollm2", base_url=server_url, max_concurrency=2)
    gen = TreeGenerator(
        backend, agent=ROBOT, params=DecodingParams(max_tokens=120, repetition_penalty=1.3)
    )
    tasks = ["Find parts", "Go to the base"]
    outs = gen.generate_many(tasks)
    assert [o.task for o in outs] == tasks
    assert all(o.valid for o in outs)


def test_unreachable_server_is_a_backend_error() -> None:
    backend = load_backend("openai", "m", base_url=f"http://127.0.0.1:{_free_port()}/v1", timeout=5)
    with pytest.raises(BackendError, match="cannot reach"):
        backend.generate("hello", params=DecodingParams(max_tokens=4))


def test_bad_grammar_mode() -> None:
    with pytest.raises(ConfigError, match="valid: auto, gbnf, none"):
        load_backend("openai", "m", grammar_mode="lark")
