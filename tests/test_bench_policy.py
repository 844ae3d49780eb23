"""The benchmark's one decoding policy: our loop and each baseline pick the same tokens.

``minions bench decode`` compares engines under one policy (greedy, repetition penalty over the
last 64 tokens, the same budget and stop). These tests check that the policy really is the same
by decoding with the real embedded model and comparing the texts token for token.
"""

from __future__ import annotations

import importlib.util

import pytest

from minions.core.errors import ConfigError
from minions.generation.backends import DecodingParams
from minions.generation.generate import TreeGenerator

from .llm_support import llama_backend, llama_gbnf_backend

POLICY = DecodingParams(
    temperature=0.0, max_tokens=40, repetition_penalty=1.3, repetition_last_n=64
)
TASK = "Collect the scrap and bring it to the waste area"


def test_repetition_last_n_is_checked() -> None:
    with pytest.raises(ConfigError, match="repetition_last_n must be >= 0"):
        DecodingParams(repetition_last_n=-1)


def test_our_free_loop_matches_llama_cpps_sampler() -> None:
    ours = llama_backend()
    theirs = llama_gbnf_backend()
    gen = TreeGenerator(ours, shots=1)
    prompt = gen.prompt(TASK)
    mine = ours.generate(prompt, params=POLICY)
    native = theirs.native_completion(theirs.tokenize(prompt), POLICY, POLICY.max_tokens)
    assert mine.text == native.text
    assert mine.tokens_sampled == native.tokens_sampled
    assert mine.finish_reason == native.finish_reason
    assert native.prefill_seconds < native.seconds


def test_a_constrained_completion_says_where_its_time_went() -> None:
    backend = llama_backend()
    gen = TreeGenerator(backend, shots=1)
    c = backend.generate(gen.prompt(TASK), grammar=gen.constraint, params=POLICY)
    assert c.tokens_forced > 0
    # every appended token was either sampled or forced (the end token is sampled, not kept)
    assert c.tokens_sampled + c.tokens_forced in (c.tokens_generated, c.tokens_generated + 1)
    assert 0 < c.mask_seconds < c.seconds - c.prefill_seconds
    assert 0 < c.forward_seconds < c.seconds - c.prefill_seconds
    assert c.mask_compute_seconds > 0
    assert 0 < c.forced_lookup_seconds < c.seconds - c.prefill_seconds


def test_a_mask_computed_beside_the_forward_pass_picks_the_same_tokens() -> None:
    """The decoder computes the next mask on a worker thread while the model evaluates: the same
    tokens come out as when every mask is computed in line, under greedy and sampled policies."""
    from minions.generation.decoding.sampler import SequenceDecoder

    backend = llama_backend()
    gen = TreeGenerator(backend, shots=1)
    prompt = backend.tokenize(gen.prompt(TASK))
    policies = (POLICY, DecodingParams(temperature=0.8, top_p=0.9, max_tokens=60, seed=7))
    for params in policies:
        outs = []
        for prefetch in (True, False):
            decoder = SequenceDecoder(
                params,
                n_vocab=backend.n_vocab,
                is_end=backend.is_end,
                matcher=backend.guidance().matcher(gen.constraint),
                prefetch=prefetch,
            )
            with backend._lock:
                backend._feed_prompt(prompt)
                while new := decoder.step(backend._logits()):
                    backend.llm.eval(new)
            outs.append((decoder.out, decoder.sampled_flags, decoder.finish))
        assert outs[0] == outs[1]
        assert outs[0][0]  # it wrote something


def test_our_llguidance_tokenizer_is_llguidances_own() -> None:
    """The backend builds llguidance's tokenizer itself (twice as fast as
    ``llguidance.llamacpp.lltokenizer_from_vocab``); both give the same masks."""
    import warnings

    from llguidance.llamacpp import lltokenizer_from_vocab

    from minions.generation.decoding.guidance import GuidanceCache

    backend = llama_backend()
    gen = TreeGenerator(backend, shots=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        theirs = GuidanceCache(lltokenizer_from_vocab(backend._vocab))
    ours = backend.guidance()
    assert ours.tokenizer.vocab_size == theirs.tokenizer.vocab_size
    assert ours.tokenizer.eos_token == theirs.tokenizer.eos_token
    tree = gen.generate("Collect the scrap and bring it to the waste area")
    tokens = backend.llm.tokenize(tree.text.encode(), add_bos=False, special=False)
    a, b = ours.matcher(gen.constraint), theirs.matcher(gen.constraint)
    for token in tokens[:40]:
        assert a.compute_bitmask() == b.compute_bitmask()
        assert a.consume_token(token) == b.consume_token(token)
    special = [backend.llm.token_eos(), backend.llm.token_bos()]
    assert ours.tokenizer.decode_bytes(special) == theirs.tokenizer.decode_bytes(special)


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("outlines") is None, reason="outlines (the outlines extra)"
)
def test_outlines_baseline_matches_our_constrained_loop() -> None:
    from minions.commands.bench_outlines import OutlinesBaseline
    from minions.generation.backends import load_backend

    backend = load_backend("hf", "smollm2-135m")
    gen = TreeGenerator(backend, shots=0)
    prompt = gen.prompt("Find good parts and pick them up.")
    assert isinstance(prompt, list)
    assert gen.constraint.lark is not None
    outlines = OutlinesBaseline(backend, gen.constraint.lark)
    policy = DecodingParams(
        temperature=0.0, max_tokens=128, repetition_penalty=1.3, repetition_last_n=64
    )
    theirs = outlines.generate(prompt, policy)
    mine = backend.generate(prompt, grammar=gen.constraint, params=policy)
    assert theirs.finish_reason == mine.finish_reason == "stop"
    assert theirs.text.strip() == mine.text.strip()
    assert theirs.tokens_forced == 0 and mine.tokens_forced > 0
