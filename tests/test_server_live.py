"""``minions serve`` as a real process: uvicorn on a free loopback port, the embedded model, an
API key, and the ``openai`` Python client talking to it. The server is always stopped."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import httpx
import pytest

from minions.core.grammar import load_grammar
from minions.core.primitives import load_agent
from minions.core.validate import Validator

pytestmark = pytest.mark.slow

KEY = "test-key-123"
TASK = "Find the good parts and bring them to the storage area."


@dataclass(frozen=True)
class Live:
    url: str
    process: subprocess.Popen[bytes]

    def client(self) -> httpx.Client:
        return httpx.Client(
            base_url=self.url, timeout=120, headers={"Authorization": f"Bearer {KEY}"}
        )


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    port = free_port()
    log = (tmp_path_factory.mktemp("serve") / "serve.log").open("wb")
    cmd = [
        sys.executable,
        "-m",
        "minions.cli",
        "serve",
        "--port",
        str(port),
        "--api-key",
        KEY,
        "--log-level",
        "warning",
    ]
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 180
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"minions serve exited with {proc.returncode}; see {log.name}")
            try:
                if httpx.get(f"{url}/health", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"minions serve was not healthy after 180 s; see {log.name}")
            time.sleep(0.25)
        yield Live(url, proc)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


@pytest.fixture(scope="module")
def checker() -> Validator:
    return Validator(load_grammar(None), load_agent("sim.robot:RobotAgent"))


def test_health_models_and_auth(live: Live) -> None:
    health = httpx.get(f"{live.url}/health").json()
    assert health["status"] == "ok" and health["backend"] == "llama"
    r = httpx.get(f"{live.url}/v1/models")
    assert r.status_code == 401 and "missing API key" in r.json()["error"]["message"]
    with live.client() as c:
        # default: the foraging world's goals-first model, served under its name
        assert c.get("/v1/models").json()["data"][0]["id"] == "foraging-goals"


def test_trees_over_http(live: Live, checker: Validator) -> None:
    with live.client() as c:
        r = c.post("/v1/trees", json={"task": TASK})
    assert r.status_code == 200, r.text
    assert r.json()["valid"] is True and checker.validate(r.json()["tree"]).valid


def test_bad_input_keeps_the_server_serving(live: Live) -> None:
    with live.client() as c:
        r = c.post(
            "/v1/simulate",
            content=b'{"tree": "<!DOCTYPE x [<!ENTITY a \\"b\\">]>'
            b'<BehaviorTree>&a;</BehaviorTree>"}',
            headers={"content-type": "application/json"},
        )
        assert r.status_code == 422 and "DTD" in r.json()["error"]["message"]
        r = c.post("/v1/trees", content=b"{not json", headers={"content-type": "application/json"})
        assert r.status_code == 400
        r = c.post(
            "/v1/validate", content=b"x" * 2_000_000, headers={"content-type": "application/json"}
        )
        assert r.status_code == 413
        r = c.post("/v1/trees", json={"task": TASK, "max_tokens": 10**9})
        assert r.status_code == 422
        tree = (
            "<BehaviorTree><Sequence><Condition>is_good_part_detected</Condition>"
            "<ActuatorAction>pick_up_part</ActuatorAction></Sequence></BehaviorTree>"
        )
        r = c.post("/v1/simulate", json={"tree": tree, "steps": 100})
        assert r.status_code == 200 and r.json()["metrics"]["steps"] == 100
    assert live.process.poll() is None


def test_concurrent_clients_all_get_valid_trees(live: Live, checker: Validator) -> None:
    tasks = [
        "Collect the scrap and drop it in the waste area.",
        TASK,
        "Keep wandering until a good part is found, then pick it up.",
    ]

    def ask(task: str) -> httpx.Response:
        with live.client() as c:
            return c.post("/v1/trees", json={"task": task})

    with ThreadPoolExecutor(len(tasks)) as pool:
        responses = list(pool.map(ask, tasks))
    assert [r.status_code for r in responses] == [200] * len(tasks)
    assert all(checker.validate(r.json()["tree"]).valid for r in responses)


def test_openai_client(live: Live, checker: Validator) -> None:
    import openai  # the dev extra's

    client = openai.OpenAI(base_url=f"{live.url}/v1", api_key=KEY, max_retries=0, timeout=120)
    completion = client.chat.completions.create(
        model="minions", messages=[{"role": "user", "content": TASK}], temperature=0, max_tokens=384
    )
    content = completion.choices[0].message.content
    assert content is not None and checker.validate(content).valid
    assert completion.choices[0].finish_reason == "stop"
    assert completion.usage is not None and completion.usage.completion_tokens > 0

    stream = client.chat.completions.create(
        model="minions",
        messages=[{"role": "user", "content": "Take the scrap to the waste."}],
        stream=True,
    )
    parts = [chunk.choices[0].delta.content or "" for chunk in stream if chunk.choices]
    assert checker.validate("".join(parts)).valid

    bad = openai.OpenAI(base_url=f"{live.url}/v1", api_key="wrong", max_retries=0)
    with pytest.raises(openai.AuthenticationError, match="invalid API key"):
        bad.chat.completions.create(model="m", messages=[{"role": "user", "content": TASK}])
    with pytest.raises(openai.UnprocessableEntityError, match="max_tokens: must be at most"):
        client.chat.completions.create(
            model="m", messages=[{"role": "user", "content": TASK}], max_tokens=10**8
        )


def test_stream_over_http_is_sse(live: Live) -> None:
    with (
        live.client() as c,
        c.stream(
            "POST",
            "/v1/chat/completions",
            json={"messages": [{"role": "user", "content": TASK}], "stream": True},
        ) as r,
    ):
        assert r.headers["content-type"].startswith("text/event-stream")
        data = [line[6:] for line in r.iter_lines() if line.startswith("data: ")]
    assert data[-1] == "[DONE]"
    assert json.loads(data[-2])["choices"][0]["finish_reason"] == "stop"
