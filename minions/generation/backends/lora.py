"""LoRA adapters in GGUF: what llama.cpp loads over a quantised base (``Llama(lora_path=...)``).

A trained model directory (``minions train sft -o DIR``) holds a peft adapter and ``minions.json``
(base model, prompt format, library version); its GGUF form is written here with the ``gguf``
library: ``general.type = "adapter"``, ``adapter.type = "lora"``, ``adapter.lora.alpha``, and per
adapted weight ``blk.{i}.{attn_q,attn_k,attn_v,attn_output,ffn_gate,ffn_up,ffn_down}.weight.lora_a``
(peft's ``lora_A``, shape ``(r, in)``) and ``.lora_b`` (``lora_B``, ``(out, r)``).

llama.cpp's conversion of a llama-architecture model permutes the rows of the Q and K
projections (its rotary layout) and transformers' GGUF loader undoes that, so an adapter trained
in transformers has its Q/K ``lora_B`` permuted the same way on the way out (and back on the way
in); the test suite checks that llama.cpp and transformers then give the same logits. Gemma 3's
conversion keeps transformers' row order (``PERMUTED_ARCHS``): its adapters are written as they
are, under ``general.architecture = gemma3``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...core.errors import ConfigError, MissingDependency

META_FILE = "minions.json"
GGUF_FILE = "adapter.gguf"

_MODULES = {
    "q_proj": "attn_q",
    "k_proj": "attn_k",
    "v_proj": "attn_v",
    "o_proj": "attn_output",
    "gate_proj": "ffn_gate",
    "up_proj": "ffn_up",
    "down_proj": "ffn_down",
}
GGUF_ARCHS = {"llama": "llama", "gemma3": "gemma3", "gemma3_text": "gemma3"}
"""transformers' ``model_type`` → llama.cpp's architecture name, for the bases adapters fit."""
PERMUTED_ARCHS = frozenset({"llama"})
"""Architectures whose GGUF conversion permutes the Q/K rows."""


def gguf_arch(model_type: str) -> str:
    """llama.cpp's architecture for a transformers ``model_type``; others are a ConfigError."""
    try:
        return GGUF_ARCHS[model_type]
    except KeyError:
        raise ConfigError(
            f"LoRA adapters for llama.cpp are written for {', '.join(sorted(GGUF_ARCHS))} "
            f"models, not {model_type!r}"
        ) from None


_PEFT_KEY = re.compile(r"(?:.*\.)?layers\.(\d+)\.(?:self_attn|mlp)\.(\w+)\.lora_([AB])\.weight$")
_GGUF_KEY = re.compile(r"blk\.(\d+)\.(\w+)\.weight\.lora_([ab])$")


@dataclass(frozen=True)
class AdapterInfo:
    """``minions.json`` of a trained model directory."""

    base: str
    prompt_format: str = "compact"
    kind: str = "lora"
    version: str = ""
    extra: Mapping[str, Any] | None = None

    @classmethod
    def load(cls, directory: str | Path) -> AdapterInfo:
        path = Path(directory) / META_FILE
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError(f"cannot read {path}: {exc}") from None
        if not isinstance(data, dict) or not isinstance(data.get("base"), str):
            raise ConfigError(f"{path}: needs a 'base' model name")
        known = {"base", "prompt_format", "kind", "version"}
        return cls(
            base=data["base"],
            prompt_format=str(data.get("prompt_format", "compact")),
            kind=str(data.get("kind", "lora")),
            version=str(data.get("version", "")),
            extra={k: v for k, v in data.items() if k not in known},
        )

    def save(self, directory: str | Path) -> None:
        data = {
            "base": self.base,
            "prompt_format": self.prompt_format,
            "kind": self.kind,
            "version": self.version,
            **(self.extra or {}),
        }
        (Path(directory) / META_FILE).write_text(json.dumps(data, indent=2) + "\n")


def _import_gguf() -> Any:
    try:
        import gguf
    except ImportError as exc:
        raise MissingDependency("gguf", "hf") from exc
    return gguf


def _permute(rows: np.ndarray[Any, Any], n_head: int) -> np.ndarray[Any, Any]:
    """llama.cpp's Q/K row order from transformers' (per head: rotary halves interleaved)."""
    shape = rows.shape
    return (
        rows.reshape(n_head, 2, shape[0] // n_head // 2, *shape[1:]).swapaxes(1, 2).reshape(shape)
    )


def _unpermute(rows: np.ndarray[Any, Any], n_head: int) -> np.ndarray[Any, Any]:
    shape = rows.shape
    return (
        rows.reshape(n_head, shape[0] // n_head // 2, 2, *shape[1:]).swapaxes(1, 2).reshape(shape)
    )


def write_lora_gguf(
    state: Mapping[str, Any],
    out: str | Path,
    *,
    alpha: float,
    n_head: int,
    n_head_kv: int,
    arch: str = "llama",
    dtype: str = "f16",
    name: str = "minions adapter",
) -> Path:
    """Write a peft LoRA state dict (``...layers.N.self_attn.q_proj.lora_A.weight`` → array) as
    llama.cpp's LoRA GGUF for a base of architecture ``arch`` (llama.cpp's name). Returns the
    path."""
    gguf = _import_gguf()
    if arch not in GGUF_ARCHS.values():
        raise ConfigError(f"adapter architecture {arch!r}; supported: llama, gemma3")
    permuted = arch in PERMUTED_ARCHS
    np_dtype = {"f16": np.float16, "f32": np.float32}.get(dtype)
    if np_dtype is None:
        raise ConfigError(f"adapter dtype must be f16 or f32, got {dtype!r}")
    tensors: dict[str, np.ndarray[Any, Any]] = {}
    for key, value in state.items():
        match = _PEFT_KEY.match(key)
        if match is None:
            raise ConfigError(f"not a LoRA weight of a transformer decoder layer: {key!r}")
        layer, module, ab = match.groups()
        if module not in _MODULES:
            raise ConfigError(
                f"LoRA on {module!r} is not supported; modules: {', '.join(_MODULES)}"
            )
        array = np.asarray(
            value.detach().float().cpu().numpy() if hasattr(value, "detach") else value
        )
        array = array.astype(np.float32)
        if permuted and ab == "B" and module == "q_proj":
            array = _permute(array, n_head)
        elif permuted and ab == "B" and module == "k_proj":
            array = _permute(array, n_head_kv)
        tensors[f"blk.{layer}.{_MODULES[module]}.weight.lora_{ab.lower()}"] = array
    if not tensors:
        raise ConfigError("the adapter has no LoRA weights")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(out.name + ".part")
    writer = gguf.GGUFWriter(str(partial), arch)
    writer.add_string("general.type", "adapter")
    writer.add_string("general.name", name)
    writer.add_string("adapter.type", "lora")
    writer.add_float32("adapter.lora.alpha", float(alpha))
    for tname in sorted(tensors, key=_tensor_order):
        writer.add_tensor(tname, np.ascontiguousarray(tensors[tname].astype(np_dtype)))
    writer.write_header_to_file()
    writer.write_kv_data_to_file()
    writer.write_tensors_to_file()
    writer.close()
    partial.replace(out)
    return out


def _tensor_order(name: str) -> tuple[int, str]:
    match = _GGUF_KEY.match(name)
    return (int(match.group(1)), name) if match else (-1, name)


def read_lora_gguf(
    path: str | Path, *, n_head: int, n_head_kv: int
) -> tuple[dict[str, np.ndarray[Any, Any]], float]:
    """A LoRA GGUF back as peft-named float32 arrays (Q/K rows back in transformers' order)
    and its alpha."""
    from ..gguf_check import check_file

    gguf = _import_gguf()
    check_file(path, role="LoRA adapter")  # GGUFReader's errors on a cut file say nothing useful
    reader = gguf.GGUFReader(str(path))
    fields = reader.fields

    def text(key: str) -> str:
        f = fields.get(key)
        return bytes(f.parts[f.data[0]]).decode() if f is not None else ""

    if text("general.type") != "adapter" or text("adapter.type") != "lora":
        raise ConfigError(f"{path} is not a LoRA adapter GGUF")
    permuted = (text("general.architecture") or "llama") in PERMUTED_ARCHS
    alpha_field = fields["adapter.lora.alpha"]
    alpha = float(alpha_field.parts[alpha_field.data[0]][0])
    inverse = {v: k for k, v in _MODULES.items()}
    state: dict[str, np.ndarray[Any, Any]] = {}
    for tensor in reader.tensors:
        match = _GGUF_KEY.match(tensor.name)
        if match is None:
            raise ConfigError(f"{path}: unexpected tensor {tensor.name!r}")
        layer, module, ab = match.groups()
        proj = inverse[module]
        array = np.asarray(tensor.data, dtype=np.float32).reshape(
            [int(d) for d in reversed(tensor.shape)]
        )
        if permuted and ab == "b" and proj == "q_proj":
            array = _unpermute(array, n_head)
        elif permuted and ab == "b" and proj == "k_proj":
            array = _unpermute(array, n_head_kv)
        group = "self_attn" if proj in ("q_proj", "k_proj", "v_proj", "o_proj") else "mlp"
        key = f"base_model.model.model.layers.{layer}.{group}.{proj}.lora_{ab.upper()}.weight"
        state[key] = array
    return state, alpha


def adapter_gguf(directory: str | Path) -> Path:
    """The LoRA GGUF of a trained model directory, written from its peft adapter if missing."""
    directory = Path(directory)
    target = directory / GGUF_FILE
    peft_file = directory / "adapter_model.safetensors"
    if target.is_file() and (
        not peft_file.is_file() or target.stat().st_mtime >= peft_file.stat().st_mtime
    ):
        return target
    if not peft_file.is_file():
        raise ConfigError(f"{directory} has neither {GGUF_FILE} nor adapter_model.safetensors")
    return export_peft_dir(directory, target)


def export_peft_dir(directory: str | Path, out: str | Path, *, dtype: str = "f16") -> Path:
    """A peft adapter directory (``adapter_config.json`` + safetensors) → LoRA GGUF."""
    from safetensors.numpy import load_file

    directory = Path(directory)
    try:
        config = json.loads((directory / "adapter_config.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{directory}: cannot read adapter_config.json: {exc}") from None
    info = AdapterInfo.load(directory)
    heads = (info.extra or {}).get("heads")
    if not isinstance(heads, list) or len(heads) != 2:
        raise ConfigError(f"{directory}/{META_FILE}: needs 'heads': [n_head, n_head_kv]")
    state = load_file(str(directory / "adapter_model.safetensors"))
    alpha = float(config.get("lora_alpha", config.get("r", 8)))
    extra = info.extra or {}
    if "arch" in extra and not extra["arch"]:
        raise ConfigError(
            f"{directory}: its base is not a llama or gemma3 model, so llama.cpp has no adapter "
            "for it; serve it with the transformers backend (--backend hf)"
        )
    arch = str(extra.get("arch") or "llama")  # adapters written before the key: llama
    return write_lora_gguf(
        state,
        out,
        alpha=alpha,
        n_head=int(heads[0]),
        n_head_kv=int(heads[1]),
        arch=arch,
        dtype=dtype,
    )
