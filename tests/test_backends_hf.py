"""The transformers backend with the embedded model (its GGUF file, dequantised and cached)."""

from __future__ import annotations

import functools
from typing import Any

import pytest

from minions.core.errors import ConfigError
from minions.core.primitives import load_agent, primitives_of
from minions.generation.backends import DecodingParams, load_backend
from minions.generation.generate import TreeGenerator
from minions.generation.prompts import STYLES
from tests.llm_support import TASKS, Picker

pytestmark = pytest.mark.slow

ROBOT = load_agent("sim.robot:RobotAgent")


@functools.cache
def hf_backend() -> Any:
    return load_backend("hf", "smollm2-135m", device="cpu")


def test_loads_the_embedded_gguf_on_cpu() -> None:
    backend = hf_backend()
    assert backend.device == "cpu" and backend.n_vocab == 49152
    assert backend.has_chat_template
    assert backend.render([{"role": "user", "content": "hi"}]).endswith("<|im_start|>assistant\n")


@pytest.mark.parametrize("style", STYLES)
def test_batched_constrained_trees_are_valid(style: str) -> None:
    gen = TreeGenerator(
        hf_backend(),
        agent=ROBOT,
        style=style,
        shots=1,
        params=DecodingParams(temperature=0.8, top_k=40, seed=1, max_tokens=110),
    )
    names = set(primitives_of(ROBOT).names())
    outs = gen.generate_many(list(TASKS[:3]))
    assert [o.task for o in outs] == list(TASKS[:3])
    for out in outs:
        assert out.valid and out.constrained, (out.reason, out.text)
        assert out.tokens_forced > 0
        assert out.tree is not None and {x.text for x in out.tree.leaves()} <= names


def test_batch_rows_match_single_runs_greedy() -> None:
    # padding and per-row forced tokens must not change what a row decodes
    gen = TreeGenerator(hf_backend(), agent=ROBOT, params=DecodingParams(max_tokens=80))
    tasks = ["Find parts", "Go to the base and stay there"]
    batch = gen.generate_many(tasks)
    single = [gen.generate(t) for t in tasks]
    assert [b.text for b in batch] == [s.text for s in single]
    backend = hf_backend()
    backend.prefix_cache = False  # the shared-prefix KV cache must not change the output
    try:
        assert [gen.generate(t).text for t in tasks] == [s.text for s in single]
    finally:
        backend.prefix_cache = True


def test_grammar_forbids_foreign_primitives() -> None:
    gen = TreeGenerator(hf_backend(), agent=Picker, params=DecodingParams(max_tokens=90))
    out = gen.generate("Use drop_part and state_seek_base_area now")
    assert out.valid and "drop_part" not in out.text


def test_token_limit_and_free_generation() -> None:
    short = TreeGenerator(hf_backend(), agent=ROBOT, params=DecodingParams(max_tokens=6))
    out = short.generate("Find parts")
    assert not out.valid and out.finish_reason == "length" and out.tokens_generated == 6
    free = TreeGenerator(
        hf_backend(), agent=ROBOT, constrain=False, params=DecodingParams(max_tokens=30)
    )
    out = free.generate("Find parts")
    assert not out.constrained and out.tokens_forced == 0


def test_bad_device() -> None:
    with pytest.raises(ConfigError, match="unknown device 'tpu'"):
        load_backend("hf", "default", device="tpu")
