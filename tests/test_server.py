"""``minions serve`` in process: every endpoint and every error, with the real embedded model.

One llama.cpp backend (SmolLM2-135M) is loaded for the module and shared by the apps built here
(the backend serialises its calls). Requests go through FastAPI's TestClient, or through httpx's
ASGI transport where several must be in flight at once.
"""

from __future__ import annotations

import asyncio
import json
import sys
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from minions.core.errors import ConfigError
from minions.core.validate import Validator
from minions.generation.backends import load_backend
from minions.generation.generate import TreeGenerator
from minions.server import ServerSettings, create_app

pytestmark = [
    pytest.mark.slow,
    # llguidance builds its tokenizer through llama-cpp-python's deprecated token API
    pytest.mark.filterwarnings("ignore:llama_token_.* is deprecated:DeprecationWarning"),
]

GOOD = (
    "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_random_walk</StateAction></Selector></BehaviorTree>"
)
TASK = "Find the good parts and bring them to the storage area."


@pytest.fixture(scope="module")
def generator() -> TreeGenerator:
    gen = TreeGenerator(load_backend("llama", "smollm2-135m"))
    gen.generate("warm up", max_tokens=8)  # the system prompt evaluated once for the module
    return gen


def _settings(**kw: Any) -> ServerSettings:
    return ServerSettings(warmup=False, **kw)  # the module's generator is warm already


@pytest.fixture(scope="module")
def checker(generator: TreeGenerator) -> Validator:
    return generator.validator


@pytest.fixture(scope="module")
def client(generator: TreeGenerator) -> Iterator[TestClient]:
    with TestClient(create_app(generator, settings=_settings())) as c:
        yield c


def _valid(checker: Validator, xml: str) -> bool:
    return checker.validate(xml).valid


def _error(response: Any, status: int, match: str) -> None:  # httpx or TestClient response
    assert response.status_code == status, response.text
    message = response.json()["error"]["message"]
    assert match in message, message


# ----- health, models, docs ------------------------------------------------------------------


def test_health_when_loaded(client: TestClient) -> None:
    r = client.get("/health")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ok" and body["backend"] == "llama"
    assert body["batching"] is False  # llama.cpp queues unless --batch-llama


@pytest.mark.parametrize(
    ("settings", "batching"),
    [({}, False), ({"batch_llama": True, "max_batch": 1}, False), ({"batch_llama": True}, True)],
)
def test_llama_batching_is_opt_in(
    generator: TreeGenerator, settings: dict[str, Any], batching: bool
) -> None:
    with TestClient(create_app(generator, settings=_settings(**settings))) as c:
        assert c.get("/health").json()["batching"] is batching


def test_health_is_503_before_the_model_is_loaded() -> None:
    cold = TestClient(create_app(ServerSettings()))  # lifespan not run: nothing loads
    r = cold.get("/health")
    assert r.status_code == 503 and r.json()["status"] == "loading"
    _error(cold.post("/v1/trees", json={"task": TASK}), 503, "still loading")
    # validation needs no model
    assert cold.post("/v1/validate", json={"tree": GOOD}).json()["valid"] is True


def test_a_model_that_fails_to_load_is_reported() -> None:
    with TestClient(create_app(ServerSettings(model="/nonexistent/model.gguf"))) as c:
        for _ in range(100):
            r = c.get("/health")
            if r.json()["status"] != "loading":
                break
            time.sleep(0.02)
        assert r.status_code == 503 and r.json()["status"] == "error"
        assert "unknown model" in r.json()["detail"]
        _error(c.post("/v1/trees", json={"task": TASK}), 503, "loading the model failed")


def test_models_and_openapi(client: TestClient) -> None:
    r = client.get("/v1/models")
    assert r.status_code == 200
    data = r.json()["data"]
    assert data[0]["object"] == "model" and data[0]["id"] == "SmolLM2-135M-Instruct.Q4_1"
    spec = client.get("/openapi.json").json()
    for path in (
        "/health",
        "/v1/models",
        "/v1/trees",
        "/v1/chat/completions",
        "/v1/simulate",
        "/v1/validate",
    ):
        assert path in spec["paths"]
    assert client.get("/docs").status_code == 200


# ----- trees ---------------------------------------------------------------------------------


def test_trees(client: TestClient, checker: Validator) -> None:
    r = client.post("/v1/trees", json={"task": TASK})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["valid"] is True and body["issues"] == [] and body["constrained"] is True
    assert body["finish_reason"] == "stop" and body["tokens"] > body["tokens_forced"] > 0
    assert body["seconds"] > 0 and body["wall_seconds"] >= body["seconds"]
    assert _valid(checker, body["tree"])


def test_trees_with_options(client: TestClient, checker: Validator) -> None:
    body = {
        "task": "Take the scrap to the waste.",
        "style": "technical",
        "temperature": 0.8,
        "top_p": 0.95,
        "seed": 7,
        "max_tokens": 384,
    }
    r = client.post("/v1/trees", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["valid"] is True and _valid(checker, r.json()["tree"])


def test_trees_with_llama_cpps_penalty_rule(client: TestClient, checker: Validator) -> None:
    """The benchmark's policy: the same request body as llama.cpp's server takes."""
    body = {"task": TASK, "temperature": 0, "repeat_penalty": 1.3, "repeat_last_n": 64}
    r = client.post("/v1/trees", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["valid"] is True and _valid(checker, r.json()["tree"])


def test_trees_token_limit_reached_is_an_invalid_answer(client: TestClient) -> None:
    r = client.post("/v1/trees", json={"task": TASK, "max_tokens": 4})
    assert r.status_code == 200
    body = r.json()
    assert body["valid"] is False and body["finish_reason"] == "length"
    assert "token limit (4)" in body["reason"]


@pytest.mark.parametrize(
    ("body", "status", "match"),
    [
        ({}, 422, "task: Field required"),
        ({"task": ""}, 422, "task: String should have at least 1 character"),
        ({"task": 5}, 422, "task: Input should be a valid string"),
        ({"task": TASK, "temperature": "hot"}, 422, "temperature: Input should be a valid number"),
        ({"task": TASK, "temperature": -1}, 422, "temperature: Input should be greater than"),
        ({"task": TASK, "max_tokens": 10**9}, 422, "max_tokens: must be at most 2048"),
        ({"task": TASK, "max_tokens": 0}, 422, "max_tokens: Input should be greater than"),
        ({"task": TASK, "shots": 9}, 422, "shots: Input should be less than or equal to 2"),
        ({"task": TASK, "style": "poetic"}, 422, "style: Input should be 'layman'"),
        ({"task": TASK, "seed": -3}, 422, "seed: Input should be greater than"),
        ({"task": TASK, "repeat_penalty": 0.5}, 422, "repeat_penalty: Input should be greater"),
        ({"task": TASK, "repeat_last_n": -1}, 422, "repeat_last_n: Input should be greater"),
        ({"task": TASK, "color": "red"}, 422, "color: Extra inputs are not permitted"),
        ({"task": "x" * 5000}, 422, "task: String should have at most 4000 characters"),
        ([1, 2], 422, "Input should be a valid dictionary"),
    ],
)
def test_trees_bad_requests(client: TestClient, body: Any, status: int, match: str) -> None:
    _error(client.post("/v1/trees", json=body), status, match)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b'{"task": ', "malformed JSON body at character 9"),
        (b"{'task': 'x'}", "malformed JSON body at character 1"),
        (b"\xff\xfe", "malformed JSON"),
    ],
)
def test_malformed_json(client: TestClient, content: bytes, match: str) -> None:
    r = client.post("/v1/trees", content=content, headers={"content-type": "application/json"})
    _error(r, 400, match)


def test_oversized_bodies(client: TestClient) -> None:
    big = json.dumps({"task": TASK, "pad": "x" * 1_100_000}).encode()
    _error(
        client.post("/v1/trees", content=big, headers={"content-type": "application/json"}),
        413,
        "larger than the server's limit of 1000000 bytes",
    )

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it arrives
        yield b'{"tree": "'
        for _ in range(20):
            yield b"x" * 100_000
        yield b'"}'

    r = client.post("/v1/validate", content=chunks(), headers={"content-type": "application/json"})
    _error(r, 413, "larger than the server's limit")
    assert client.get("/health").status_code == 200


def test_unknown_route_and_method(client: TestClient) -> None:
    _error(client.get("/v1/nothing"), 404, "Not Found")
    _error(client.get("/v1/trees"), 405, "Method Not Allowed")


# ----- chat completions (OpenAI-compatible) --------------------------------------------------


def _chat(task: str, **extra: Any) -> dict[str, Any]:
    return {
        "model": "minions",
        "messages": [
            {"role": "system", "content": "You are a helpful assistant."},
            {"role": "user", "content": "hello"},
            {"role": "assistant", "content": "Hi! What should the robots do?"},
            {"role": "user", "content": task},
        ],
        **extra,
    }


def test_chat_completions(client: TestClient, checker: Validator) -> None:
    r = client.post("/v1/chat/completions", json=_chat(TASK, temperature=0, max_tokens=384))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["object"] == "chat.completion" and body["id"].startswith("chatcmpl-")
    (choice,) = body["choices"]
    assert choice["message"]["role"] == "assistant" and choice["finish_reason"] == "stop"
    assert choice["valid"] is True and _valid(checker, choice["message"]["content"])
    usage = body["usage"]
    assert usage["total_tokens"] == usage["prompt_tokens"] + usage["completion_tokens"] > 0


def test_chat_completions_n(client: TestClient, checker: Validator) -> None:
    r = client.post(
        "/v1/chat/completions",
        json=_chat("Keep the base clean of scrap.", n=2, temperature=0.9, seed=3),
    )
    assert r.status_code == 200, r.text
    choices = r.json()["choices"]
    assert [c["index"] for c in choices] == [0, 1]
    assert all(_valid(checker, c["message"]["content"]) for c in choices)


def test_chat_completions_stream(client: TestClient, checker: Validator) -> None:
    with client.stream("POST", "/v1/chat/completions", json=_chat(TASK, stream=True)) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        events = [line[len("data: ") :] for line in r.iter_lines() if line.startswith("data: ")]
    assert events[-1] == "[DONE]"
    chunks = [json.loads(e) for e in events[:-1]]
    assert all(c["object"] == "chat.completion.chunk" for c in chunks)
    assert chunks[0]["choices"][0]["delta"]["role"] == "assistant"
    assert chunks[-1]["choices"][0]["finish_reason"] == "stop"
    text = "".join(c["choices"][0]["delta"].get("content", "") for c in chunks)
    assert _valid(checker, text)


def test_chat_content_parts(client: TestClient) -> None:
    body = {
        "messages": [{"role": "user", "content": [{"type": "text", "text": TASK}]}],
        "max_tokens": 4,
    }
    r = client.post("/v1/chat/completions", json=body)
    assert r.status_code == 200 and r.json()["choices"][0]["finish_reason"] == "length"


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ({"messages": []}, "messages: List should have at least 1 item"),
        ({}, "messages: Field required"),
        ({"messages": [{"role": "system", "content": "hi"}]}, "no user message"),
        ({"messages": [{"role": "user", "content": "  "}]}, "no user message"),
        ({"messages": [{"role": "wizard", "content": "x"}]}, "messages.0.role: Input should be"),
        (_chat(TASK, n=50), "n: must be at most 8"),
        (_chat(TASK, max_tokens=10**7), "max_tokens: must be at most 2048"),
        (_chat(TASK, max_completion_tokens=10**7), "max_tokens: must be at most 2048"),
        (_chat(TASK, temperature=9), "temperature: Input should be less than or equal to 2"),
    ],
)
def test_chat_bad_requests(client: TestClient, body: dict[str, Any], match: str) -> None:
    _error(client.post("/v1/chat/completions", json=body), 422, match)


# ----- validate and simulate -----------------------------------------------------------------

HOSTILE = {
    "external entity": '<?xml version="1.0"?><!DOCTYPE b [<!ENTITY x SYSTEM "file:///etc/passwd">'
    "]><BehaviorTree><Sequence><Condition>&x;</Condition></Sequence></BehaviorTree>",
    "billion laughs": '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
    + "".join(
        f'<!ENTITY lol{i} "{("&lol" + str(i - 1) + ";") * 10 if i > 1 else "&lol;" * 10}">'
        for i in range(1, 10)
    )
    + "]><BehaviorTree>&lol9;</BehaviorTree>",
    "deep nesting": "<BehaviorTree>"
    + "<Sequence>" * 5000
    + "</Sequence>" * 5000
    + "</BehaviorTree>",
    "many nodes": "<BehaviorTree><Sequence>"
    + "<Condition>is_good_part_detected</Condition>" * 20_000
    + "</Sequence></BehaviorTree>",
    "not xml": "rm -rf / ; <<<>>>",
    "unknown primitive": "<BehaviorTree><Sequence><Condition>self_destruct</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence></BehaviorTree>",
}


def test_validate(client: TestClient) -> None:
    r = client.post("/v1/validate", json={"tree": GOOD})
    assert r.status_code == 200 and r.json() == {"valid": True, "issues": []}
    r = client.post("/v1/validate", json={"tree": HOSTILE["unknown primitive"]})
    body = r.json()
    assert r.status_code == 200 and body["valid"] is False
    (issue,) = body["issues"]
    assert issue["found"] == "self_destruct" and "is_good_part_detected" in issue["allowed"]
    assert issue["path"] == "/BehaviorTree/Sequence/Condition"


@pytest.mark.parametrize("name", list(HOSTILE))
def test_validate_hostile_xml(client: TestClient, name: str) -> None:
    r = client.post("/v1/validate", json={"tree": HOSTILE[name]})
    assert r.status_code == 200 and r.json()["valid"] is False
    assert "root:" not in r.text  # nothing from /etc/passwd came back


def test_simulate(client: TestClient) -> None:
    r = client.post("/v1/simulate", json={"tree": GOOD, "seed": 3, "steps": 200, "agents": 5})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["env"] == "Foraging-v1" and body["seed"] == 3
    metrics = body["metrics"]
    assert metrics["n_agents"] == 5 and metrics["steps"] == 200
    again = client.post("/v1/simulate", json={"tree": GOOD, "seed": 3, "steps": 200, "agents": 5})
    assert again.json()["metrics"] == metrics  # same seed, same tree, same metrics


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("external entity", "DTD or entity declarations are refused"),
        ("billion laughs", "DTD or entity declarations are refused"),
        ("deep nesting", "tree: line 1"),
        ("many nodes", "tree: "),
        ("not xml", "tree: "),
        ("unknown primitive", "'self_destruct'"),
    ],
)
def test_simulate_hostile_xml(client: TestClient, name: str, match: str) -> None:
    _error(client.post("/v1/simulate", json={"tree": HOSTILE[name]}), 422, match)
    assert client.get("/health").status_code == 200  # still serving


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ({"tree": GOOD, "steps": 10**7}, "steps: must be at most 5000"),
        ({"tree": GOOD, "agents": 10**5}, "agents: must be at most 100"),
        ({"tree": GOOD, "parts": 10**5}, "parts: must be at most 200"),
        ({"tree": GOOD, "steps": 0}, "steps: Input should be greater than or equal to 1"),
        ({"tree": GOOD, "env": "Other"}, "env: Extra inputs are not permitted"),
        ({"steps": 10}, "tree: Field required"),
        ({"tree": ["x"]}, "tree: Input should be a valid string"),
    ],
)
def test_simulate_bad_requests(client: TestClient, body: dict[str, Any], match: str) -> None:
    _error(client.post("/v1/simulate", json=body), 422, match)


def test_simulate_timeout(generator: TreeGenerator) -> None:
    with TestClient(create_app(generator, settings=_settings(simulate_timeout_s=0.001))) as c:
        r = c.post("/v1/simulate", json={"tree": GOOD, "steps": 5000, "agents": 100})
        _error(r, 504, "the simulation took longer than 0.001 s")


# ----- auth ----------------------------------------------------------------------------------


def test_api_key(generator: TreeGenerator) -> None:
    with TestClient(create_app(generator, settings=_settings(api_key="s3cret"))) as c:
        r = c.post("/v1/validate", json={"tree": GOOD})
        _error(r, 401, "missing API key")
        assert r.headers["www-authenticate"] == "Bearer"
        _error(
            c.post("/v1/validate", json={"tree": GOOD}, headers={"Authorization": "Bearer wrong"}),
            401,
            "invalid API key",
        )
        _error(c.get("/v1/models", headers={"Authorization": "Basic s3cret"}), 401, "invalid")
        ok = c.post("/v1/validate", json={"tree": GOOD}, headers={"Authorization": "Bearer s3cret"})
        assert ok.status_code == 200 and ok.json()["valid"] is True
        assert c.get("/health").status_code == 200  # open, for load balancers


# ----- concurrency ---------------------------------------------------------------------------


async def _post_many(
    app: FastAPI, bodies: list[tuple[str, dict[str, Any]]]
) -> list[httpx.Response]:
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test", timeout=120) as c:
            return list(await asyncio.gather(*(c.post(url, json=b) for url, b in bodies)))


@pytest.mark.parametrize("batch_llama", [False, True])
def test_concurrent_requests_are_all_valid(
    generator: TreeGenerator, checker: Validator, batch_llama: bool
) -> None:
    tasks = [
        "Collect the scrap and drop it in the waste area.",
        TASK,
        "Wander around until you find a good part, then carry it to the base.",
        "Stay still.",
    ]
    bodies = [("/v1/trees", {"task": t}) for t in tasks[:2]] + [
        ("/v1/chat/completions", {"messages": [{"role": "user", "content": t}]}) for t in tasks[2:]
    ]
    app = create_app(generator, settings=_settings(batch_llama=batch_llama))
    responses = asyncio.run(_post_many(app, bodies))
    assert [r.status_code for r in responses] == [200] * 4
    trees = [r.json()["tree"] for r in responses[:2]] + [
        r.json()["choices"][0]["message"]["content"] for r in responses[2:]
    ]
    assert all(_valid(checker, t) for t in trees)


def test_full_queue_is_503(generator: TreeGenerator, checker: Validator) -> None:
    app = create_app(generator, settings=_settings(max_queue=1))
    responses = asyncio.run(_post_many(app, [("/v1/trees", {"task": TASK})] * 4))
    codes = [r.status_code for r in responses]
    assert 503 in codes and 200 in codes, codes
    for r in responses:
        if r.status_code == 503:
            _error(r, 503, "the server is busy: 1 requests are already waiting")
            assert r.headers["retry-after"] == "1"
        else:
            assert _valid(checker, r.json()["tree"])


def test_request_timeout_is_504(generator: TreeGenerator) -> None:
    app = create_app(generator, settings=_settings(request_timeout_s=0.05))
    responses = asyncio.run(_post_many(app, [("/v1/trees", {"task": TASK, "max_tokens": 64})] * 2))
    for r in responses:
        _error(r, 504, "no tree after 0.05 s")


# ----- the command line ----------------------------------------------------------------------


def test_serve_rejects_an_unknown_backend(capsys: pytest.CaptureFixture[str]) -> None:
    from minions.cli import main

    assert main(["serve", "--backend", "nope"]) == 2
    assert "unknown backend 'nope'; valid: llama, hf, openai" in capsys.readouterr().err


def test_serve_without_fastapi_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from minions.cli import main

    monkeypatch.setitem(sys.modules, "fastapi", None)  # import fastapi -> ImportError
    assert main(["serve"]) == 2
    assert "pip install 'minions[server]'" in capsys.readouterr().err


def test_serve_settings_from_flags() -> None:
    from minions.cli import build_parser
    from minions.commands.serve import settings_from_args

    args = build_parser().parse_args(
        ["serve", "--api-key", "k", "--max-batch", "4", "--batch-llama", "--threads", "2"]
    )
    s = settings_from_args(args)
    assert (s.api_key, s.max_batch, s.batch_llama, s.backend_options) == (
        "k",
        4,
        True,
        {"n_threads": 2},
    )
    assert args.host == "127.0.0.1"  # loopback by default


def test_serve_with_env_takes_the_worlds_robot_and_shipped_model() -> None:
    from minions.cli import build_parser
    from minions.commands.serve import settings_from_args
    from minions.generation.models import ENV_ADAPTERS, SHIPPED_GOALS, env_default

    s = settings_from_args(build_parser().parse_args(["serve", "--env", "Zones-v0"]))
    assert s.agent == "sim.envs.zones.robot:ZoneRobot"
    assert s.model == "zones-goals"  # not the foraging adapter
    plain = settings_from_args(build_parser().parse_args(["serve"]))
    assert plain.model == "foraging-goals"  # the foraging world's own, by its name
    assert env_default("Foraging-v1") == ENV_ADAPTERS["Foraging-v1"] == SHIPPED_GOALS[plain.model]


def test_two_decoders_serve_concurrent_requests(
    generator: TreeGenerator, checker: Validator
) -> None:
    # --decoders 2: two model contexts, one thread each, taking requests from one queue
    tasks = [TASK, "Collect the scrap and drop it in the waste area.", "Stay still.", TASK]
    app = create_app(ServerSettings(model="smollm2-135m", decoders=2))

    async def once_loaded() -> tuple[dict[str, Any], list[httpx.Response]]:
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app)
            client = httpx.AsyncClient(transport=transport, base_url="http://t", timeout=120)
            async with client as c:
                for _ in range(600):
                    health = (await c.get("/health")).json()
                    if health["status"] != "loading":
                        break
                    await asyncio.sleep(0.1)
                posts = (c.post("/v1/trees", json={"task": t, "max_tokens": 160}) for t in tasks)
                return health, list(await asyncio.gather(*posts))

    health, responses = asyncio.run(once_loaded())
    assert health["status"] == "ok" and health["decoders"] == 2, health
    assert [r.status_code for r in responses] == [200] * 4, [r.text for r in responses]
    worker = app.state.minions.worker
    assert worker.decoders == 2 and sum(worker.stats.per_decoder) == 4
    assert min(worker.stats.per_decoder) >= 1  # both decoders took requests
    trees = [r.json()["tree"] for r in responses]
    assert all(_valid(checker, t) for t in trees)
    # greedy: each decoder (one thread) writes the tree the module's generator writes
    assert trees == [generator.generate(t, max_tokens=160).xml for t in tasks]


def test_decoders_with_a_loaded_generator_is_reported(generator: TreeGenerator) -> None:
    with TestClient(create_app(generator, settings=ServerSettings(decoders=2))) as c:
        for _ in range(100):
            r = c.get("/health")
            if r.json()["status"] != "loading":
                break
            time.sleep(0.02)
        assert r.json()["status"] == "error" and "decoders > 1" in r.json()["detail"]


def test_decoders_and_llama_batching_exclude_each_other() -> None:
    with pytest.raises(ConfigError, match="choose one"):
        ServerSettings(decoders=2, batch_llama=True)
    with pytest.raises(ConfigError, match="decoders must be > 0"):
        ServerSettings(decoders=0)
