"""The minions keys a merged GGUF carries, and a reader for them that needs no ``gguf`` package.

``minions train export DIR -o OUT.gguf --format gguf`` writes one self-contained model file. So
that ``--model OUT.gguf`` prompts and samples it exactly as the trained directory would, the file
carries what ``minions.json`` says about inference, as GGUF metadata:

=================================  ========  ==============================================
``minions.prompt_format``          string    the prompt format it was trained on (``compact``)
``minions.base``                   string    the base model's name (provenance)
``minions.sampling.<name>``        float64   decoding defaults (``repetition_penalty``, ...)
=================================  ========  ==============================================

:func:`read_minions_metadata` walks the header's key/value section with :mod:`struct` over a
memory map (the tokenizer's 98k strings in ~0.02 s, where ``gguf.GGUFReader`` takes seconds), so
:func:`~minions.generation.models.resolve_model` can read it for every ``.gguf`` path and the
llama extra need not install ``gguf``.
:mod:`.gguf_check` walks the same header (:class:`Header`) to check a file before llama.cpp
opens it.
"""

from __future__ import annotations

import mmap
import struct
from pathlib import Path

PREFIX = "minions."
PROMPT_FORMAT = "minions.prompt_format"
BASE = "minions.base"
SAMPLING = "minions.sampling."

Value = str | int | float | bool

# GGUF value types (gguf.GGUFValueType): struct format of each scalar
SCALARS = {0: "<B", 1: "<b", 2: "<H", 3: "<h", 4: "<I", 5: "<i", 6: "<f", 7: "<?", 10: "<Q"}
SCALARS |= {11: "<q", 12: "<d"}
STRING, ARRAY = 8, 9
_MIN_SIZE = {STRING: 8, ARRAY: 12}
_U64 = struct.Struct("<Q")  # an empty string: its length; an empty array: type, count


class HeaderEnd(ValueError):
    """A read ran past the end of the file (a truncated header)."""


class Header:
    """A cursor over the bytes of a GGUF header; a read past the end is :class:`HeaderEnd`."""

    def __init__(self, data: mmap.mmap) -> None:
        self.data = data
        self.pos = 0

    def skip(self, n: int) -> None:
        if n > len(self.data) - self.pos:
            raise HeaderEnd("past the end of the file")
        self.pos += n

    def unpack(self, fmt: str) -> Value:
        size = struct.calcsize(fmt)
        if size > len(self.data) - self.pos:
            raise HeaderEnd("past the end of the file")
        (value,) = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += size
        return value  # type: ignore[no-any-return]

    def string(self) -> bytes:
        n = int(self.unpack("<Q"))
        start = self.pos
        self.skip(n)
        return self.data[start : self.pos]

    def _skip_strings(self, count: int) -> None:
        """Step over ``count`` strings (a tokenizer's vocabulary: ~50k of them in ~10 ms)."""
        data, end, pos = self.data, len(self.data), self.pos
        length = _U64.unpack_from
        for _ in range(count):
            if pos + 8 > end:
                raise HeaderEnd("past the end of the file")
            pos += 8 + length(data, pos)[0]
        if pos > end:
            raise HeaderEnd("past the end of the file")
        self.pos = pos

    def value(self, vtype: int, keep: bool) -> Value | None:
        if vtype == STRING:
            text = self.string()
            return text.decode("utf-8", "replace") if keep else None
        if vtype == ARRAY:
            sub, count = int(self.unpack("<I")), int(self.unpack("<Q"))
            if sub in SCALARS:
                self.skip(struct.calcsize(SCALARS[sub]) * count)
            elif sub in _MIN_SIZE:
                if _MIN_SIZE[sub] * count > len(self.data) - self.pos:
                    raise HeaderEnd("past the end of the file")  # also a garbage count: fail fast
                if sub == STRING:
                    self._skip_strings(count)
                else:
                    for _ in range(count):
                        self.value(sub, keep=False)
            else:
                raise ValueError(f"unknown GGUF value type {sub}")
            return None
        if vtype not in SCALARS:
            raise ValueError(f"unknown GGUF value type {vtype}")
        return self.unpack(SCALARS[vtype])


def read_minions_metadata(path: str | Path) -> dict[str, Value]:
    """The ``minions.*`` keys of a GGUF file (scalars and strings); ``{}`` when it has none or is
    not a little-endian GGUF v2/v3 file (llama.cpp then reports what is wrong when it loads)."""
    try:
        with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return _read(Header(data))
    except (OSError, ValueError, struct.error):
        return {}


def _read(header: Header) -> dict[str, Value]:
    if header.data[:4] != b"GGUF":
        return {}
    header.pos = 4
    if header.unpack("<I") not in (2, 3):  # v1 had 32-bit counts; a big-endian file reads huge
        return {}
    header.pos += 8  # the tensor count
    n_kv = int(header.unpack("<Q"))
    found: dict[str, Value] = {}
    for _ in range(n_kv):
        key = header.string().decode("utf-8", "replace")
        keep = key.startswith(PREFIX)
        value = header.value(int(header.unpack("<I")), keep)
        if keep and value is not None:
            found[key] = value
    return found
