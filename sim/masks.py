"""Sets of agents as Python integers: bit ``g`` is agent ``g``.

The vectorised executor moves masks through a tree's Selector and Sequence nodes thousands of
times per simulation. Python's ``&``, ``|`` and ``~`` on an int cost tens of nanoseconds whatever
the swarm's size (a 1,000-agent mask is 16 machine words), where a numpy call on a small array
costs a microsecond. :class:`BitPacker` converts between masks and boolean arrays.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

BoolArray = npt.NDArray[np.bool_]


class BitPacker:
    """Packs boolean arrays of length ``n`` into ints and back."""

    __slots__ = ("_weights", "full", "n", "nbytes")

    def __init__(self, n: int) -> None:
        if n < 0:
            raise ValueError("n must be >= 0")
        self.n = n
        self.nbytes = max(1, (n + 7) // 8)
        self.full = (1 << n) - 1
        # up to 62 agents a mask fits an int64: one dot product packs a whole row
        self._weights = (np.int64(1) << np.arange(n, dtype=np.int64)) if n <= 62 else None

    def pack(self, arr: BoolArray) -> int:
        """The mask whose bit ``g`` is ``arr[g]``."""
        if self._weights is not None:
            return int(self._weights @ arr)
        return int.from_bytes(np.packbits(arr, bitorder="little").tobytes(), "little")

    def pack_rows(self, arr: BoolArray) -> list[int]:
        """One mask per row of a ``(k, n)`` boolean array."""
        if self._weights is not None:
            rows: list[int] = (arr @ self._weights).tolist()
            return rows
        packed = np.packbits(arr, axis=1, bitorder="little")
        return [int.from_bytes(row.tobytes(), "little") for row in packed]

    def pack_columns(self, arr: BoolArray) -> list[int]:
        """One mask per column of an ``(n, k)`` boolean array."""
        if self._weights is not None:
            cols: list[int] = (self._weights @ arr).tolist()
            return cols
        return self.pack_rows(arr.T)

    def unpack(self, mask: int) -> BoolArray:
        """The boolean array of ``mask`` (length ``n``)."""
        raw = np.frombuffer(mask.to_bytes(self.nbytes, "little"), dtype=np.uint8)
        return np.unpackbits(raw, count=self.n, bitorder="little").view(np.bool_)

    def indices(self, mask: int) -> npt.NDArray[np.intp]:
        """The set bits of ``mask`` in increasing order."""
        return np.flatnonzero(self.unpack(mask))


def range_mask(start: int, stop: int) -> int:
    """The mask of agents ``start .. stop-1``."""
    return ((1 << (stop - start)) - 1) << start
