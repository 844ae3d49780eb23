"""``minions train export --format gguf``: the shipped adapter merged into one quantised GGUF.

The merged file is checked three ways: its tensors are the merge (numpy, against the adapter read
back independently), llama.cpp loads it by path with the trained prompt format and decoding
defaults, and its logits are the adapter-over-base path's up to quantisation noise.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from minions.core.errors import ConfigError
from minions.generation.models import SHIPPED_ADAPTER

gguf = pytest.importorskip("gguf")
pytest.importorskip("llama_cpp")


@pytest.fixture(scope="module")
def merged(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped adapter merged at the default type (Q8_0), through the CLI."""
    from minions.cli import main

    # the product ships it: a missing adapter is a broken install, not a reason to skip
    assert (SHIPPED_ADAPTER / "adapter.gguf").is_file(), f"{SHIPPED_ADAPTER} is not installed"
    out = tmp_path_factory.mktemp("merged") / "foraging.gguf"
    assert main(["train", "export", str(SHIPPED_ADAPTER), "-o", str(out), "--format", "gguf"]) == 0
    return out


def _field(reader: Any, key: str) -> Any:
    return reader.fields[key].contents()


def test_merged_gguf_is_the_base_plus_the_adapter(merged: Path) -> None:
    import minions.generation.backends.lora as lora
    from minions.generation.models import smollm2_path

    base, out = gguf.GGUFReader(str(smollm2_path())), gguf.GGUFReader(str(merged))
    changed = {"general.name", "general.file_type"}
    for key, field in base.fields.items():  # every key copied, the two that must change changed
        if not key.startswith("GGUF.") and key not in changed:
            assert out.fields[key].contents() == field.contents(), key
    assert _field(out, "general.file_type") == gguf.LlamaFileType.MOSTLY_Q8_0
    assert "merged" in _field(out, "general.name")
    assert _field(out, "minions.prompt_format") == "compact"
    assert _field(out, "minions.sampling.repetition_penalty") == 1.0

    # the adapter read back in transformers' order and permuted again, independently of the export
    state, alpha = lora.read_lora_gguf(SHIPPED_ADAPTER / "adapter.gguf", n_head=9, n_head_kv=3)
    prefix = "base_model.model.model.layers.3.self_attn.k_proj"
    a, b = state[f"{prefix}.lora_A.weight"], state[f"{prefix}.lora_B.weight"]
    expected_delta = lora._permute(b, 3) @ a * (alpha / a.shape[0])
    tensors = {t.name: t for t in out.tensors}
    assert list(tensors) == [t.name for t in base.tensors]
    modules = ("attn_q", "attn_k", "attn_v", "attn_output", "ffn_gate", "ffn_up", "ffn_down")
    adapted = 0
    for t in base.tensors:
        new = tensors[t.name]
        if t.name.endswith(tuple(f".{m}.weight" for m in modules)):
            assert new.tensor_type == gguf.GGMLQuantizationType.Q8_0, t.name
            adapted += 1
        else:  # embeddings, norms: byte for byte
            assert new.tensor_type == t.tensor_type and np.array_equal(new.data, t.data), t.name
    assert adapted == 30 * 7
    k = "blk.3.attn_k.weight"
    w_base = gguf.quants.dequantize(
        next(t for t in base.tensors if t.name == k).data, gguf.GGMLQuantizationType.Q4_1
    )
    w_merged = gguf.quants.dequantize(tensors[k].data, gguf.GGMLQuantizationType.Q8_0)
    step = np.abs(w_base + expected_delta).max(axis=1, keepdims=True) / 127  # Q8_0's step, per row
    assert np.all(np.abs(w_merged - (w_base + expected_delta)) <= step)  # half a step per block
    kept = ((w_merged - w_base) * expected_delta).sum() / (expected_delta**2).sum()
    assert 0.9 < kept < 1.1  # the update survives Q8_0


def test_merged_gguf_serves_like_the_adapter(merged: Path) -> None:
    """Logits on a compact prompt: the merged file against the adapter over the Q4_1 base.

    Tolerance: the adapter moves the base's logits by ~22 (max over the vocabulary); the two
    paths differ by ~1.4, the noise of llama.cpp's Q4_1 x Q8_1 dot products on one side and of
    Q8_0 weights on the other (against transformers' float merge the merged file is 1.0 off, the
    adapter path 0.9). So: the same top token, and at most 10% of the adapter's effect."""
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator
    from minions.generation.models import resolve_model

    ref = resolve_model(str(merged))
    assert ref.kind == "gguf" and ref.adapter is None and ref.prompt_format == "compact"
    assert dict(ref.sampling) == {"repetition_penalty": 1.0} and ref.base_name == "smollm2-135m"
    started = time.perf_counter()
    one = load_backend("llama", str(merged), persist_prefix=False)
    assert time.perf_counter() - started < 10
    gen = TreeGenerator(one)
    assert gen.prompt_format == "compact" and gen.params.repetition_penalty == 1.0
    adapter = load_backend("llama", str(SHIPPED_ADAPTER), persist_prefix=False, merge=False)
    assert adapter.lora_path  # type: ignore[attr-defined]
    base = load_backend("llama", "smollm2-135m", persist_prefix=False)
    ids = adapter.tokenize(TreeGenerator(adapter).prompt("Take the scrap to the waste."))

    def logits(backend: Any) -> Any:
        backend.llm.reset()
        backend.llm.eval(ids)
        return np.array(backend._logits()).copy()

    ours, theirs, untrained = logits(one), logits(adapter), logits(base)
    effect = np.abs(theirs - untrained).max()
    assert effect > 10
    assert ours.argmax() == theirs.argmax()
    assert np.abs(ours - theirs).max() < 0.1 * effect

    g = gen.generate("Bring the good parts you find to the storage area.", shots=0)
    assert g.valid, g.reason


@pytest.mark.parametrize(
    ("out", "kw", "message"),
    [
        ("x.bin", {"format": "gguf"}, r"ends in \.gguf"),
        ("x.gguf", {"format": "gguf", "quant": "q3_k"}, r"unknown quantisation type 'q3_k'.*q8_0"),
        ("x.gguf", {"format": "lora-gguf", "quant": "q8_0"}, "applies to --format gguf only"),
        ("x.gguf", {"format": "gguf2"}, "unknown export format 'gguf2'.*lora-gguf, gguf, hf"),
    ],
)
def test_bad_export_is_a_clear_error(
    tmp_path: Path, out: str, kw: dict[str, Any], message: str
) -> None:
    from trainers.export import export

    with pytest.raises(ConfigError, match=message):
        export(SHIPPED_ADAPTER, tmp_path / out, **kw)
    assert not list(tmp_path.iterdir())


def test_not_a_trained_dir_is_a_clear_error(tmp_path: Path) -> None:
    from trainers.export import export

    with pytest.raises(ConfigError, match="not a trained model directory"):
        export(tmp_path, tmp_path / "a.gguf", format="gguf")


def test_q4_1_that_would_lose_the_update_is_refused(tmp_path: Path) -> None:
    """The base is Q4_1 already: the update (~1/70 of a Q4_1 step) would round back to it."""
    from trainers.export import export

    with pytest.raises(ConfigError, match=r"Q4_1 keeps only \d+% of the LoRA update"):
        export(SHIPPED_ADAPTER, tmp_path / "x.gguf", format="gguf", quant="q4_1")
    assert not list(tmp_path.iterdir())


def test_cli_quant_choices_are_the_exporters() -> None:
    import argparse

    from minions.commands import train
    from trainers.export import FORMATS, QUANTS

    parser = argparse.ArgumentParser()
    train.register(parser.add_subparsers())
    tsub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    export = next(
        a for a in tsub.choices["train"]._actions if isinstance(a, argparse._SubParsersAction)
    ).choices["export"]
    choices = {a.dest: a.choices for a in export._actions}
    assert tuple(choices["quant"]) == QUANTS and tuple(choices["format"]) == FORMATS


def test_gguf_metadata_reader_skips_what_is_not_ours(tmp_path: Path) -> None:
    from minions.generation.gguf_meta import read_minions_metadata
    from minions.generation.models import smollm2_path

    assert read_minions_metadata(smollm2_path()) == {}
    assert read_minions_metadata(SHIPPED_ADAPTER / "adapter.gguf") == {}
    (tmp_path / "junk.gguf").write_bytes(b"GGUF\x03\x00\x00\x00" + b"\xff" * 20)
    assert read_minions_metadata(tmp_path / "junk.gguf") == {}
