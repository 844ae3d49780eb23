"""Export a trained model directory for serving.

* ``lora-gguf`` — the adapter as llama.cpp's LoRA GGUF (written with the ``gguf`` library;
  for a llama base its Q/K rows permuted into llama.cpp's order), loaded over the shipped
  quantised base with ``Llama(lora_path=...)``;
* ``gguf`` — base and adapter merged into one GGUF file, quantised with llama.cpp's formats
  (:func:`export_merged_gguf`): ``--model OUT.gguf`` serves it without the adapter;
* ``hf`` — the base with the adapter merged, as a transformers directory (with ``minions.json``,
  so the backends keep the prompt format it was trained on).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from minions.core.errors import ConfigError
from minions.generation.backends.lora import META_FILE, AdapterInfo, adapter_gguf
from minions.generation.goals import LIBRARY_FILE
from minions.generation.merge import MIN_KEPT as MIN_KEPT
from minions.generation.merge import QUANTS as QUANTS
from minions.generation.merge import export_merged_gguf as export_merged_gguf

FORMATS = ("lora-gguf", "gguf", "hf")


def export(
    directory: str | Path, out: str | Path, *, format: str = "lora-gguf", quant: str | None = None
) -> Path:
    """Write ``directory`` (a trained model directory) as ``format`` at ``out``; ``quant`` is the
    adapted weights' type for ``gguf`` (one of :data:`QUANTS`, default ``q8_0``)."""
    directory, out = Path(directory), Path(out)
    if format not in FORMATS:
        raise ConfigError(f"unknown export format {format!r}; choose one of: {', '.join(FORMATS)}")
    if quant is not None and format != "gguf":
        raise ConfigError(f"a quantisation type applies to --format gguf only, not {format!r}")
    if not (directory / META_FILE).is_file():
        raise ConfigError(f"{directory} is not a trained model directory (no {META_FILE})")
    if (directory / LIBRARY_FILE).is_file():
        raise ConfigError(
            f"{directory} is a goals-first model: its trees are in {LIBRARY_FILE}, which no "
            "exported file carries; use (or copy) the directory itself as --model"
        )
    if format in ("lora-gguf", "gguf") and out.suffix.lower() != ".gguf":
        raise ConfigError(f"a GGUF file name ends in .gguf, got {str(out)!r}")
    if format == "gguf":
        return export_merged_gguf(directory, out, quant=quant or "q8_0")
    if format == "lora-gguf":
        src = adapter_gguf(directory)
        out.parent.mkdir(parents=True, exist_ok=True)
        if src.resolve() != out.resolve():
            shutil.copyfile(src, out)
        return out
    return export_merged(directory, out)


def export_merged(directory: Path, out: Path) -> Path:
    """Base + adapter merged into a transformers directory at ``out``."""
    from minions.generation.backends.hf import load_pretrained
    from minions.generation.models import resolve_model

    ref = resolve_model(str(directory))
    tok, lm = load_pretrained(ref)  # the adapter merged in
    out.mkdir(parents=True, exist_ok=True)
    lm.save_pretrained(str(out))
    tok.save_pretrained(str(out))
    info = AdapterInfo.load(directory)
    AdapterInfo(
        base=info.base,
        prompt_format=info.prompt_format,
        kind="merged",
        version=info.version,
        extra=info.extra,
    ).save(out)
    return out
