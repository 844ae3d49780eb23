"""``TransformersBackend.from_model``: a model already in memory (one being trained), whose
prompt-prefix cache follows its weights."""

from __future__ import annotations

import functools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from minions.core.errors import ConfigError
from minions.generation.backends import DecodingParams, load_backend
from minions.generation.backends.hf import TransformersBackend
from minions.generation.decoding.prefix_store import PrefixStore

pytestmark = pytest.mark.slow

PROMPT = [
    {
        "role": "system",
        "content": "You write behavior trees for a swarm of foraging robots. The base lies at the "
        "bottom of the arena, the storage on its left, the construction on its right; good parts "
        "appear at the light, scrap lies everywhere else.",
    },
    {"role": "user", "content": "Say what the robots should do first."},
]
GREEDY = DecodingParams(max_tokens=12)


@functools.cache
def loaded() -> Any:
    return load_backend("hf", "smollm2-135m", device="cpu", persist_prefix=False)


@pytest.fixture
def value_weight() -> Iterator[Any]:
    """Layer 0's value projection (it feeds every cached key/value), restored afterwards."""
    import torch

    lm = loaded().lm
    weight = next(p for n, p in lm.named_parameters() if "layers.0." in n and "v_proj" in n)
    saved = weight.detach().clone()
    yield weight
    with torch.no_grad():
        weight.copy_(saved)


def test_wraps_the_model_and_tokenizer_it_is_given() -> None:
    base = loaded()
    wrapped = TransformersBackend.from_model(base.lm, base.tokenizer, name="in-training")
    assert wrapped.lm is base.lm and wrapped.tokenizer is base.tokenizer
    assert wrapped.model == "in-training" and wrapped.device == "cpu"
    assert wrapped.n_vocab == base.n_vocab and wrapped.prefix_store is None
    assert wrapped.generate(PROMPT, params=GREEDY).text == base.generate(PROMPT, params=GREEDY).text


def test_the_prefix_cache_follows_the_weights(value_weight: Any) -> None:
    import torch

    base = loaded()
    cached = TransformersBackend.from_model(base.lm, base.tokenizer)
    before = cached.generate(PROMPT, params=GREEDY).text
    assert cached._prefix is not None  # the prompt's prefix is cached now
    stale = TransformersBackend.from_model(base.lm, base.tokenizer)
    stale.generate(PROMPT, params=GREEDY)

    with torch.no_grad():  # what an optimizer step does: an in-place change
        value_weight.mul_(-1.0)
    fresh = TransformersBackend.from_model(base.lm, base.tokenizer, prefix_cache=False)
    expected = fresh.generate(PROMPT, params=GREEDY).text
    assert expected != before  # the change matters to the output
    assert cached.generate(PROMPT, params=GREEDY).text == expected

    # a cache that ignored the change would answer from the old keys and values
    stale.weights_version = lambda: stale._weights  # type: ignore[method-assign]
    assert stale.generate(PROMPT, params=GREEDY).text != expected

    with torch.no_grad():
        value_weight.mul_(-1.0)
    assert cached.generate(PROMPT, params=GREEDY).text == before


def test_a_loaded_backend_stops_using_its_stored_prefixes_once_trained(tmp_path: Path) -> None:
    import torch

    backend = TransformersBackend("smollm2-135m", device="cpu", prefix_store=PrefixStore(tmp_path))
    backend.generate(PROMPT, params=GREEDY)
    assert backend.prefix_store is not None
    weight = next(p for n, p in backend.lm.named_parameters() if "layers.0." in n and "v_proj" in n)
    with torch.no_grad():
        weight.mul_(0.5)
    backend.generate(PROMPT, params=GREEDY)
    assert backend.prefix_store is None  # the files describe the weights as loaded, not these


def test_a_training_model_decodes_in_eval_mode_and_goes_back() -> None:
    base = loaded()
    wrapped = TransformersBackend.from_model(base.lm, base.tokenizer)
    expected = wrapped.generate(PROMPT, params=GREEDY).text
    base.lm.train()
    try:
        assert wrapped.generate(PROMPT, params=GREEDY).text == expected
        assert base.lm.training
    finally:
        base.lm.eval()


def test_refuses_what_is_not_a_model_or_a_tokenizer() -> None:
    base = loaded()
    with pytest.raises(ConfigError, match="not a model with parameters"):
        TransformersBackend.from_model(object(), base.tokenizer)
    with pytest.raises(ConfigError, match="not a tokenizer"):
        TransformersBackend.from_model(base.lm, object())
