"""Picking the next token from logits (numpy), shared by the backends that run their own loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from .base import SamplingParams

FloatArray = np.ndarray[Any, np.dtype[np.float32]]
BoolArray = np.ndarray[Any, np.dtype[np.bool_]]


def allowed_from_bitmask(bitmask: bytes, n_vocab: int) -> BoolArray:
    """llguidance's bitmask (one bit per token, little-endian) as a boolean array."""
    bits = np.unpackbits(np.frombuffer(bitmask, dtype=np.uint8), bitorder="little")
    allowed = np.zeros(n_vocab, dtype=bool)
    n = min(n_vocab, bits.shape[0])
    allowed[:n] = bits[:n].astype(bool)
    return allowed


def pick_token(
    logits: FloatArray,
    params: SamplingParams,
    rng: np.random.Generator,
    allowed: BoolArray | None = None,
    seen: set[int] | None = None,
) -> int:
    """The next token: greedy at temperature 0, else top-k / top-p sampling with ``rng``.

    ``allowed`` restricts the choice (the grammar's mask); only those entries are looked at, so a
    narrow mask makes the step cheaper, not dearer. ``seen`` are the tokens sampled so far, for
    ``params.repetition_penalty``.
    """
    if allowed is not None:
        candidates = np.flatnonzero(allowed)
        if candidates.size == 0:
            raise ValueError("the grammar allows no token")
        values = logits[candidates].astype(np.float64)
    else:
        candidates = None
        values = logits.astype(np.float64)
    if seen and params.repetition_penalty != 1.0:
        ids = candidates if candidates is not None else np.arange(values.shape[0])
        hit = np.isin(ids, np.fromiter(seen, dtype=np.int64, count=len(seen)))
        if hit.any():
            pen = params.repetition_penalty
            values[hit] = np.where(values[hit] > 0, values[hit] / pen, values[hit] * pen)
    if params.temperature == 0:
        best = int(np.argmax(values))
        return int(candidates[best]) if candidates is not None else best
    index = np.arange(values.shape[0])
    if 0 < params.top_k < values.shape[0]:
        index = np.argpartition(-values, params.top_k - 1)[: params.top_k]
        values = values[index]
    values = values / params.temperature
    values -= values.max()
    probs = np.exp(values)
    probs /= probs.sum()
    if params.top_p < 1.0:
        order = np.argsort(-probs)
        cumulative = np.cumsum(probs[order])
        keep = order[: int(np.searchsorted(cumulative, params.top_p)) + 1]
        index, probs = index[keep], probs[keep]
        probs /= probs.sum()
    choice = int(index[int(rng.choice(probs.shape[0], p=probs))])
    return int(candidates[choice]) if candidates is not None else choice
