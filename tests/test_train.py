"""Training: rows, LoRA SFT (loss, kill + resume, reload), LoRA GGUF export, RFT (the configs:
test_trainer_configs.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from minions.core.errors import ConfigError
from trainers.config import EvalSettings, LoraSettings, RFTConfig, SFTConfig
from trainers.data import Row, check_not_evaluation, read_rows, row_from_dict, split_dev

from .llm_support import TRAIN_PROMPTS

FIND = (
    "<BehaviorTree><Selector><Sequence><Condition>is_good_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_seek_source_area</StateAction></Selector></BehaviorTree>"
)
CLEAN = (
    "<BehaviorTree><Selector>"
    "<Sequence><Condition>is_agent_holding_scrap_part</Condition>"
    "<Condition>is_agent_in_waste_area</Condition><ActuatorAction>drop_part</ActuatorAction>"
    "</Sequence><Sequence><Condition>is_agent_holding_scrap_part</Condition>"
    "<StateAction>state_seek_waste_area</StateAction></Sequence>"
    "<Sequence><Condition>is_scrap_part_detected</Condition>"
    "<ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
    "<StateAction>state_random_walk</StateAction></Selector></BehaviorTree>"
)
"""The composed clean tree (``trainers.datasets.compose``); clean is a train task, picking up
scrap alone (``!good,scrap``) is one of the benchmark's test tasks."""
PROMPTS = TRAIN_PROMPTS
ROOT = Path(__file__).resolve().parent.parent


# ----- RFT selection ---------------------------------------------------------------------------


def test_rft_keeps_only_trees_that_succeed_when_asked() -> None:
    from trainers.rft import select

    def sample(tree: str, reward: float, success: float) -> dict[str, Any]:
        return {"prompt": "p", "tree": tree, "reward": reward, "success": success}

    scored = [sample("a", 0.76, 0.0), sample("b", 0.72, 1.0), sample("c", 0.1, 0.0)]
    assert [s["tree"] for s in select(scored, RFTConfig())] == ["a", "b"]  # partial "a" kept
    assert [s["tree"] for s in select(scored, RFTConfig(min_success=0.5))] == ["b"]


# ----- rows ------------------------------------------------------------------------------------


def test_rows_read_and_refuse_bad_lines(tmp_path: Path) -> None:
    good = tmp_path / "rows.jsonl"
    good.write_text(json.dumps({"prompt": "grab a good part", "tree": FIND, "task": "good"}) + "\n")
    (row,) = read_rows(good)
    assert row.tree == FIND and row.style == "layman"
    bad = tmp_path / "bad.jsonl"
    bad.write_text(good.read_text() + '{"prompt": "x", "tree": "<BehaviorTree>"}\n')
    with pytest.raises(ConfigError, match="line 2"):
        read_rows(bad)
    with pytest.raises(ConfigError, match="non-empty 'tree'"):
        row_from_dict({"prompt": "x"})


def test_evaluation_prompts_are_never_training_rows() -> None:
    rows = [Row(prompt="Find a good part and pick it up.", tree=FIND)]
    with pytest.raises(ConfigError, match="evaluation prompts"):
        check_not_evaluation(rows)
    check_not_evaluation([Row(prompt="Grab a good part, please.", tree=FIND)])


def test_dev_split_is_by_prompt() -> None:
    rows = [Row(prompt=f"task {i % 5}", tree=FIND) for i in range(20)]
    train, dev = split_dev(rows, 0.2, seed=0)
    assert {r.prompt for r in train}.isdisjoint({r.prompt for r in dev}) and dev


def test_rft_default_prompts_are_new_phrasings_of_the_tasks() -> None:
    from trainers.data import evaluation_prompts
    from trainers.datasets.recipe import search_rows
    from trainers.datasets.search import Found
    from trainers.rft import _trainable_base, training_prompts

    rows = training_prompts(RFTConfig(tasks=("clean", "good:construction,scrap:waste")))
    assert len(rows) == 2 * 3 * RFTConfig().prompts_per_style == 2 * 3 * 2
    assert {r.task for r in rows} == {"clean", "good:construction,scrap:waste"}
    assert {r.style for r in rows} == {"layman", "technical", "spoonfed"}
    assert not {r.prompt for r in rows} & evaluation_prompts()
    found = [Found("clean", FIND, 1.0, 1.0, (0,), ({},), 3)]
    recipe = {r["prompt"] for r in search_rows(found, "clean", prompts_per_style=8)}
    assert not {r.prompt for r in rows if r.task == "clean"} & recipe
    assert len(training_prompts(RFTConfig())) >= 48  # issue 10: >= 48 prompts per iteration
    assert _trainable_base("default") == "smollm2-135m"
    assert _trainable_base("smollm2-135m") == "smollm2-135m"


# ----- model: SFT, kill + resume, reload, GGUF export -------------------------------------------

pytest_train = pytest.mark.slow


def _tiny_rows(path: Path) -> Path:
    rows = [
        {"prompt": "Grab the good parts you see.", "tree": FIND, "task": "good"},
        {"prompt": "Put the scrap parts you see in the dump.", "tree": CLEAN, "task": "clean"},
    ]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def _tiny_args(data: Path, out: Path, steps: int) -> list[str]:
    return [
        "train",
        "sft",
        "--data",
        str(data),
        "-o",
        str(out),
        "--max-steps",
        str(steps),
        "--batch-size",
        "2",
        "--shots",
        "0",
        "--dev-fraction",
        "0",
        "--save-steps",
        "1",
        "--logging-steps",
        "1",
        "--learning-rate",
        "2e-3",
        "--no-eval",
    ]


def _losses(model: str, rows: list[Row]) -> float:
    import torch

    from minions.generation.backends.hf import load_pretrained
    from trainers.data import RowEncoder

    tok, lm = load_pretrained(model)
    enc = RowEncoder(tok)
    total = 0.0
    for row in rows:
        e = enc.encode(row, 0)
        ids = torch.tensor([e["input_ids"]])
        labels = ids.clone()
        labels[0, torch.tensor(e["completion_mask"]) == 0] = -100
        with torch.no_grad():
            total += float(lm(input_ids=ids, labels=labels).loss)
    return total / len(rows)


@pytest.mark.slow
def test_sft_kill_resume_lowers_loss_reloads_and_serves(tmp_path: Path) -> None:
    pytest.importorskip("peft")
    pytest.importorskip("trl")
    from minions.cli import main

    data = _tiny_rows(tmp_path / "rows.jsonl")
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "minions.cli", *_tiny_args(data, out, 3)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    first = out / "checkpoints" / "checkpoint-1" / "trainer_state.json"
    deadline = time.monotonic() + 600
    while not first.is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.5)
    time.sleep(1.0)  # let the checkpoint finish writing
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert first.is_file(), "the run never wrote its first checkpoint"
    assert not (out / "minions.json").exists()  # killed before the end

    assert main([*_tiny_args(data, out, 3), "--resume"]) == 0
    history = json.loads((out / "history.json").read_text())
    steps = [h["step"] for h in history["log"] if "loss" in h]
    assert steps[-1] == 3 and 1 not in steps[1:]  # continued, did not start over
    assert (out / "loss.png").is_file() and (out / "adapter.gguf").is_file()
    meta = json.loads((out / "minions.json").read_text())
    assert meta["base"] == "smollm2-135m" and meta["prompt_format"] == "compact"

    rows = read_rows(data)
    assert _losses(str(out), rows) < _losses("smollm2-135m", rows)  # reloads, learned

    # the adapter's GGUF loads over the quantised base in llama.cpp and writes valid trees
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator

    backend = load_backend("llama", str(out))
    assert backend.lora_path and backend.prompt_format == "compact"  # type: ignore[attr-defined]
    gen = TreeGenerator(backend).generate("Grab the good parts you see.")
    assert gen.valid, gen.reason

    exported = tmp_path / "exported.gguf"
    assert main(["train", "export", str(out), "-o", str(exported)]) == 0
    assert exported.read_bytes() == (out / "adapter.gguf").read_bytes()


@pytest.mark.slow
# peft looks for the base's config.json beside a GGUF to see whether the vocabulary changed
@pytest.mark.filterwarnings("ignore:Could not find a config file:UserWarning")
@pytest.mark.parametrize(
    ("model", "arch", "text", "modules", "std"),
    [
        (
            "smollm2-135m",
            "llama",
            "<|im_start|>user\nTake the scrap to the waste.<|im_end|>\n<|im_start|>assistant\n<",
            ["q_proj", "k_proj", "v_proj", "up_proj"],
            0.08,
        ),
        # a base without a chat template: plain text, the tokenizer's BOS
        (
            "gemma3-270m",
            "gemma3",
            "Take the scrap to the waste. <",
            ["q_proj", "k_proj", "down_proj"],
            0.03,
        ),
    ],
)
def test_lora_gguf_matches_transformers_logits(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    model: str,
    arch: str,
    text: str,
    modules: list[str],
    std: float,
) -> None:
    """A random adapter gives llama.cpp over the quantised base the logits transformers + peft
    give (up to the base's own quantisation noise) only with the Q/K rows as the architecture's
    conversion lays them out: permuted for llama, as they are for Gemma 3."""
    peft = pytest.importorskip("peft")
    import numpy as np
    import torch

    import minions.generation.backends.lora as lora
    from minions.generation.backends.hf import load_pretrained
    from minions.generation.backends.llamacpp import LlamaCppBackend
    from minions.generation.models import resolve_model

    torch.set_num_threads(1)
    tok, lm = load_pretrained(model)
    assert lora.gguf_arch(lm.config.model_type) == arch
    config = peft.LoraConfig(r=4, lora_alpha=8, target_modules=modules, init_lora_weights=False)
    torch.manual_seed(0)
    adapted_lm = peft.get_peft_model(lm, config)
    with torch.no_grad():
        for name, param in adapted_lm.named_parameters():
            if "lora_" in name:
                param.normal_(0, std)
    ids = tok(text, add_special_tokens=arch != "llama")["input_ids"]
    with torch.no_grad():
        adapted = adapted_lm(torch.tensor([ids])).logits[0, -1].numpy()
        with adapted_lm.disable_adapter():
            base = adapted_lm(torch.tensor([ids])).logits[0, -1].numpy()
    state = peft.get_peft_model_state_dict(adapted_lm)
    heads = int(lm.config.num_attention_heads), int(lm.config.num_key_value_heads)

    def llama_logits(path: str | None) -> Any:
        b = LlamaCppBackend(resolve_model(model).path, lora_path=path)
        b.llm.reset()
        b.llm.eval(ids)
        return np.array(b._logits()).copy()

    def write(path: Path) -> Path:
        return lora.write_lora_gguf(
            state, path, alpha=8, n_head=heads[0], n_head_kv=heads[1], arch=arch
        )

    good = write(tmp_path / "good.gguf")
    monkeypatch.setattr(lora, "PERMUTED_ARCHS", lora.PERMUTED_ARCHS ^ {arch})  # the other order
    wrong = write(tmp_path / "wrong.gguf")
    monkeypatch.undo()
    noise = np.abs(base - llama_logits(None)).max()  # the quantised base vs dequantised floats
    effect = np.abs(adapted - base).max()
    ok = np.abs(adapted - llama_logits(str(good))).max()
    bad = np.abs(adapted - llama_logits(str(wrong))).max()
    assert effect > 3 * noise  # the adapter matters
    assert ok < 1.5 * noise < bad

    # and the GGUF reads back to the same peft weights
    back, alpha = lora.read_lora_gguf(good, n_head=heads[0], n_head_kv=heads[1])
    assert alpha == 8.0
    for key, value in state.items():
        np.testing.assert_allclose(back[key], value.numpy(), atol=1e-3)


@pytest.mark.slow
def test_rft_one_iteration_end_to_end(tmp_path: Path) -> None:
    pytest.importorskip("trl")
    from trainers.rft import run_rft

    prompts = tmp_path / "prompts.jsonl"
    prompts.write_text("".join(json.dumps(r) + "\n" for r in PROMPTS))
    cfg = RFTConfig(
        output_dir=str(tmp_path / "rft"),
        prompts=str(prompts),
        iterations=1,
        k=2,
        max_tokens=160,
        steps=200,
        seeds=(0,),
        threshold=0.0,
        max_steps=1,
        batch_size=2,
        shots=(0,),
        dev=EvalSettings(trees=1, steps=200),
    )
    table = run_rft(cfg, progress=False)
    (row,) = table["rows"]
    assert row["samples"] == 14 and row["validity"] == 1.0  # 8 prompts: 7 to train, 1 for dev
    for name in ("iterations.json", "iterations.md", "iterations.png"):
        assert (tmp_path / "rft" / name).is_file()
    for name in ("samples.jsonl", "scored.jsonl", "kept.jsonl"):
        assert (tmp_path / "rft" / "iter-1" / name).is_file()
    assert set(row["seconds"]) == {"sample", "simulate", "search", "train", "evaluate"}
    assert row["searched_tasks"] == 0 and not (tmp_path / "rft" / "iter-1" / "search.json").exists()
    assert (tmp_path / "rft" / "iter-1" / "model" / "minions.json").is_file() == (row["rows"] > 0)
    # the curve starts from the untrained model (here also the start model: one baseline)
    assert [b["label"] for b in table["baselines"]] == ["untrained base"]
    assert "untrained base" in (tmp_path / "rft" / "iterations.md").read_text()
    # a finished run resumes to the same table without redoing anything
    assert run_rft(cfg, resume=True, progress=False)["rows"] == table["rows"]
    with pytest.raises(ConfigError, match="not empty"):
        run_rft(cfg, progress=False)


@pytest.mark.gpu
def test_qlora_on_a_gpu(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    if not torch.cuda.is_available():
        pytest.skip("needs a GPU (bitsandbytes 4-bit QLoRA)")
    pytest.importorskip("bitsandbytes")
    from trainers.sft import train_sft

    data = _tiny_rows(tmp_path / "rows.jsonl")
    cfg = SFTConfig(
        data=str(data),
        output_dir=str(tmp_path / "q"),
        max_steps=2,
        batch_size=2,
        shots=(0,),
        dev_fraction=0.0,
        device="cuda",
        lora=LoraSettings(qlora=True),
    )
    result = train_sft(cfg, evaluate=False, progress=False)
    assert result.steps == 2 and (tmp_path / "q" / "adapter.gguf").is_file()


def test_qlora_needs_a_gpu(tmp_path: Path) -> None:
    pytest.importorskip("trl")
    from trainers.sft import train_sft

    data = _tiny_rows(tmp_path / "rows.jsonl")
    cfg = SFTConfig(
        data=str(data),
        output_dir=str(tmp_path / "q"),
        lora=LoraSettings(qlora=True),
        device="cpu",
        max_steps=1,
    )
    with pytest.raises(ConfigError, match="qlora needs a GPU"):
        train_sft(cfg, evaluate=False, progress=False)


@pytest.mark.parametrize("step", ["sft", "rft", "grpo", "export"])
def test_train_help(step: str, capsys: pytest.CaptureFixture[str]) -> None:
    from minions.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["train", step, "--help"])
    assert exc.value.code == 0
    assert "usage: minions train" in capsys.readouterr().out


def test_export_refuses_a_directory_that_is_not_trained(tmp_path: Path) -> None:
    from trainers.export import export

    with pytest.raises(ConfigError, match="not a trained model directory"):
        export(tmp_path, tmp_path / "a.gguf")


@pytest.mark.slow
def test_the_shipped_default_is_the_trained_adapter() -> None:
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator
    from minions.generation.models import SHIPPED_ADAPTER, resolve_model, smollm2_path

    # the product ships it: a missing adapter is a broken install, not a skip
    assert (SHIPPED_ADAPTER / "minions.json").is_file(), f"{SHIPPED_ADAPTER} is not installed"
    ref = resolve_model("default")
    assert ref.adapter == str(SHIPPED_ADAPTER) and ref.path == str(smollm2_path())
    assert ref.prompt_format == "compact" and dict(ref.sampling)["repetition_penalty"] == 1.0
    assert resolve_model("smollm2-135m").adapter is None
    assert (SHIPPED_ADAPTER / "adapter.gguf").stat().st_size < 8_000_000
    gen = TreeGenerator(load_backend("llama", "default"))
    assert gen.prompt_format == "compact" and gen.params.repetition_penalty == 1.0
    import sim

    # a held-out prompt (not one of the paper's nine, not a training prompt)
    g = gen.generate("Carry the scrap you come across over to the waste area, please.")
    assert g.valid, g.reason
    metrics = sim.simulate(g.xml, env="Foraging-v1", seed=0, steps=1000)
    assert metrics["scrap_parts_in_waste"] > 0, g.xml


@pytest.mark.slow
def test_sft_goes_on_from_a_trained_adapter(tmp_path: Path) -> None:
    pytest.importorskip("peft")
    import numpy as np
    from safetensors.numpy import load_file

    from minions.cli import main
    from minions.generation.backends.lora import read_lora_gguf
    from minions.generation.models import SHIPPED_ADAPTER
    from trainers.sft import train_sft

    data = _tiny_rows(tmp_path / "rows.jsonl")
    out = tmp_path / "more"
    args = _tiny_args(data, out, 1)
    args[args.index("--learning-rate") + 1] = "1e-12"  # one step that moves nothing
    assert main([*args, "--init-adapter", "default", "--lora-r", "4"]) == 0
    # the shipped adapter carries its weights as GGUF only
    heads = json.loads((SHIPPED_ADAPTER / "minions.json").read_text())["heads"]
    shipped, _ = read_lora_gguf(
        SHIPPED_ADAPTER / "adapter.gguf", n_head=heads[0], n_head_kv=heads[1]
    )
    again = load_file(str(out / "adapter_model.safetensors"))
    assert {k.replace(".default", "") for k in shipped} == set(again)
    for key, value in shipped.items():
        np.testing.assert_allclose(again[key.replace(".default", "")], value, atol=1e-6)
    info = json.loads((out / "minions.json").read_text())
    assert info["lora_r"] == json.loads((SHIPPED_ADAPTER / "minions.json").read_text())["lora_r"]
    with pytest.raises(ConfigError, match="not a trained model"):
        train_sft(
            SFTConfig(data=str(data), output_dir=str(tmp_path / "x"), init_adapter="smollm2-135m")
        )


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:Could not find a config file:UserWarning")
def test_sft_of_gemma_is_served_by_llama_cpp(tmp_path: Path) -> None:
    """Gemma 3 270M (a base model: no chat template, plain turns in training and serving)
    fine-tuned for a few steps on one row writes that row's tree through llama.cpp."""
    pytest.importorskip("trl")
    from minions.cli import main
    from minions.core.tree import parse_xml
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator

    data = tmp_path / "one.jsonl"
    data.write_text(json.dumps({"prompt": "Grab the good parts you see.", "tree": FIND}) + "\n")
    out = tmp_path / "gemma"
    args = _tiny_args(data, out, 6)
    args[args.index("--batch-size") + 1] = "1"
    assert main([*args, "--model", "gemma3-270m"]) == 0
    info = json.loads((out / "minions.json").read_text())
    assert info["base"] == "gemma3-270m" and info["arch"] == "gemma3"
    gen = TreeGenerator(load_backend("llama", str(out)))
    tree = gen.generate("Grab the good parts you see.", shots=0)
    assert tree.valid and parse_xml(tree.xml) == parse_xml(FIND)
