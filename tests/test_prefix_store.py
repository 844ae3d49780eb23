"""The prompt prefix on disk: checked files, atomic writes, a size cap (LRU), backends that never
trust a bad one."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from minions.core.errors import ConfigError
from minions.generation.backends import DecodingParams, load_backend
from minions.generation.decoding.prefix_store import CAP_ENV, DEFAULT_CAP_MB, MAGIC, PrefixStore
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


def _key(n: int) -> dict[str, object]:
    return {**KEY, "tokens": n}


def _used(store: PrefixStore, n: int, seconds_ago: int) -> None:
    """Mark key ``n``'s file as last used ``seconds_ago`` (mtime is the store's clock)."""
    t = time.time_ns() - seconds_ago * 10**9
    os.utime(store.path(_key(n)), ns=(t, t))


def _kept(store: PrefixStore, n: int) -> list[int]:
    return [i for i in range(n) if store.path(_key(i)).exists()]


def test_the_store_prunes_the_least_recently_used_files_to_its_cap(tmp_path: Path) -> None:
    payload = b"x" * 1000
    store = PrefixStore(tmp_path, max_bytes=0)
    store.save(_key(0), payload)
    store.max_bytes = store.path(_key(0)).stat().st_size * 7 // 2  # three files fit, not four
    for i in range(3):
        assert store.save(_key(i), payload)
        _used(store, i, seconds_ago=100 - i)  # 0 the oldest
    (tmp_path / "other-writer.bin.part").write_bytes(b"y" * 5000)  # not the store's: left alone
    assert _kept(store, 3) == [0, 1, 2] and store.pruned == 0
    assert store.load(_key(0)) == payload  # a read is a use: 0 is now the newest
    assert store.save(_key(3), payload)
    assert _kept(store, 4) == [0, 2, 3] and store.pruned == 1  # 1 was the least recently used
    assert (tmp_path / "other-writer.bin.part").exists()
    total = sum(p.stat().st_size for p in tmp_path.glob("*.bin"))
    assert total <= store.max_bytes


def test_a_file_over_the_cap_alone_is_kept_and_zero_is_no_cap(tmp_path: Path) -> None:
    small = PrefixStore(tmp_path, max_bytes=10)
    small.save(_key(0), b"a" * 100)
    small.save(_key(1), b"b" * 100)
    assert _kept(small, 2) == [1]  # the file just written stays
    unlimited = PrefixStore(tmp_path, max_bytes=0)
    for i in range(2, 6):
        unlimited.save(_key(i), b"c" * 100)
    assert _kept(unlimited, 6) == [1, 2, 3, 4, 5] and unlimited.pruned == 0


@pytest.mark.parametrize(
    ("env", "cap"),
    [
        (None, DEFAULT_CAP_MB * 2**20),
        ("", DEFAULT_CAP_MB * 2**20),
        ("64", 64 * 2**20),
        ("0.5", 2**19),
        ("0", 0),
    ],
)
def test_the_cap_comes_from_the_environment(
    env: str | None, cap: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if env is None:
        monkeypatch.delenv(CAP_ENV, raising=False)
    else:
        monkeypatch.setenv(CAP_ENV, env)
    assert PrefixStore(tmp_path).max_bytes == cap
    assert PrefixStore(tmp_path, max_bytes=123).max_bytes == 123  # the argument wins


@pytest.mark.parametrize("env", ["lots", "-1", "nan"])
def test_a_bad_cap_is_a_clear_error(
    env: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(CAP_ENV, env)
    with pytest.raises(ConfigError, match=f"{CAP_ENV} must be a size in megabytes"):
        PrefixStore(tmp_path)
    with pytest.raises(ConfigError, match="max_bytes must be >= 0"):
        PrefixStore(tmp_path, max_bytes=-1)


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
