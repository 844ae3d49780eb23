"""A trained LoRA adapter merged into its base GGUF: one file that llama.cpp runs without
``lora_path``.

llama.cpp applies a LoRA adapter at run time as extra matrix products in every adapted layer:
on this project's 2-core CPU the shipped adapter makes a decoded token 15–50% slower than the
same weights merged (``python scripts/bench_threads.py``: 14.4 against 9.6 ms at two threads
in one run, 9.9 against 8.4 ms in another). :func:`export_merged_gguf` writes the
merge (``minions train export --format gguf`` calls it), and :func:`cached_merge` keeps one per
adapter in the cache, which the llama backend loads for the shipped models
(:func:`minions.generation.backends.llama_weights`).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..core.errors import ConfigError, MissingDependency
from . import gguf_meta
from .backends.lora import AdapterInfo

QUANTS = ("q8_0", "f16", "q4_1")
"""Types ``--format gguf`` writes the adapted weights in (``gguf.quants`` quantises as llama.cpp's
reference code does); ``q8_0`` is the default. The base's own Q4_1 cannot hold the shipped
adapter: its weights already sit on the Q4_1 grid and a LoRA update is ~1/70 of a Q4_1 step, so
~94% of it rounds away (:data:`MIN_KEPT` refuses that)."""
MIN_KEPT = 0.5
"""The least share of a weight's LoRA update that must survive quantisation (its projection on
the update, ``<Q(W + D) - W, D> / <D, D>``; Q8_0 and F16 keep ~1.0, Q4_1 over a Q4_1 base ~0.06)."""


def export_merged_gguf(directory: Path, out: Path, *, quant: str = "q8_0") -> Path:
    """Base GGUF + LoRA adapter merged into one GGUF file at ``out``.

    The base's metadata and tensors are copied (non-adapted tensors byte for byte); each adapted
    weight is dequantised, gets ``alpha / r * B @ A`` (the adapter is already in llama.cpp's
    layout, Q/K rows permuted, and ``W`` is ``(out, in)`` in numpy, GGUF's shape reversed), and is
    quantised to ``quant``; a type that would lose most of the update is refused
    (:data:`MIN_KEPT`). ``general.file_type`` names the type written,
    ``general.name`` the merge, and ``minions.*`` keys (:mod:`minions.generation.gguf_meta`) the
    prompt format and decoding defaults, so ``--model OUT.gguf`` prompts it as ``DIR`` would."""
    from .models import resolve_model

    try:
        import gguf
    except ImportError as exc:
        raise MissingDependency("gguf", "llama") from exc
    qtype = _quant_type(gguf, quant)
    info = AdapterInfo.load(directory)
    ref = resolve_model(str(directory))
    if ref.adapter is None:
        raise ConfigError(f"{directory} holds no LoRA adapter to merge (kind {info.kind!r})")
    if ref.kind != "gguf":
        raise ConfigError(
            f"{directory}: its base {info.base!r} is not a GGUF model; export it with --format hf"
        )
    from .gguf_check import check_llama_files

    lora = str(ref.lora_gguf)
    check_llama_files(ref.path, lora)  # a broken base or adapter: an error naming the file
    base = gguf.GGUFReader(ref.path)
    if base.byte_order != "I":
        raise ConfigError(f"{ref.path}: a big-endian GGUF cannot be merged")
    arch = _field(base, "general.architecture")
    deltas, alpha = _lora_pairs(gguf, lora)

    overrides: dict[str, Any] = {
        "general.name": f"{_field(base, 'general.name') or info.base} + {directory.name} (merged)",
        "general.file_type": int(gguf.LlamaFileType[f"MOSTLY_{qtype.name}"]),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".part")
    writer = gguf.GGUFWriter(str(partial), str(arch))
    try:
        for key, field in base.fields.items():
            if key.startswith("GGUF.") or key == "general.architecture":
                continue
            if key == "general.alignment":
                writer.add_custom_alignment(int(field.contents()))
                continue
            vtype = field.types[0]
            sub = field.types[-1] if vtype == gguf.GGUFValueType.ARRAY else None
            if len(field.types) > 2:
                raise ConfigError(f"{ref.path}: nested array {key!r} is not supported")
            value = overrides.pop(key, field.contents())
            writer.add_key_value(key, value, vtype, sub_type=sub)
        if "general.name" in overrides:  # the base had none
            writer.add_string("general.name", overrides["general.name"])
        if "general.file_type" in overrides:
            writer.add_uint32("general.file_type", int(overrides["general.file_type"]))
        writer.add_string(gguf_meta.PROMPT_FORMAT, ref.prompt_format or "chat")
        writer.add_string(gguf_meta.BASE, info.base)
        for name, value in ref.sampling:
            writer.add_float64(gguf_meta.SAMPLING + name, value)
        for tensor in base.tensors:
            pair = deltas.pop(tensor.name, None)
            if pair is None:
                writer.add_tensor(tensor.name, tensor.data, raw_dtype=tensor.tensor_type)
                continue
            writer.add_tensor(
                tensor.name, _merged(gguf, tensor, *pair, alpha, qtype), raw_dtype=qtype
            )
        if deltas:
            raise ConfigError(
                f"the adapter adapts weights the base lacks: {', '.join(sorted(deltas)[:3])}"
            )
        writer.write_header_to_file()
        writer.write_kv_data_to_file()
        writer.write_tensors_to_file()
    except BaseException:
        writer.close()
        partial.unlink(missing_ok=True)
        raise
    writer.close()
    partial.replace(out)
    return out


def _quant_type(gguf: Any, quant: str) -> Any:
    if quant.lower() not in QUANTS:
        raise ConfigError(
            f"unknown quantisation type {quant!r}; choose one of: {', '.join(QUANTS)}"
        )
    return gguf.GGMLQuantizationType[quant.upper()]


def _field(reader: Any, key: str) -> Any:
    field = reader.fields.get(key)
    return field.contents() if field is not None else None


def _lora_pairs(gguf: Any, path: str) -> tuple[dict[str, tuple[Any, Any]], float]:
    """``{base tensor name: (lora_a, lora_b)}`` of a llama.cpp LoRA GGUF, and its alpha."""
    reader = gguf.GGUFReader(path)
    if _field(reader, "general.type") != "adapter" or _field(reader, "adapter.type") != "lora":
        raise ConfigError(f"{path} is not a LoRA adapter GGUF")
    halves: dict[str, dict[str, Any]] = {}
    for tensor in reader.tensors:
        name, _, half = tensor.name.rpartition(".")
        if half not in ("lora_a", "lora_b"):
            raise ConfigError(f"{path}: unexpected tensor {tensor.name!r}")
        halves.setdefault(name, {})[half] = tensor
    pairs = {}
    for name, ab in halves.items():
        if set(ab) != {"lora_a", "lora_b"}:
            raise ConfigError(f"{path}: {name} has only {', '.join(ab)}")
        pairs[name] = (ab["lora_a"], ab["lora_b"])
    return pairs, float(_field(reader, "adapter.lora.alpha"))


def _merged(gguf: Any, weight: Any, lora_a: Any, lora_b: Any, alpha: float, qtype: Any) -> Any:
    """``W + alpha / r * B @ A`` quantised to ``qtype`` (numpy shapes ``W (out, in)``,
    ``A (r, in)``, ``B (out, r)``); :class:`ConfigError` when it keeps too little of the update."""
    w = gguf.quants.dequantize(weight.data, weight.tensor_type)
    a = gguf.quants.dequantize(lora_a.data, lora_a.tensor_type).astype(np.float32)
    b = gguf.quants.dequantize(lora_b.data, lora_b.tensor_type).astype(np.float32)
    if (
        a.ndim != 2
        or b.ndim != 2
        or w.shape != (b.shape[0], a.shape[1])
        or b.shape[1] != a.shape[0]
    ):
        raise ConfigError(
            f"{weight.name}: LoRA shapes A {a.shape}, B {b.shape} do not fit the weight {w.shape}"
        )
    delta = np.float32(alpha / a.shape[0]) * (b @ a)
    data = gguf.quants.quantize(w + delta, qtype)
    norm = float((delta * delta).sum())
    if norm > 0:
        kept = float(((gguf.quants.dequantize(data, qtype) - w) * delta).sum()) / norm
        if kept < MIN_KEPT:
            raise ConfigError(
                f"{qtype.name} keeps only {kept:.0%} of the LoRA update of {weight.name} (the "
                f"update is finer than a {qtype.name} step and rounds back to the base's "
                f"weights); use {QUANTS[0]} or f16"
            )
    return data


MERGED_QUANT = "q8_0"
"""The type :func:`cached_merge` writes: it keeps the whole update (see :data:`MIN_KEPT`)."""


def cached_merge(directory: str | Path, *, quant: str = MERGED_QUANT, quiet: bool = False) -> Path:
    """The merge of the trained adapter directory ``directory`` into its base, written once into
    ``cache_dir()/merged/`` and reused while the adapter, its ``minions.json`` and the base (its
    file name and size) stay the same (the file name carries a hash of them and of the
    directory's path); an older merge of the same directory is removed. The first call takes
    a few seconds (5 s for the shipped adapter) and says so on stderr unless ``quiet``."""
    from .backends.lora import META_FILE, adapter_gguf
    from .models import cache_dir, resolve_model

    directory = Path(directory)
    ref = resolve_model(str(directory))
    if ref.adapter is None:
        raise ConfigError(f"{directory} holds no LoRA adapter to merge")
    base = Path(ref.path).resolve()
    digest = hashlib.sha256()
    digest.update(adapter_gguf(directory).read_bytes())
    digest.update((directory / META_FILE).read_bytes())
    digest.update(f"{base.name}:{base.stat().st_size}:{quant}".encode())
    # the directory's own path in the name: two adapters of one directory name never clean up
    # each other's merge
    where = hashlib.sha256(str(directory.resolve()).encode()).hexdigest()[:8]
    stem = f"{directory.name}-{where}"
    root = cache_dir() / "merged"
    target = root / f"{stem}-{digest.hexdigest()[:16]}.{quant}.gguf"
    done = target.with_name(target.name + ".ok")
    if target.is_file() and done.is_file() and done.read_text() == str(target.stat().st_size):
        return target
    root.mkdir(parents=True, exist_ok=True)
    if not quiet:
        print(
            f"merging {directory.name} into its base once ({target}, a few seconds)",
            file=sys.stderr,
        )
    partial = target.with_name(f"{target.name}.{os.getpid()}.gguf")
    try:
        export_merged_gguf(directory, partial, quant=quant)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)
    done.write_text(str(target.stat().st_size))
    import glob

    for old in root.glob(f"{glob.escape(stem)}-*"):
        # this directory's older merges, and partial files a killed merge of it left
        if old.name.startswith(target.name) or old.name == target.name + ".ok":
            continue
        old.unlink(missing_ok=True)
    return target
