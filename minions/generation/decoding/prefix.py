"""The shared prompt prefix: how much of a prompt a backend's kept state already covers.

Every backend that runs its own loop keeps the evaluated state of a prompt prefix (the system
prompt and the shots) and evaluates only what follows: llama.cpp in its context (and, for
batches, in a reserved sequence copied to each), transformers as a KV cache; on disk through
:mod:`~minions.generation.decoding.prefix_store`. They all measure the overlap with
:func:`shared_prefix`.
"""

from __future__ import annotations

from collections.abc import Sequence


def shared_prefix(first: Sequence[int], *others: Sequence[int]) -> int:
    """How many leading tokens every sequence has in common (``len(first)`` when alone)."""
    n = len(first)
    for other in others:
        limit = min(n, len(other))
        k = 0
        while k < limit and first[k] == other[k]:
            k += 1
        n = k
    return n
