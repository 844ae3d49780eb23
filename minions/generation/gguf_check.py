"""Check a GGUF file (a base model, a merged model, a LoRA adapter) before llama.cpp opens it.

llama.cpp reads a GGUF header and trusts it: a LoRA adapter cut short (a partial copy, a full
disk) makes ``llama_adapter_lora_init`` fail, which llama-cpp-python does not notice (it tests
the returned pointer against ``None``, and a NULL pointer is not ``None``), so the first decode
through the NULL adapter kills the process with a segmentation fault. The checks here read only
the header, with the struct walk of :mod:`.gguf_meta` over a memory map (no tensor data, no
``gguf`` package; the shipped 93 MB base in ~0.1 s, where ``gguf.GGUFReader`` takes seconds):

* the magic ``GGUF`` and a version llama.cpp reads (2 or 3, little-endian);
* the key/value section and the tensor table lie inside the file;
* at least one tensor, and every tensor's data (offset + size from its ggml type and shape)
  ends within the file: a truncated file fails here;
* a model is not an adapter (``general.type``);
* an adapter is one (``general.type == "adapter"`` and ``adapter.type == "lora"`` when present),
  for the base's ``general.architecture``, and each of its ``X.lora_a`` / ``X.lora_b`` pairs
  fits the base's tensor ``X`` (the shapes llama.cpp checks).

Every failure is a :class:`GGUFFileError` (a :class:`~minions.core.errors.BackendError`, exit
status 1 on the command line) naming the file and what is wrong::

    LoRA adapter /x/adapter.gguf: truncated: tensor 'blk.0.ffn_down.weight.lora_a' ends at
    byte 114784, the file has 100000 bytes (412 of 420 tensors lie past the end)

The llama.cpp backend calls :func:`check_llama_files` before it loads (and after loading refuses
a NULL adapter, whatever llama.cpp found wrong), so ``minions generate``, ``run``, ``serve`` and
``experiment`` all check; :func:`~.backends.lora.read_lora_gguf` (the transformers backend, the
trainers) calls :func:`check_file`. Parsed headers are cached per file identity (path, size,
modification time, inode).
"""

from __future__ import annotations

import math
import mmap
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ..core.errors import BackendError
from .gguf_meta import Header, HeaderEnd, Value

MAX_DIMS = 4
"""GGML_MAX_DIMS: llama.cpp refuses a tensor of more dimensions."""
MAX_NAME = 63
"""The longest tensor name llama.cpp accepts (GGML_MAX_NAME is 64 bytes with the NUL)."""
DEFAULT_ALIGNMENT = 32
_KEEP = ("general.architecture", "general.type", "general.alignment", "adapter.type")
_FIXED = 4 + 4 + 8 + 8  # magic, version, tensor count, key/value count
_MIN_KV = 8 + 4 + 1  # an empty key, its type, a one-byte value
_MIN_TENSOR = 8 + 4 + 4 + 8  # an empty name, no dimensions, its type, its offset

GGML_TYPES: dict[int, tuple[str, int, int]] = {
    0: ("F32", 1, 4),
    1: ("F16", 1, 2),
    2: ("Q4_0", 32, 18),
    3: ("Q4_1", 32, 20),
    6: ("Q5_0", 32, 22),
    7: ("Q5_1", 32, 24),
    8: ("Q8_0", 32, 34),
    9: ("Q8_1", 32, 40),
    10: ("Q2_K", 256, 84),
    11: ("Q3_K", 256, 110),
    12: ("Q4_K", 256, 144),
    13: ("Q5_K", 256, 176),
    14: ("Q6_K", 256, 210),
    15: ("Q8_K", 256, 292),
    16: ("IQ2_XXS", 256, 66),
    17: ("IQ2_XS", 256, 74),
    18: ("IQ3_XXS", 256, 98),
    19: ("IQ1_S", 256, 50),
    20: ("IQ4_NL", 32, 18),
    21: ("IQ3_S", 256, 110),
    22: ("IQ2_S", 256, 82),
    23: ("IQ4_XS", 256, 136),
    24: ("I8", 1, 1),
    25: ("I16", 1, 2),
    26: ("I32", 1, 4),
    27: ("I64", 1, 8),
    28: ("F64", 1, 8),
    29: ("IQ1_M", 256, 56),
    30: ("BF16", 1, 2),
    34: ("TQ1_0", 256, 54),
    35: ("TQ2_0", 256, 66),
    39: ("MXFP4", 32, 17),
}
"""ggml type id → (name, elements per block, bytes per block), as ``gguf.GGML_QUANT_SIZES``
(a test keeps them equal). A tensor of a type not listed here is checked by its offset only."""


class GGUFFileError(BackendError):
    """A GGUF file llama.cpp must not open: ``path`` and ``reason`` (what is wrong)."""

    def __init__(self, path: str | Path, reason: str, *, role: str = "GGUF file") -> None:
        self.path = str(path)
        self.reason = reason
        self.role = role
        super().__init__(f"{role} {path}: {reason}")


@dataclass(frozen=True)
class TensorInfo:
    """One entry of the tensor table."""

    name: str
    ggml_type: int
    shape: tuple[int, ...]
    """ggml's order: ``shape[0]`` is the row length (the input dimension of a weight)."""
    start: int
    """Absolute byte offset of the data in the file."""
    n_bytes: int | None
    """Size of the data; None for a ggml type :data:`GGML_TYPES` does not know."""

    @property
    def end(self) -> int:
        return self.start + (self.n_bytes or 0)


@dataclass(frozen=True)
class GGUFInfo:
    """What the header of a GGUF file says (no tensor data read)."""

    path: str
    size: int
    version: int
    metadata: dict[str, Value]
    """The scalar and string keys the checks read (``general.architecture``, ...)."""
    tensors: tuple[TensorInfo, ...]
    data_start: int

    @property
    def architecture(self) -> str | None:
        value = self.metadata.get("general.architecture")
        return value if isinstance(value, str) else None

    @property
    def file_type(self) -> str | None:
        """``general.type``: ``model``, ``adapter``, or None when absent."""
        value = self.metadata.get("general.type")
        return value if isinstance(value, str) else None


class _Bad(Exception):
    """A reason the file is unusable (the caller adds the file and its role)."""


def read_gguf(path: str | Path, *, role: str = "GGUF file") -> GGUFInfo:
    """The header of a GGUF file, or :class:`GGUFFileError` when it cannot be read (not a GGUF
    file, an unsupported version, a header cut short or corrupt). Cached per file identity."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise GGUFFileError(path, f"cannot read it: {exc.strerror or exc}", role=role) from None
    result = _read_cached(str(path), st.st_size, st.st_mtime_ns, st.st_ino)
    if isinstance(result, str):
        raise GGUFFileError(path, result, role=role)
    return result


@lru_cache(maxsize=16)
def _read_cached(path: str, size: int, mtime_ns: int, inode: int) -> GGUFInfo | str:
    """The parsed header, or the reason it is unusable (cached too: a bad file stays bad)."""
    if not Path(path).is_file():
        return "not a file"
    if size == 0:
        return "empty file (0 bytes), not a GGUF file"
    try:
        with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return _parse(path, data)
    except _Bad as bad:
        return str(bad)
    except (OSError, ValueError) as exc:  # ValueError: mmap of a file emptied meanwhile
        return f"cannot read it: {exc}"


def _parse(path: str, data: mmap.mmap) -> GGUFInfo:
    size = len(data)
    if data[:4] != b"GGUF":
        raise _Bad(f"not a GGUF file (it starts with {bytes(data[:4])!r}, not b'GGUF')")
    if size < _FIXED:
        raise _Bad(f"truncated: {size} bytes, shorter than a GGUF header ({_FIXED} bytes)")
    header = Header(data)
    header.pos = 4
    version = int(header.unpack("<I"))
    if version not in (2, 3):
        if int.from_bytes(data[4:8], "big") in (2, 3):
            raise _Bad("a big-endian GGUF file; llama.cpp reads little-endian ones")
        raise _Bad(f"GGUF version {version}; llama.cpp reads versions 2 and 3")
    n_tensors = int(header.unpack("<Q"))
    n_kv = int(header.unpack("<Q"))
    rest = size - header.pos
    if n_kv * _MIN_KV > rest or n_tensors * _MIN_TENSOR > rest:
        raise _Bad(
            f"truncated or corrupt: the header declares {n_kv} metadata keys and {n_tensors} "
            f"tensors, more than the file's {size} bytes can hold"
        )
    metadata: dict[str, Value] = {}
    for i in range(n_kv):
        key = ""
        try:
            key = header.string().decode("utf-8", "replace")
            vtype = int(header.unpack("<I"))
            value = header.value(vtype, keep=key in _KEEP)
        except HeaderEnd:
            where = f"key {i + 1} of {n_kv}" + (f", {key!r}" if key else "")
            raise _Bad(
                f"truncated: the metadata ({where}) runs past the end of the file ({size} bytes)"
            ) from None
        except ValueError as exc:
            raise _Bad(f"corrupt metadata: key {key!r}: {exc}") from None
        if value is not None:
            metadata[key] = value
    raw: list[tuple[str, tuple[int, ...], int, int]] = []
    for i in range(n_tensors):
        name = ""
        try:
            name_bytes = header.string()
            name = name_bytes.decode("utf-8", "replace")
            if len(name_bytes) > MAX_NAME:
                raise _Bad(
                    f"corrupt tensor table: tensor {i + 1} has a {len(name_bytes)}-byte name"
                )
            n_dims = int(header.unpack("<I"))
            if n_dims > MAX_DIMS:
                raise _Bad(f"corrupt tensor table: tensor {name!r} has {n_dims} dimensions")
            shape = tuple(int(header.unpack("<Q")) for _ in range(n_dims))
            ggml_type = int(header.unpack("<I"))
            offset = int(header.unpack("<Q"))
        except HeaderEnd:
            where = f"tensor {i + 1} of {n_tensors}" + (f", {name!r}" if name else "")
            raise _Bad(
                f"truncated: the tensor table ({where}) runs past the end of the file "
                f"({size} bytes)"
            ) from None
        if any(d >= 2**63 for d in shape):
            raise _Bad(f"corrupt tensor table: tensor {name!r} has shape {list(shape)}")
        raw.append((name, shape, ggml_type, offset))
    alignment = metadata.get("general.alignment", DEFAULT_ALIGNMENT)
    if not isinstance(alignment, int) or alignment <= 0 or alignment & (alignment - 1):
        raise _Bad(f"corrupt metadata: general.alignment is {alignment!r}, not a power of two")
    data_start = -(-header.pos // alignment) * alignment
    tensors = []
    for name, shape, ggml_type, offset in raw:
        tensors.append(
            TensorInfo(
                name, ggml_type, shape, data_start + offset, _n_bytes(name, shape, ggml_type)
            )
        )
    return GGUFInfo(path, size, version, metadata, tuple(tensors), data_start)


def _n_bytes(name: str, shape: tuple[int, ...], ggml_type: int) -> int | None:
    known = GGML_TYPES.get(ggml_type)
    if known is None:
        return None
    type_name, block, block_bytes = known
    if shape and shape[0] % block:
        raise _Bad(
            f"corrupt tensor table: tensor {name!r} of type {type_name} has rows of {shape[0]} "
            f"values, not a multiple of its block of {block}"
        )
    return math.prod(shape) // block * block_bytes


def check_file(path: str | Path, *, role: str = "GGUF file") -> GGUFInfo:
    """A GGUF file whose header reads, with at least one tensor and every tensor's data inside
    the file (what any reader of it needs); :class:`GGUFFileError` if not."""
    info = read_gguf(path, role=role)
    _check_data(info, role)
    return info


def _check_data(info: GGUFInfo, role: str) -> None:
    if not info.tensors:
        raise GGUFFileError(info.path, "no tensors", role=role)
    past = [t for t in info.tensors if t.end > info.size]  # end = start for an unknown type
    if past:
        first = min(past, key=lambda t: t.start)
        more = f" ({len(past)} of {len(info.tensors)} tensors lie past the end)"
        if first.start > info.size:
            what = f"tensor {first.name!r} starts at byte {first.start}"
        else:
            what = f"tensor {first.name!r} ends at byte {first.end}"
        raise GGUFFileError(
            info.path,
            f"truncated: {what}, the file has {info.size} bytes{more if len(past) > 1 else ''}",
            role=role,
        )


def check_model(path: str | Path) -> GGUFInfo:
    """A GGUF model (a base or a merged model) llama.cpp can open; :class:`GGUFFileError` if
    not."""
    role = "GGUF model"
    info = check_file(path, role=role)
    if info.file_type == "adapter":
        raise GGUFFileError(
            path,
            "a LoRA adapter (general.type = 'adapter'), not a model: give its trained "
            "directory (minions.json inside) as the model, or load it over its base",
            role=role,
        )
    return info


def check_adapter(path: str | Path, base: GGUFInfo) -> GGUFInfo:
    """A LoRA adapter GGUF llama.cpp can apply over the model ``base`` (from
    :func:`check_model`); :class:`GGUFFileError` if not."""
    role = "LoRA adapter"
    info = check_file(path, role=role)

    def bad(reason: str) -> GGUFFileError:
        return GGUFFileError(path, reason, role=role)

    kind = info.file_type
    if kind is not None and kind != "adapter":
        raise bad(f"general.type is {kind!r}, not 'adapter': a model, not a LoRA adapter")
    adapter_type = info.metadata.get("adapter.type")
    if adapter_type is not None and adapter_type != "lora":
        raise bad(f"adapter.type is {adapter_type!r}; llama.cpp applies 'lora' adapters")
    arch, base_arch = info.architecture, base.architecture
    if arch != base_arch:
        mine = f"for {arch!r} models" if arch else "without a general.architecture"
        raise bad(
            f"an adapter {mine}, but the base model {base.path} is {base_arch or 'unknown'!r}"
        )
    _check_pairs(info, base, bad)
    return info


def _check_pairs(info: GGUFInfo, base: GGUFInfo, bad: Callable[[str], GGUFFileError]) -> None:
    """Each ``X.lora_a`` has its ``X.lora_b``, ``X`` is a base tensor, and the shapes fit it
    (llama.cpp's own checks, whose failure would otherwise leave a NULL adapter behind)."""
    pairs: dict[str, dict[str, TensorInfo]] = {}
    for t in info.tensors:
        stem, dot, part = t.name.rpartition(".")
        if dot and part in ("lora_a", "lora_b"):
            pairs.setdefault(stem, {})[part] = t
        elif not t.name.endswith("_norm.weight"):  # llama.cpp skips norm vectors
            raise bad(f"tensor {t.name!r} is not a LoRA tensor (.lora_a or .lora_b)")
    weights = {t.name: t for t in base.tensors}
    for stem, pair in pairs.items():
        if len(pair) < 2:
            missing = "lora_b" if "lora_a" in pair else "lora_a"
            raise bad(f"tensor {stem}.{missing} is missing (LoRA tensors come in pairs)")
        weight = weights.get(stem)
        if weight is None:
            raise bad(f"the base model {base.path} has no tensor {stem!r}")
        a, b, w = (_ne(t.shape) for t in (pair["lora_a"], pair["lora_b"], weight))
        if "token_embd" in stem:
            fits = w[0] == b[1] and w[1] == a[1]
        else:
            fits = w[0] == a[0] and w[1] == b[1] and a[1] == b[0]
        if not fits:
            raise bad(
                f"tensor {stem!r}: lora_a {list(pair['lora_a'].shape)} and lora_b "
                f"{list(pair['lora_b'].shape)} do not fit the base model's "
                f"{list(weight.shape)} (an adapter for another base model?)"
            )


def _ne(shape: tuple[int, ...]) -> tuple[int, int]:
    """ggml's first two dimensions (a missing one is 1)."""
    padded = (*shape, 1, 1)
    return padded[0], padded[1]


def check_llama_files(model: str | Path, lora: str | Path | None = None) -> None:
    """Check the files llama.cpp is about to load: the model, and the LoRA adapter over it."""
    base = check_model(model)
    if lora is not None:
        check_adapter(lora, base)
