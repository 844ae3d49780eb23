"""The shipped models run merged (one cached GGUF, no LoRA at run time) and llama.cpp decodes on
the cores other processes leave free (:mod:`minions.generation.decoding.cores`)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from minions.generation.decoding import cores
from minions.generation.models import SHIPPED_ADAPTER, resolve_model

pytest.importorskip("gguf")
pytest.importorskip("llama_cpp")


def test_the_shipped_model_runs_merged_once_and_cached(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from minions.generation.backends import llama_weights, load_backend
    from minions.generation.generate import TreeGenerator

    assert (SHIPPED_ADAPTER / "adapter.gguf").is_file(), f"{SHIPPED_ADAPTER} is not installed"
    monkeypatch.setenv("MINIONS_CACHE", str(tmp_path))
    ref = resolve_model("default")
    model, lora = llama_weights(ref)
    assert lora is None and Path(model).parent == tmp_path / "merged"
    assert "merging foraging-smollm2" in capsys.readouterr().err
    mtime = Path(model).stat().st_mtime_ns
    assert llama_weights(ref) == (model, None) and Path(model).stat().st_mtime_ns == mtime
    assert capsys.readouterr().err == ""  # reused, not merged again
    assert llama_weights(ref, merge=False) == (ref.path, ref.lora_gguf)
    assert sorted(p.name for p in (tmp_path / "merged").iterdir()) == [
        Path(model).name,
        Path(model).name + ".ok",
    ]  # no partial file left

    backend = load_backend("llama", "default", persist_prefix=False)
    assert backend.model == model and backend.lora_path is None  # type: ignore[attr-defined]
    assert backend.prompt_format == "compact"  # type: ignore[attr-defined]
    gen = TreeGenerator(backend).generate("Bring the scrap to the waste.")
    assert gen.valid, gen.reason


def test_a_changed_adapter_is_merged_again_and_a_users_is_not_merged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from minions.generation.backends import llama_weights
    from minions.generation.merge import cached_merge

    monkeypatch.setenv("MINIONS_CACHE", str(tmp_path / "cache"))
    mine = tmp_path / "foraging-smollm2"
    shutil.copytree(SHIPPED_ADAPTER, mine)
    ref = resolve_model(str(mine))
    assert llama_weights(ref) == (ref.path, ref.lora_gguf)  # a user's adapter runs as it is
    first = cached_merge(mine, quiet=True)
    meta = mine / "minions.json"
    text = meta.read_text()
    meta.write_text(text.replace('"rows"', '"note": "retrained", "rows"'))
    assert meta.read_text() != text
    second, _ = llama_weights(resolve_model(str(mine)), merge=True)
    assert Path(second) != first and Path(second).is_file()
    assert not first.exists()  # the older merge of the same directory is removed


def test_a_broken_adapter_is_refused_before_merging(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from minions.core.errors import BackendError, ConfigError
    from minions.generation.merge import cached_merge

    monkeypatch.setenv("MINIONS_CACHE", str(tmp_path / "cache"))
    mine = tmp_path / "cut"
    shutil.copytree(SHIPPED_ADAPTER, mine)
    data = (mine / "adapter.gguf").read_bytes()
    (mine / "adapter.gguf").write_bytes(data[:100_000])
    with pytest.raises((BackendError, ConfigError), match=r"adapter\.gguf"):
        cached_merge(mine, quiet=True)
    assert not list((tmp_path / "cache" / "merged").glob("*"))  # no partial file either


def _stat(busy: int, idle: int, other: int = 0) -> str:
    """The total line and two cores' lines (user nice system idle iowait irq softirq steal):
    core 0 gets ``busy`` ticks, core 1 ``other``."""
    return (
        f"cpu  {busy + other} 0 0 {2 * idle} 0 0 0 0 0 0\n"
        f"cpu0 {busy} 0 0 {idle} 0 0 0 0 0 0\ncpu1 {other} 0 0 {idle} 0 0 0 0 0 0\n"
    )


def test_free_cores_count_what_other_processes_keep_busy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stat = tmp_path / "stat"
    monkeypatch.setattr(cores, "STAT", stat)
    monkeypatch.setattr(cores, "HZ", 100)
    clock = [1000.0]
    own = [5.0]
    monkeypatch.setattr(cores.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(cores, "_own_seconds", lambda: own[0])
    monkeypatch.setattr(cores, "_IMPORTED", None)
    monkeypatch.setattr(cores, "_affinity", lambda: {0, 1})

    stat.write_text(_stat(busy=10_000, idle=10_000))
    free = cores.FreeCores(cores=2)
    # one second later: 100 busy ticks (1 core-second), all of them this process's own
    clock[0] += 1.0
    own[0] += 1.0
    stat.write_text(_stat(busy=10_100, idle=10_100))
    assert free.free() == 2
    # another process kept one core busy for the next second, besides our own
    clock[0] += 1.0
    own[0] += 0.5
    stat.write_text(_stat(busy=10_250, idle=10_150))
    assert free.free() == 1
    # a reading too soon after the last keeps its answer
    clock[0] += 0.01
    stat.write_text(_stat(busy=10_250, idle=10_152))
    assert free.free() == 1
    # both cores busy elsewhere: still one thread
    clock[0] += 1.0
    stat.write_text(_stat(busy=10_450, idle=10_152))
    assert free.free() == 1
    # idle again
    clock[0] += 1.0
    stat.write_text(_stat(busy=10_455, idle=10_347))
    assert free.free() == 2


def test_free_cores_count_only_the_cores_this_process_may_use(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stat = tmp_path / "stat"
    monkeypatch.setattr(cores, "STAT", stat)
    monkeypatch.setattr(cores, "HZ", 100)
    clock = [0.0]
    monkeypatch.setattr(cores.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(cores, "_own_seconds", lambda: 0.0)
    monkeypatch.setattr(cores, "_IMPORTED", None)
    monkeypatch.setattr(cores, "_affinity", lambda: {0})  # taskset -c 0
    stat.write_text(_stat(busy=0, idle=0))
    free = cores.FreeCores(cores=1)
    clock[0] += 1.0
    stat.write_text(_stat(busy=0, idle=100, other=100))  # core 1, not ours, fully busy
    assert free.free() == 1
    quota = tmp_path / "cpu.max"
    quota.write_text("100000 100000\n")  # a container's --cpus 1
    monkeypatch.setattr(cores, "CPU_MAX", quota)
    monkeypatch.setattr(cores, "_affinity", lambda: {0, 1, 2, 3})
    assert cores.cpu_count() == 1
    quota.write_text("max 100000\n")
    assert cores.cpu_count() == 4


def test_free_cores_without_proc_stat_is_half_the_cores(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(cores, "STAT", tmp_path / "missing")
    assert cores.FreeCores(cores=4).free() == 2
    assert cores.FreeCores(cores=1).free() == 1


def test_the_llama_backend_picks_its_threads_unless_told(monkeypatch: pytest.MonkeyPatch) -> None:
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator

    fixed = load_backend("llama", "smollm2-135m", persist_prefix=False, n_threads=1)
    assert fixed.free_cores is None and fixed.n_threads == 1  # type: ignore[attr-defined]
    auto = load_backend("llama", "smollm2-135m", persist_prefix=False)
    picks = iter([2, 1])
    monkeypatch.setattr(auto.free_cores, "free", lambda: next(picks))  # type: ignore[attr-defined]
    gen = TreeGenerator(auto)
    assert gen.generate("find parts", max_tokens=24).tokens_generated > 0
    assert auto.n_threads == 2  # type: ignore[attr-defined]
    gen.generate("find parts", max_tokens=24)
    assert auto.n_threads == 1  # type: ignore[attr-defined]


def test_a_thread_share_splits_the_free_cores_among_active_decoders() -> None:
    share = cores.ThreadShare(cores=4)
    assert share.threads() == 4 and share.active == 0
    with share.decoding():
        assert share.threads() == 4 and share.threads(free=3) == 3  # alone: every free core
        with share.decoding():
            assert share.active == 2 and share.threads() == 2 and share.threads(free=3) == 1
            with share.decoding(), share.decoding(), share.decoding():
                assert share.threads() == 1  # never below one
    assert share.active == 0
    with pytest.raises(RuntimeError), share.decoding():
        raise RuntimeError("a failed tree")
    assert share.active == 0  # left even when decoding fails


def test_decoders_sharing_cores_switch_threads_between_passes(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from minions.core.errors import ConfigError
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator

    share = cores.ThreadShare(cores=2)
    with pytest.raises(ConfigError, match="leave n_threads out"):
        load_backend("llama", "smollm2-135m", persist_prefix=False, n_threads=1, thread_share=share)
    backend = load_backend("llama", "smollm2-135m", persist_prefix=False, thread_share=share)
    monkeypatch.setattr(backend.free_cores, "free", lambda: 2)  # type: ignore[attr-defined]
    seen: list[int] = []
    real = backend._set_threads  # type: ignore[attr-defined]

    def record(free: int) -> None:
        real(free)
        seen.append(backend.n_threads)  # type: ignore[attr-defined]

    monkeypatch.setattr(backend, "_set_threads", record)
    gen = TreeGenerator(backend)
    alone = gen.generate("find parts", max_tokens=24)
    assert set(seen) == {2} and alone.tokens_generated > 0  # alone: both cores, every pass
    seen.clear()
    with share.decoding():  # another decoder is decoding beside it
        beside = gen.generate("find parts", max_tokens=24)
    assert set(seen) == {1}
    assert beside.text == alone.text  # the thread count does not change the greedy tree
    assert share.active == 0
