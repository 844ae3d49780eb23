"""Picking the next token from logits (numpy), shared by the backends that run their own loop."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ...core.errors import BackendError
from .background import Job
from .params import DecodingParams

if TYPE_CHECKING:
    from .guidance import WrapUp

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
    params: DecodingParams,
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


class SequenceDecoder:
    """One sequence's decoding under an optional grammar: the step every backend's loop shares.

    :meth:`step` takes the logits after the tokens evaluated so far and returns the tokens to
    evaluate next: the sampled one and, under a grammar, the tokens it forces after it (closing
    tags, the rest of a primitive's name), which are appended without sampling. An empty list
    means the sequence has finished; :attr:`finish` says why ("stop" or "length"). The backend
    owns the forward passes (one sequence, a batch of rows, or llama.cpp's sequences).

    Under a grammar the next step's mask is computed while the backend evaluates the tokens a
    step returned (``prefetch=True``, the default): the step hands its tokens back, a worker
    thread asks llguidance for the next mask (:class:`~.background.Job`), and the next :meth:`step`
    only waits for what is left of it. The first mask is started when the decoder is built, so
    it overlaps the prompt's evaluation.

    It counts its sampling steps (:attr:`sampled`), the seconds a step spent on the grammar's
    masks (:attr:`mask_seconds`: waiting for the mask and narrowing it near the budget; the
    decoding path's cost), asking llguidance which tokens the grammar forces
    (:attr:`forced_seconds`), and the seconds the masks took to compute wherever they ran
    (:attr:`mask_compute_seconds`), for the per-sampled-token figures of ``minions bench decode``.
    """

    def __init__(
        self,
        params: DecodingParams,
        *,
        n_vocab: int,
        is_end: Callable[[int], bool],
        matcher: Any = None,
        wrap: WrapUp | None = None,
        max_tokens: int | None = None,
        seed: int | None = None,
        prefetch: bool = True,
    ) -> None:
        self.params = params
        self.n_vocab = n_vocab
        self.is_end = is_end
        self.matcher = matcher
        self.wrap = wrap
        self.max_tokens = params.max_tokens if max_tokens is None else max_tokens
        self.rng = np.random.default_rng(params.seed if seed is None else seed)
        self.out: list[int] = []
        self.sampled_flags: list[bool] = []
        """Per token of :attr:`out`: sampled (True) or forced by the grammar (False)."""
        self.seen: set[int] = set()
        last_n = params.repetition_last_n
        self._recent: deque[int] | None = deque(maxlen=last_n) if last_n > 0 else None
        self.forced = 0
        self.sampled = 0
        self.mask_seconds = 0.0
        self.forced_seconds = 0.0
        self.mask_compute_seconds = 0.0
        self.finish: Literal["stop", "length"] | None = None
        self.prefetch = prefetch and matcher is not None
        self._next_mask: Job[tuple[BoolArray, float]] | None = None
        self._start_mask()

    def _compute_mask(self) -> tuple[BoolArray, float]:
        started = time.perf_counter()
        allowed = allowed_from_bitmask(self.matcher.compute_bitmask(), self.n_vocab)
        return allowed, time.perf_counter() - started

    def _start_mask(self) -> None:
        """Compute the next step's mask in the background (the matcher is not touched again
        until :meth:`_mask` has it)."""
        if self.prefetch:
            self._next_mask = Job(self._compute_mask, name="minions-mask")

    def _mask(self) -> BoolArray:
        future, self._next_mask = self._next_mask, None
        allowed, seconds = future.result() if future is not None else self._compute_mask()
        self.mask_compute_seconds += seconds
        return allowed

    @property
    def done(self) -> bool:
        return self.finish is not None

    def _end(self, reason: Literal["stop", "length"]) -> list[int]:
        self.finish = reason
        return []

    def _append(self, new: list[int]) -> None:
        """``new[0]`` was sampled, the rest forced."""
        self.out.extend(new)
        self.sampled_flags.extend([True] + [False] * (len(new) - 1))

    def step(self, logits: FloatArray) -> list[int]:
        """The tokens to evaluate next; ``[]`` once the sequence has finished."""
        if self.finish is not None:
            return []
        if len(self.out) >= self.max_tokens:
            return self._end("length")
        logits = logits[: self.n_vocab]
        matcher = self.matcher
        seen = self.seen if self._recent is None else set(self._recent)
        self.sampled += 1
        if matcher is None:
            token = pick_token(logits, self.params, self.rng, seen=seen)
            self.seen.add(token)
            if self.is_end(token):
                return self._end("stop")
            new = [token]
        else:
            started = time.perf_counter()
            allowed = self._mask()
            if self.wrap is not None and self.wrap.active(len(self.out)):
                allowed = self.wrap.filter(allowed)
            self.mask_seconds += time.perf_counter() - started
            token = pick_token(logits, self.params, self.rng, allowed, seen)
            self.seen.add(token)
            if not matcher.consume_token(token):
                raise BackendError(f"the grammar matcher failed: {matcher.get_error()}")
            if matcher.is_stopped():
                if not self.is_end(token):
                    self._append([token])
                return self._end("stop")
            new = [token]
            started = time.perf_counter()
            forced = matcher.compute_ff_tokens()[: self.max_tokens - len(self.out) - 1]
            self.forced_seconds += time.perf_counter() - started
            if forced:
                if not matcher.consume_tokens(forced):
                    raise BackendError(f"the grammar matcher failed: {matcher.get_error()}")
                new.extend(forced)
                self.forced += len(forced)
                if matcher.is_stopped():
                    self._append(new)
                    return self._end("stop")
        self._append(new)
        if self._recent is not None:
            self._recent.extend(new)
        if len(self.out) >= self.max_tokens:
            return self._end("length")
        if self.wrap is not None:
            self.wrap.feed(new)
        self._start_mask()
        return new
