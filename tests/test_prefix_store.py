"""The prompt prefix on disk: checked files, atomic writes, backends that never trust a bad one."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from minions.generation.backends import DecodingParams, load_backend
from minions.generation.decoding.prefix_store import MAGIC, PrefixStore
from minions.generation.generate import TreeGenerator

KEY = {"kind": "test", "model": {"path": "/m.gguf", "size": 1, "mtime_ns": 2}, "tokens": 3}
SHORT = DecodingParams(max_tokens=24, repetition_penalty=1.3)
TASK = "Find good parts and pick them up."


def test_round_trip_and_atomic_write(tmp_path: Path) -> None:
    store = PrefixStore(tmp_path)
    assert store.load(KEY) is None
    assert store.save(KEY, b"kv cells")
    assert store.load(KEY) == b"kv cells"
    assert [p.name for p in tmp_path.iterdir()] == [store.path(KEY).name]  # no .part left


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "flip":
        data = data[:-3] + bytes([data[-3] ^ 0xFF]) + data[-2:]
    elif how == "truncate":
        data = data[:-2]
    elif how == "magic":
        data = b"X" + data[1:]
    elif how == "header":
        data = MAGIC + b"\xff\xff\x00\x00garbage"
    elif how == "empty":
        data = b""
    path.write_bytes(data)


@pytest.mark.parametrize("how", ["flip", "truncate", "magic", "header", "empty"])
def test_a_corrupt_file_is_never_trusted(tmp_path: Path, how: str) -> None:
    store = PrefixStore(tmp_path)
    store.save(KEY, b"0123456789" * 10)
    _damage(store.path(KEY), how)
    assert store.load(KEY) is None
    assert store.rebuilt == 1
    assert not store.path(KEY).exists()  # removed, so the next call rewrites it


def test_a_stale_file_is_never_trusted(tmp_path: Path) -> None:
    """A file whose header key differs (another model file, version, prefix) is not used."""
    store = PrefixStore(tmp_path)
    newer = {**KEY, "model": {**KEY["model"], "mtime_ns": 3}}  # type: ignore[dict-item]
    assert store.path(newer) != store.path(KEY)
    store.save(KEY, b"old state")
    assert store.load(newer) is None
    os.replace(store.path(KEY), store.path(newer))  # even under the other key's name
    assert store.load(newer) is None and store.rebuilt == 1


def test_an_unwritable_cache_costs_time_not_correctness(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    store = PrefixStore(blocker / "prefix")
    assert store.save(KEY, b"x") is False
    assert store.load(KEY) is None


def _tree(backend: object) -> str:
    gen = TreeGenerator(backend, shots=1)  # type: ignore[arg-type]
    return gen.generate(TASK, params=SHORT).text


def test_llama_reads_the_prefix_back_and_rebuilds_a_corrupt_one(tmp_path: Path) -> None:
    cold = load_backend("llama", "smollm2-135m", prefix_store=PrefixStore(tmp_path))
    expected = _tree(cold)
    assert cold.prefix_loads == 0  # type: ignore[attr-defined]
    (path,) = tmp_path.iterdir()

    warm = load_backend("llama", "smollm2-135m", prefix_store=PrefixStore(tmp_path))
    assert _tree(warm) == expected
    assert warm.prefix_loads == 1  # type: ignore[attr-defined]

    _damage(path, "flip")
    store = PrefixStore(tmp_path)
    rebuilt = load_backend("llama", "smollm2-135m", prefix_store=store)
    assert _tree(rebuilt) == expected
    assert rebuilt.prefix_loads == 0 and store.rebuilt == 1  # type: ignore[attr-defined]
    assert PrefixStore(tmp_path).load(_key_of(rebuilt, path)) is not None  # rewritten, checked


def _key_of(backend: object, path: Path) -> dict[str, object]:
    """The key of the one prefix file ``backend`` wrote (read back from its header)."""
    import json
    import struct

    data = path.read_bytes()
    (n,) = struct.unpack_from("<I", data, len(MAGIC))
    start = len(MAGIC) + 4
    key: dict[str, object] = json.loads(data[start : start + n])["key"]
    return key


@pytest.mark.slow
def test_transformers_reads_the_prefix_back_and_rebuilds_a_corrupt_one(tmp_path: Path) -> None:
    cold = load_backend("hf", "smollm2-135m", prefix_store=PrefixStore(tmp_path))
    expected = _tree(cold)
    (path,) = tmp_path.iterdir()
    warm = load_backend("hf", "smollm2-135m", prefix_store=PrefixStore(tmp_path))
    assert _tree(warm) == expected
    assert warm.prefix_loads == 1  # type: ignore[attr-defined]
    _damage(path, "truncate")
    store = PrefixStore(tmp_path)
    rebuilt = load_backend("hf", "smollm2-135m", prefix_store=store)
    assert _tree(rebuilt) == expected
    assert store.rebuilt == 1 and path.exists()
