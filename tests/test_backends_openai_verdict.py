"""When the OpenAI-compatible backend counts an answer as constrained.

Only an answer that is a complete sentence of the grammar (the matcher in an accepting state)
counts when the server stopped; a valid prefix that stopped early does not. The server here is
a loopback HTTP server that ignores the ``grammar`` field and answers given texts, which is the
case the check exists for (the real llama.cpp server is tested in test_backends_openai.py).
"""

from __future__ import annotations

import json
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import pytest

from minions.core.compile import compile_grammar
from minions.generation.backends import DecodingParams
from minions.generation.backends.base import Constraint
from minions.generation.backends.openai_compat import OpenAICompatBackend
from sim.envs.foraging.trees import FIND
from tests.conftest import Rover

TREE = (
    "<BehaviorTree><Sequence><Condition>sees_rock</Condition>"
    "<ActuatorAction>drill</ActuatorAction></Sequence></BehaviorTree>"
)
CONSTRAINT = Constraint.from_compiled(
    compile_grammar(None, Rover, format="lark"), compile_grammar(None, Rover, format="gbnf")
)


class _Answers:
    """The (text, finish_reason) the server answers next, and the bodies it received."""

    def __init__(self) -> None:
        self.next: tuple[str, str] = ("", "stop")
        self.bodies: list[dict[str, Any]] = []


@pytest.fixture(scope="module")
def server() -> Iterator[tuple[str, _Answers]]:
    answers = _Answers()

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:
            length = int(self.headers.get("Content-Length", 0))
            answers.bodies.append(json.loads(self.rfile.read(length)))
            text, finish = answers.next
            payload = json.dumps(
                {
                    "choices": [{"text": text, "finish_reason": finish}],
                    "usage": {"completion_tokens": 7, "prompt_tokens": 3},
                }
            ).encode()
            self.send_response(200)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(payload)))
            self.end_headers()
            self.wfile.write(payload)

        def log_message(self, *args: Any) -> None:
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}/v1", answers
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=10)


@pytest.mark.parametrize(
    ("text", "verdict"),
    [
        (TREE, "complete"),
        (TREE[:-1], "prefix"),
        ("<BehaviorTree><Sequence>", "prefix"),
        ("", "prefix"),
        (TREE + " and more", "invalid"),
        ("<BehaviorTree><Parallel>", "invalid"),
        (FIND, "invalid"),  # the robot's primitives are not Rover's
    ],
)
def test_verdict(text: str, verdict: str) -> None:
    backend = OpenAICompatBackend(base_url="http://127.0.0.1:9/v1")
    try:
        assert backend.verdict(CONSTRAINT, text) == verdict
    finally:
        backend.close()


def _ask(backend: OpenAICompatBackend, answers: _Answers, text: str, finish: str) -> Any:
    answers.next = (text, finish)
    out = backend.generate("write a tree", grammar=CONSTRAINT, params=DecodingParams())
    assert answers.bodies[-1]["grammar"] == CONSTRAINT.gbnf  # it was sent every time
    return out


def test_a_prefix_that_stopped_early_is_not_constrained(server: tuple[str, _Answers]) -> None:
    url, answers = server
    backend = OpenAICompatBackend(base_url=url)
    try:
        early = _ask(backend, answers, "<BehaviorTree><Sequence><Condition>sees_rock", "stop")
        assert early.finish_reason == "stop" and not early.constrained
        assert backend.takes_grammar is None  # an early stop says nothing about the server
        done = _ask(backend, answers, TREE, "stop")
        assert done.constrained and backend.takes_grammar is True
        # a grammar-taking server cut by max_tokens: a valid prefix, constrained, incomplete
        cut = _ask(backend, answers, TREE[:40], "length")
        assert cut.finish_reason == "length" and cut.constrained
        # an answer outside the grammar shows the server ignores it
        wrong = _ask(backend, answers, "Sure! Here is a tree: " + TREE, "stop")
        assert not wrong.constrained and backend.takes_grammar is False
    finally:
        backend.close()


def test_without_the_check_trusting_gbnf_mode_counts_every_answer(
    server: tuple[str, _Answers],
) -> None:
    url, answers = server
    backend = OpenAICompatBackend(base_url=url, grammar_mode="gbnf")
    try:
        out = _ask(backend, answers, "<BehaviorTree>", "stop")
        assert out.constrained  # the documented meaning of grammar_mode="gbnf": trust the server
    finally:
        backend.close()
