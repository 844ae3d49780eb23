"""Batching in the server: llama.cpp multi-sequence decoding and the worker that merges requests.

With the real embedded model: a batch gives valid trees, deterministically, one seed per prompt;
concurrent greedy requests share one batched call and sampled ones keep their own.
"""

from __future__ import annotations

import copy
from concurrent.futures import wait
from dataclasses import replace

import pytest

from minions.generation.backends import load_backend
from minions.generation.generate import TreeGenerator
from minions.server.worker import Job, ModelWorker

pytestmark = [
    pytest.mark.slow,
    pytest.mark.filterwarnings("ignore:llama_token_.* is deprecated:DeprecationWarning"),
]

TASKS = [
    "Find the good parts and bring them to the storage area.",
    "Collect the scrap and drop it in the waste area.",
    "Stay in the base and stop moving.",
]


@pytest.fixture(scope="module")
def generator() -> TreeGenerator:
    gen = TreeGenerator(load_backend("llama", "smollm2-135m"))
    gen.generate("warm up", max_tokens=8)
    return gen


@pytest.fixture(scope="module")
def batched(generator: TreeGenerator) -> TreeGenerator:
    gen = copy.copy(generator)
    gen.backend = generator.backend.batching(max_batch=4)
    return gen


def test_batch_gives_valid_trees(generator: TreeGenerator, batched: TreeGenerator) -> None:
    together = batched.generate_many(TASKS)
    assert all(g.valid and g.constrained for g in together)
    # the prompt's logits are those of the single path, so the first choices agree; llama.cpp
    # is not batch-invariant later on (see minions.generation.backends.llamacpp_batch), so only
    # validity and determinism are asserted, not equality with one-at-a-time trees
    assert [g.xml for g in batched.generate_many(TASKS)] == [g.xml for g in together]


def test_sampled_batch_uses_one_seed_per_prompt(batched: TreeGenerator) -> None:
    params = replace(batched.params, temperature=1.0, seed=11)
    first = batched.generate_many([TASKS[0]] * 3, params=params)
    assert all(g.valid for g in first)
    assert len({g.xml for g in first}) > 1  # seeds 11, 12, 13: not one tree three times
    again = batched.generate_many([TASKS[0]] * 3, params=params)
    assert [g.xml for g in again] == [g.xml for g in first]


def test_a_prompt_longer_than_a_sequence_falls_back(generator: TreeGenerator) -> None:
    gen = copy.copy(generator)
    gen.backend = generator.backend.batching(max_batch=2, seq_ctx=256)
    out = gen.generate_many(TASKS[:2], max_tokens=16)  # 700-token prompts: one at a time
    assert [g.tokens_generated for g in out] == [16, 16]


def test_worker_merges_concurrent_greedy_requests(batched: TreeGenerator) -> None:
    worker = ModelWorker(batched, max_batch=4, batch_wait_s=0.05)
    assert worker.batching
    worker.start()
    try:
        futures = [worker.submit(Job([t], batched.params)) for t in TASKS]
        done, _ = wait(futures, timeout=300)
        assert len(done) == len(TASKS)
        assert all(f.result()[0].valid for f in futures)
    finally:
        worker.stop()
    assert worker.stats.largest_batch >= 2 and worker.stats.calls < len(TASKS)
    assert worker.stats.trees == len(TASKS)


def test_sampled_requests_keep_their_own_call(batched: TreeGenerator) -> None:
    worker = ModelWorker(batched, max_batch=4, batch_wait_s=0.05)
    worker.start()
    try:
        params = replace(batched.params, temperature=0.8, seed=5, max_tokens=24)
        futures = [worker.submit(Job([t], params)) for t in TASKS[:2]]
        wait(futures, timeout=300)
    finally:
        worker.stop()
    assert worker.stats.calls == 2 and worker.stats.largest_batch == 1


def test_batch_applies_a_trained_adapter() -> None:
    # llama.cpp sets a LoRA adapter per context: the batch's own context must get it too, or a
    # trained model's batch is decoded by the untrained base (0 of 3 trees alike, before the fix)
    trained = TreeGenerator(load_backend("llama", "default"))
    batched = copy.copy(trained)
    batched.backend = trained.backend.batching(max_batch=4)
    alone = [trained.generate(t).xml for t in TASKS]
    together = [g.xml for g in batched.generate_many(TASKS)]
    assert sum(a == b for a, b in zip(alone, together, strict=True)) >= 2  # not batch-invariant
