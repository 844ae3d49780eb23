"""GRPO: config checks, constrained rollouts from the policy, a run end to end (time budget,
kill + resume, the trained model served by llama.cpp)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from minions.core.errors import ConfigError
from trainers.config import GRPOConfig, make_config
from trainers.data import Row

from .llm_support import TRAIN_PROMPTS

PROMPTS = TRAIN_PROMPTS


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"num_generations": 1}, "num_generations must be >= 2"),
        ({"loss_type": "ppo"}, "loss_type must be one of"),
        ({"scale_rewards": "max"}, "scale_rewards must be one of"),
        ({"time_budget": -1}, "time_budget must be >= 0"),
        ({"seeds": []}, "seeds must name"),
        ({"group_size": 4}, "unknown keys \\['group_size'\\]"),
    ],
)
def test_bad_grpo_config_is_a_clear_error(values: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make_config(GRPOConfig, values)


def test_grpo_trains_on_the_prompts_rft_trains_on(tmp_path: Path) -> None:
    from trainers.config import EvalSettings, RFTConfig
    from trainers.data import split_dev
    from trainers.rft import DEV_FRACTION, prompt_split, training_prompts

    path = tmp_path / "p.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in PROMPTS))
    dev5 = EvalSettings(trees=5)
    train, dev = prompt_split(GRPOConfig(prompts=str(path), dev=dev5))
    assert (train, dev) == prompt_split(RFTConfig(prompts=str(path), dev=dev5))
    expected = split_dev(training_prompts(RFTConfig(prompts=str(path))), DEV_FRACTION, 0)
    assert (train, dev) == expected and len(train) == 7 and len(dev) == 1
    no_dev = RFTConfig(prompts=str(path), dev=EvalSettings(trees=0))  # nothing held out for none
    assert prompt_split(no_dev) == (training_prompts(no_dev), []) and len(train) + 1 == 8


@pytest.fixture(scope="module")
def policy() -> tuple[Any, Any]:
    pytest.importorskip("peft")
    import torch

    from minions.generation.backends.hf import TransformersBackend, load_pretrained
    from minions.generation.generate import TreeGenerator

    torch.set_num_threads(1)  # as the trainer does (more threads on busy cores are slower)
    tok, lm = load_pretrained("default")  # short trees: a fast test
    return TreeGenerator(TransformersBackend.from_model(lm, tok), prompt_format="compact"), tok


@pytest.mark.slow
@pytest.mark.parametrize("constrained", [True, False])
def test_rollout_keeps_grammar_forced_tokens_out_of_the_loss(
    policy: tuple[Any, Any], constrained: bool
) -> None:
    from minions.core.tree import parse_xml
    from trainers.grpo import Rollout

    gen, tok = policy
    limit = 160 if constrained else 24
    cfg = GRPOConfig(num_generations=2, max_tokens=limit, shots=(0,), constrained=constrained)
    rows = [Row(prompt=p["prompt"], tree="<BehaviorTree/>", task=p["task"]) for p in PROMPTS]
    rollout = Rollout(gen, rows, cfg)
    out = rollout([PROMPTS[0]["prompt"]] * 2 + [PROMPTS[4]["prompt"]] * 2)  # two groups of G
    assert set(out) >= {"prompt_ids", "completion_ids", "logprobs", "env_mask", "tree", "valid"}
    assert len(out["completion_ids"]) == 4 and out["logprobs"] is None
    assert out["prompt_ids"][0] == out["prompt_ids"][1] != out["prompt_ids"][2]
    for ids, mask, tree, valid in zip(
        out["completion_ids"], out["env_mask"], out["tree"], out["valid"], strict=True
    ):
        assert len(ids) == len(mask) and set(mask) <= {0, 1}
        if not constrained:
            assert all(mask)  # free decoding: every token was the model's choice
            continue
        assert valid and tree is not None
        assert ids[-1] == rollout.end_id and mask[-1] == 0  # the end token is forced
        assert 0 < sum(mask) < len(mask)  # some sampled, some forced (closing tags, names)
        assert parse_xml(tok.decode(ids[:-1])) == parse_xml(tree)  # the ids are the tree
    assert rollout.tokens_sampled + rollout.tokens_forced == sum(map(len, out["env_mask"]))


def _cfg(tmp_path: Path, **kw: Any) -> GRPOConfig:
    prompts = tmp_path / "prompts.jsonl"
    prompts.write_text("".join(json.dumps(r) + "\n" for r in PROMPTS))
    values: dict[str, Any] = {
        "output_dir": str(tmp_path / "grpo"),
        "prompts": str(prompts),
        "num_generations": 2,
        "max_tokens": 160,
        "steps": 200,
        "seeds": [0],
        "shots": [0],
        "save_steps": 1,
        "dev_trees": 1,
        "dev_steps": 200,
        "learning_rate": 1e-3,
        **kw,
    }
    return make_config(GRPOConfig, values)


@pytest.mark.slow
# trl's GRPO computes log-probs through the model with transformers' old keyword
@pytest.mark.filterwarnings("ignore:`past_key_values` is deprecated:FutureWarning")
def test_grpo_stops_at_its_time_budget_resumes_and_serves(tmp_path: Path) -> None:
    pytest.importorskip("trl")
    from trainers.grpo import run_grpo

    out = tmp_path / "grpo"
    first = run_grpo(_cfg(tmp_path, max_steps=3, time_budget=0.001), progress=False)
    assert first["steps"] == 1  # the budget stopped it after the first step, with a checkpoint
    assert (out / "checkpoints" / "checkpoint-1").is_dir()
    steps = [json.loads(line) for line in (out / "steps.jsonl").read_text().splitlines()]
    assert len(steps) == 1 and steps[0]["samples"] == 2 and steps[0]["validity"] == 1.0
    assert steps[0]["tokens_forced"] > 0 and steps[0]["tokens_sampled"] > 0
    for name in ("grpo.png", "summary.json", "eval.json", "config.toml"):
        assert (out / name).is_file()
    # the trained model is served by llama.cpp over the shipped quantised base: valid dev trees
    assert first["dev_validity"] == 1.0
    assert json.loads((out / "model" / "minions.json").read_text())["trained_by"] == "grpo"
    with pytest.raises(ConfigError, match="not empty"):
        run_grpo(_cfg(tmp_path, max_steps=2), progress=False)
    # resumed with its budget spent, it trains no further
    again = run_grpo(_cfg(tmp_path, max_steps=3, time_budget=0.001), resume=True, progress=False)
    assert again["steps"] == 1 and len((out / "steps.jsonl").read_text().splitlines()) == 1
    # resume (as after a kill during step 2, its reward logged, its checkpoint not written):
    # from checkpoint-1 on to step 2; step 2 is redone and logged once
    with (out / "steps.jsonl").open("a") as fh:
        fh.write(json.dumps({**steps[0], "step": 2}) + "\n" + '{"step": 3, "cut')
    second = run_grpo(_cfg(tmp_path, max_steps=2), resume=True, progress=False)
    assert second["steps"] == 2
    steps = [json.loads(line) for line in (out / "steps.jsonl").read_text().splitlines()]
    assert [s["step"] for s in steps] == [1, 2]
    assert steps[1]["seconds"] >= steps[0]["seconds"]
