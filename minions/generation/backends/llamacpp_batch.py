"""Batched decoding on llama.cpp: several prompts decoded together in one multi-sequence context.

:class:`BatchedLlama` wraps a loaded
:class:`~minions.generation.backends.llamacpp.LlamaCppBackend` and
keeps its single-prompt path (``generate`` is the backend's own, so one request at a time costs
exactly what ``minions generate`` costs). ``generate_batch`` runs the prompts as parallel
sequences of a second llama.cpp context over the same weights:

* every sequence has its own KV stream (``kv_unified=False``: with a unified cache the logits
  of one sequence moved by up to 0.7 with the other sequences' cells present);
* the prompts' common prefix (the system prompt with the primitives, the chat template) is
  evaluated once into a reserved sequence, copied to each sequence's stream, and kept there
  between calls, so a batch with the usual prefix evaluates only each prompt's own tail, all
  tails in one ``llama_decode``;
* each step, every unfinished sequence gets its grammar mask from its own llguidance matcher,
  picks its token exactly as the backend's own loop does (repetition penalty on sampled tokens,
  the wrap-up near the token limit; prompt ``i`` samples with ``seed + i``), adds the tokens
  the grammar forces, and all of them are evaluated in one ``llama_decode``.

A decode step over many sequences reads the weights once, but on a CPU the step is compute-bound
and the single-prompt path already evaluates forced tokens several at a time, so the gain is
small. Measured on two shared cores (one llama.cpp thread, SmolLM2-135M): 16 prompts in process
20.2 s batched against 28.1 s one at a time (1.39x); through ``minions serve``, 0.570 against
0.564 valid trees/s at 16 clients and 0.33 against 0.53 at 4 (a step in which sequences add
different numbers of forced tokens is split by llama.cpp into several micro-batches, since each
sequence has its own KV stream). Hence the server uses it only with ``--batch-llama``; it should
pay where a step is memory-bound (GPU offload, more cores), which is not measured yet.
Every tree is constrained by the grammar, and a batch is deterministic (same prompts, same
trees). It is not batch-invariant: the prompt logits equal the single-prompt path's bit for bit,
but llama.cpp splits a step in which sequences add different numbers of tokens (forced tokens)
into several micro-batches, and those logits can then differ (by up to 0.5 here), so a sampled
tree, and rarely a greedy one, can differ from the tree the same request gets alone. A chunk
whose prompt plus ``max_tokens`` does not fit a sequence's ``seq_ctx`` tokens is generated one
prompt at a time instead.

Build it with :meth:`LlamaCppBackend.batching() <.llamacpp.LlamaCppBackend.batching>`; it uses
only the backend's public surface (``new_context``, ``llama_cpp``, ``tokenize``, ``guidance``,
``is_end``, ``detokenize``). The server builds it for the llama backend with ``--batch-llama``
and ``max_batch > 1``.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ...core.errors import BackendError, ConfigError
from ..decoding.guidance import WrapUp
from ..decoding.prefix import shared_prefix
from ..decoding.sampler import SequenceDecoder
from .base import (
    DEFAULT_PARAMS,
    Completion,
    Constraint,
    DecodingParams,
    Prompt,
)

FloatArray = np.ndarray[Any, np.dtype[np.float32]]


@dataclass
class _Seq:
    """One prompt's place in a batched decode; ``decoder`` holds its tokens and grammar state."""

    index: int
    tokens: list[int]
    decoder: SequenceDecoder
    pos: int = 0
    logits: FloatArray | None = None
    seconds: float = 0.0


class BatchedLlama:
    """A llama.cpp backend whose ``generate_batch`` decodes its prompts together."""

    name = "llama"
    batched = True

    def __init__(
        self, backend: Any, *, max_batch: int = 16, seq_ctx: int = 1536, unified: bool = False
    ) -> None:
        if max_batch < 1 or seq_ctx < 64:
            raise ConfigError(
                f"max_batch must be >= 1 and seq_ctx >= 64, got {max_batch}, {seq_ctx}"
            )
        self.backend = backend
        self.model = backend.model
        self.max_batch = max_batch
        self.seq_ctx = seq_ctx
        self._lc = lc = backend.llama_cpp
        n_seq = max_batch + 1  # the last sequence holds the shared prefix
        # the backend's own settings, so that the logits match its single-sequence context
        ctx = backend.new_context(n_ctx=seq_ctx * n_seq, n_seq_max=n_seq, unified=unified)
        self._ctx = ctx
        self._mem = lc.llama_get_memory(ctx)
        self._prefix_seq = max_batch
        self._prefix: list[int] = []
        self._resident = [0] * max_batch  # prefix tokens already in each sequence's stream
        self.n_batch = 512
        self._batch = lc.llama_batch_init(self.n_batch, 0, 1)
        self._lock = threading.Lock()
        self.n_vocab = backend.n_vocab

    def close(self) -> None:
        if self._ctx is not None:
            self._lc.llama_batch_free(self._batch)
            self._lc.llama_free(self._ctx)
            self._ctx = None

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    # ----- the protocol --------------------------------------------------------------------

    def generate(
        self,
        prompt: Prompt,
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> Completion:
        """One prompt: the backend's own path."""
        result: Completion = self.backend.generate(prompt, grammar=grammar, params=params)
        return result

    def generate_batch(
        self,
        prompts: Sequence[Prompt],
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> list[Completion]:
        """Decode the prompts together, ``max_batch`` at a time; prompt ``i`` uses ``seed + i``."""
        if len(prompts) <= 1:
            return [self.generate(p, grammar=grammar, params=params) for p in prompts]
        out: list[Completion] = []
        for start in range(0, len(prompts), self.max_batch):
            chunk = prompts[start : start + self.max_batch]
            seeds = [
                None if params.seed is None else params.seed + start + i for i in range(len(chunk))
            ]
            tokens = [self.backend.tokenize(p) for p in chunk]
            if max(len(t) for t in tokens) + params.max_tokens > self.seq_ctx:
                out.extend(
                    self.generate(p, grammar=grammar, params=replace(params, seed=seed))
                    for p, seed in zip(chunk, seeds, strict=True)
                )
                continue
            with self._lock:
                out.extend(self._decode(tokens, grammar, params, seeds))
        return out

    # ----- llama.cpp plumbing --------------------------------------------------------------

    def _submit(self, entries: list[tuple[int, int, int, bool]]) -> dict[int, FloatArray]:
        """Evaluate ``(seq, pos, token, want_logits)`` entries, ``n_batch`` at a time; the
        logits of the entries that want them, by sequence."""
        lc, batch = self._lc, self._batch
        logits: dict[int, FloatArray] = {}
        for start in range(0, len(entries), self.n_batch):
            part = entries[start : start + self.n_batch]
            for i, (seq, pos, token, want) in enumerate(part):
                batch.token[i] = token
                batch.pos[i] = pos
                batch.n_seq_id[i] = 1
                batch.seq_id[i][0] = seq
                batch.logits[i] = want
            batch.n_tokens = len(part)
            status = lc.llama_decode(self._ctx, batch)
            if status != 0:
                raise BackendError(
                    f"llama_decode failed with status {status} (a full context "
                    "returns 1: lower max_batch or max_tokens)"
                )
            for i, (seq, _pos, _token, want) in enumerate(part):
                if want:
                    ptr = lc.llama_get_logits_ith(self._ctx, i)
                    logits[seq] = np.ctypeslib.as_array(ptr, shape=(self.n_vocab,)).copy()
        return logits

    def _share_prefix(self, prompts: list[list[int]]) -> int:
        """Put the prompts' common prefix in every batch sequence's stream; its length."""
        # every prompt keeps one token of its own
        common = min(shared_prefix(*prompts), min(len(p) for p in prompts) - 1)
        first = prompts[0]
        kept = shared_prefix(self._prefix, first[:common])
        lc, mem, master = self._lc, self._mem, self._prefix_seq
        if kept < len(self._prefix):
            lc.llama_memory_seq_rm(mem, master, kept, -1)
            self._prefix = self._prefix[:kept]
            self._resident = [min(r, kept) for r in self._resident]
        if common > kept:
            new = first[kept:common]
            self._submit([(master, kept + j, t, False) for j, t in enumerate(new)])
            self._prefix = first[:common]
        for i in range(len(prompts)):
            if self._resident[i] == common:
                lc.llama_memory_seq_rm(mem, i, common, -1)  # the last call's tail
            else:
                # streams are copied whole (llama.cpp copies across streams only in full)
                lc.llama_memory_seq_rm(mem, i, -1, -1)
                if common:
                    lc.llama_memory_seq_cp(mem, master, i, -1, -1)
                self._resident[i] = common
        return common

    def _decode(
        self,
        prompts: list[list[int]],
        grammar: Constraint | None,
        params: DecodingParams,
        seeds: list[int | None],
    ) -> list[Completion]:
        lc, backend = self._lc, self.backend
        started = time.perf_counter()
        prefix = self._share_prefix(prompts)
        seqs: list[_Seq] = []
        entries: list[tuple[int, int, int, bool]] = []
        for i, tokens in enumerate(prompts):
            matcher = backend.guidance().matcher(grammar) if grammar is not None else None
            wrap = (
                WrapUp(backend.guidance().tokenizer, grammar, params.max_tokens)
                if grammar is not None and getattr(grammar, "nesting_tags", None)
                else None
            )
            decoder = SequenceDecoder(
                params,
                n_vocab=self.n_vocab,
                is_end=backend.is_end,
                matcher=matcher,
                wrap=wrap,
                seed=seeds[i],
            )
            s = _Seq(i, tokens, decoder)
            seqs.append(s)
            tail = tokens[prefix:]
            entries.extend((i, prefix + j, t, j == len(tail) - 1) for j, t in enumerate(tail))
            s.pos = len(tokens)
        for seq, logits in self._submit(entries).items():
            seqs[seq].logits = logits
        try:
            while True:
                entries = []
                for s in seqs:
                    if not s.decoder.done:
                        entries.extend(self._step(s, started))
                if not entries:
                    break
                for seq, logits in self._submit(entries).items():
                    seqs[seq].logits = logits
        finally:
            for s in seqs:  # free the tails, keep the shared prefix for the next call
                lc.llama_memory_seq_rm(self._mem, s.index, prefix, -1)
        out = []
        for s in seqs:
            d = s.decoder
            text = backend.detokenize(d.out)
            out.append(
                Completion(
                    text=text,
                    tokens_generated=len(d.out),
                    tokens_forced=d.forced,
                    seconds=s.seconds,
                    finish_reason=d.finish or "length",
                    constrained=d.matcher is not None,
                    prompt_tokens=len(s.tokens),
                )
            )
        return out

    @staticmethod
    def _step(s: _Seq, started: float) -> list[tuple[int, int, int, bool]]:
        """Pick ``s``'s next token (and the forced ones after it); the entries to evaluate."""
        assert s.logits is not None
        new = s.decoder.step(s.logits)
        if not new:
            s.seconds = time.perf_counter() - started
            return []
        entries = [(s.index, s.pos + j, t, j == len(new) - 1) for j, t in enumerate(new)]
        s.pos += len(new)
        return entries
