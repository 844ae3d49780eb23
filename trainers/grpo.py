"""GRPO with the simulator as the reward: trl's ``GRPOTrainer``, generation under the grammar.

Each step takes ``prompts_per_step`` training prompts, writes ``num_generations`` (G) trees for
each with the policy being trained, simulates every tree (the reward is the task's score over
``seeds``, 0 for an invalid tree), normalises the rewards within each prompt's group and takes
one policy-gradient step on the LoRA adapter (trl's clipped GRPO objective; ``beta`` > 0 adds
the KL term against the start policy).

**How generation is constrained.** trl generates with ``model.generate`` (no grammar hook
without vLLM), so this module passes its own ``rollout_func``: the G completions of a prompt
are decoded by :meth:`TransformersBackend.from_model` over the policy itself — the weights of
the current step, in eval mode, one batch, every sequence with its own llguidance matcher (the
decoding ``minions generate --backend hf`` does). Tokens the grammar forces (closing tags, the
rest of a primitive's name, the end token) are appended without sampling and carry
``env_mask = 0``: they stay out of the loss, so the gradient flows only through the tokens the
policy chose among those the grammar allowed. trl recomputes those tokens' log-probabilities
with the unmasked softmax (the usual approximation for constrained sampling). With
``constrained = false`` decoding is free and every generated token is trained on.

The prompts are :func:`trainers.rft.training_prompts` split as ``rft`` splits them, so the two
loops train on the same prompts and are evaluated on the same dev prompts; ``time_budget``
stops training at a wall-clock limit for comparing them at equal time.

Files in ``DIR``: ``config.toml``; ``checkpoints/`` (trl's; ``resume=True`` continues from the
last one after a kill); ``steps.jsonl`` (per generation step: seconds since the start, its
tasks, mean reward, success, validity, distinct trees, tokens sampled and forced); ``model/``
(the trained model, as ``minions train sft`` writes it, so ``--model DIR/model`` serves it on
both backends); ``grpo.png`` (reward and success per step); ``eval.json`` (greedy dev trees of
the trained model); ``summary.json``.
"""

from __future__ import annotations

import json
import random
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from minions.core.errors import ConfigError

from .config import GRPOConfig
from .data import Row, turn_end_id


class Rollout:
    """trl's ``rollout_func``: constrained completions from the policy being trained.

    trl hands it the step's prompts, each already repeated G times in a row; every run of equal
    prompts is decoded as one batch (one shot count drawn per run, one seed per sample).
    """

    def __init__(self, generator: Any, rows: Sequence[Row], cfg: GRPOConfig) -> None:
        self.gen = generator
        self.rows = {r.prompt: r for r in rows}
        self.cfg = cfg
        self.rng = random.Random(cfg.seed)
        self.calls = 0
        self.tokens_sampled = 0
        self.tokens_forced = 0
        self.seconds = 0.0
        self.end_id = turn_end_id(generator.backend.tokenizer)

    def __call__(self, prompts: list[Any], trainer: Any = None) -> dict[str, list[Any]]:
        from minions.generation.backends import DecodingParams

        cfg = self.cfg
        started = time.perf_counter()
        out: dict[str, list[Any]] = {
            k: [] for k in ("prompt_ids", "completion_ids", "env_mask", "tree", "valid", "shots")
        }
        i = 0
        while i < len(prompts):
            j = i
            while j < len(prompts) and prompts[j] == prompts[i]:
                j += 1
            text = str(prompts[i])
            row = self.rows.get(text)
            if row is None:
                raise ConfigError(f"rollout: {text!r} is not one of the training prompts")
            shots = self.rng.choice(list(cfg.shots))
            prompt = self.gen.prompt(row.prompt, style=row.style, shots=shots)
            params = DecodingParams(
                temperature=cfg.temperature,
                top_p=cfg.top_p,
                max_tokens=cfg.max_tokens,
                repetition_penalty=1.0,
                seed=cfg.seed * 1_000_003 + self.calls * 997 + i,
            )
            grammar = self.gen.constraint if cfg.constrained else None
            made = self.gen.backend.generate_batch(
                [prompt] * (j - i), grammar=grammar, params=params
            )
            prompt_ids = self.gen.backend.tokenize(prompt)
            for completion in made:
                ids = list(completion.token_ids)
                mask = [int(s) for s in completion.sampled]
                if completion.finish_reason == "stop":  # the end token closes the completion
                    # out of the loss: forced under the grammar, and free decoding may have
                    # stopped on another end token than the turn's
                    ids.append(self.end_id)
                    mask.append(0)
                checked = self.gen.finish(row.prompt, completion, params, row.style, shots)
                out["prompt_ids"].append(prompt_ids)
                out["completion_ids"].append(ids)
                out["env_mask"].append(mask)
                out["tree"].append(checked.xml if checked.valid else None)
                out["valid"].append(bool(checked.valid))
                out["shots"].append(shots)
                self.tokens_sampled += sum(mask)
                self.tokens_forced += len(mask) - sum(mask)
            i = j
        self.calls += 1
        self.seconds += time.perf_counter() - started
        # no sampling log-probs: trl's importance-sampling correction is for vLLM only
        return {**out, "logprobs": None}  # type: ignore[dict-item]


class SimulatorReward:
    """The reward function: each tree simulated on ``cfg.seeds`` (one batch), its task score.

    Every call appends a line to ``log`` (per generation step) and logs success and validity
    into trl's metrics.
    """

    __name__ = "simulator"

    def __init__(self, cfg: GRPOConfig, log: Path, rollout: Rollout, offset: float = 0.0):
        self.cfg = cfg
        self.log = log
        self.rollout = rollout
        self.started = time.perf_counter() - offset
        self.calls = 0
        self._seen = (0, 0, 0.0)  # the rollout's running totals at the last line

    def __call__(
        self,
        prompts: list[Any],
        completions: list[Any],
        *,
        task: list[str],
        tree: list[str | None],
        valid: list[bool],
        trainer_state: Any = None,
        log_metric: Any = None,
        **_: Any,
    ) -> list[float]:
        from .rft import score

        t = time.perf_counter()
        scored = score([{"tree": x, "task": k} for x, k in zip(tree, task, strict=True)], self.cfg)
        rewards = [float(s["reward"]) for s in scored]
        success = [float(s["success"]) for s in scored]
        n = max(1, len(rewards))
        if log_metric is not None:
            log_metric("sim/success", sum(success) / n)
            log_metric("sim/validity", sum(valid) / n)
        self.calls += 1
        r = self.rollout
        sampled, forced, generate = (
            r.tokens_sampled - self._seen[0],
            r.tokens_forced - self._seen[1],
            r.seconds - self._seen[2],
        )
        self._seen = (r.tokens_sampled, r.tokens_forced, r.seconds)
        line = {
            "step": int(getattr(trainer_state, "global_step", 0) or 0) + 1,
            "seconds": round(time.perf_counter() - self.started, 1),
            "samples": len(rewards),
            "tasks": sorted(set(task)),
            "mean_reward": round(sum(rewards) / n, 4),
            "best_reward": round(max(rewards, default=0.0), 4),
            "success": round(sum(success) / n, 4),
            "validity": round(sum(valid) / n, 4),
            "distinct_trees": len({s["tree"] for s in scored if s["tree"]}),
            "tokens_sampled": sampled,
            "tokens_forced": forced,
            "generate_seconds": round(generate, 1),
            "simulate_seconds": round(time.perf_counter() - t, 2),
        }
        with self.log.open("a", encoding="utf-8") as fh:
            fh.write(json.dumps(line) + "\n")
        return rewards


def _read_steps(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut by a kill: everything before it stands
    return rows


def _time_budget_callback(budget: float, started: float, clock: Path) -> Any:
    from transformers import TrainerCallback

    class TimeBudget(TrainerCallback):
        """Writes the training seconds so far to ``clock`` after every step (a resumed run
        counts on from there) and stops training, with a checkpoint, at the first step past
        ``budget`` seconds."""

        def on_step_end(self, args: Any, state: Any, control: Any, **kw: Any) -> Any:
            elapsed = time.perf_counter() - started
            clock.write_text(json.dumps({"step": state.global_step, "seconds": elapsed}))
            if budget > 0 and elapsed >= budget:
                control.should_training_stop = True
                control.should_save = True
            return control

    return TimeBudget()


def _clock(path: Path) -> float:
    try:
        return float(json.loads(path.read_text())["seconds"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0.0


def run_grpo(cfg: GRPOConfig, *, resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Train (see the module doc); returns ``summary.json``'s content."""
    import os

    from minions.generation.backends.hf import TransformersBackend
    from minions.generation.generate import TreeGenerator
    from minions.generation.models import resolve_model

    from .rft import _trainable_base, prepare_output, prompt_split
    from .sft import (
        _import_train,
        _last_checkpoint,
        adapter_model,
        checkpoint_state,
        load_base,
        resolve_device,
        save_adapter,
        trained_adapter,
        trainer_args,
    )

    train_rows, dev = prompt_split(cfg)
    torch, _peft, trl, datasets = _import_train()
    import transformers

    out = prepare_output(cfg, resume)
    device = resolve_device(cfg.device)
    if device == "cpu":
        torch.set_num_threads(cfg.threads)
    transformers.set_seed(cfg.seed)
    start = resolve_model(cfg.model)
    # what the policy trains: the base model, with the start model's adapter or a fresh one
    policy_cfg = replace(cfg, model=_trainable_base(cfg.model))
    start_dir: Path | None = None
    if start.adapter is not None:  # go on training a trained model's adapter, in its format
        start_dir, policy_cfg = trained_adapter(cfg.model, policy_cfg)
        policy_cfg = replace(policy_cfg, prompt_format=start.prompt_format or cfg.prompt_format)
    tok, base = load_base(policy_cfg, device)
    model = adapter_model(base, policy_cfg.lora, start_dir)
    backend = TransformersBackend.from_model(model, tok, name=f"{cfg.model} (GRPO policy)")
    from .datasets.tasks import agent_of

    generator = TreeGenerator(
        backend, prompt_format=policy_cfg.prompt_format, agent=agent_of(cfg.env), env=cfg.env
    )
    rollout = Rollout(generator, train_rows, cfg)
    steps_log = out / "steps.jsonl"
    checkpoint = _last_checkpoint(out / "checkpoints") if resume else None
    reached = int(checkpoint_state(checkpoint).get("global_step") or 0)
    # the steps after the last checkpoint are redone: their lines go
    done = [s for s in _read_steps(steps_log) if s["step"] <= reached]
    steps_log.write_text("".join(json.dumps(s) + "\n" for s in done), encoding="utf-8")
    clock = out / "clock.json"  # training seconds at the last step's end, for a resume
    offset = _clock(clock) if resume else 0.0
    rollout.calls = len(done)  # a resumed run draws new sampling seeds, not the first steps'
    reward = SimulatorReward(cfg, steps_log, rollout, offset=offset)
    dataset = datasets.Dataset.from_list(
        [{"prompt": r.prompt, "task": r.task, "style": r.style} for r in train_rows]
    )
    os.environ.setdefault("TRL_EXPERIMENTAL_SILENCE", "1")  # rollout_func is trl-experimental
    args = trl.GRPOConfig(
        **trainer_args(cfg, out, device, progress),
        per_device_train_batch_size=cfg.num_generations,
        gradient_accumulation_steps=cfg.prompts_per_step,
        num_generations=cfg.num_generations,
        max_completion_length=cfg.max_tokens + 1,
        temperature=cfg.temperature,
        top_p=cfg.top_p,
        max_steps=cfg.max_steps,
        lr_scheduler_type="constant_with_warmup",
        beta=cfg.beta,
        epsilon=cfg.epsilon,
        loss_type=cfg.loss_type,
        scale_rewards=cfg.scale_rewards,
        remove_unused_columns=False,
        log_completions=False,
    )
    trainer = trl.GRPOTrainer(
        model=model,
        reward_funcs=reward,
        args=args,
        train_dataset=dataset,
        processing_class=tok,
        rollout_func=rollout,
        callbacks=[_time_budget_callback(cfg.time_budget, reward.started, clock)],
    )
    # trl ends a completion at the model's end-of-sequence ids: add the turn's end (Gemma's
    # <end_of_turn> is not among them), or every completion counts as cut off
    ends = model.generation_config.eos_token_id
    ends = [ends] if isinstance(ends, int) else list(ends or [])
    if rollout.end_id not in ends:
        model.generation_config.eos_token_id = [*ends, rollout.end_id]
    began = time.perf_counter()
    spent = bool(cfg.time_budget) and offset >= cfg.time_budget
    if not spent:
        trainer.train(resume_from_checkpoint=checkpoint)
        reached = int(trainer.state.global_step)
    elif checkpoint is not None:  # a finished run resumed: the weights its budget stopped at
        trainer._load_from_checkpoint(checkpoint)
    seconds = offset + time.perf_counter() - began
    save_adapter(model, out / "model", policy_cfg, base, trained_by="grpo", grpo_steps=reached)
    steps = _read_steps(steps_log)
    _plot(out / "grpo.png", steps)
    ev = None
    if dev:
        from .evaluate import evaluate_rows

        ev = evaluate_rows(
            str(out / "model"),
            dev,
            shots=cfg.shots,
            steps=cfg.dev.steps,
            seeds=cfg.dev.seeds,
            progress=progress,
            env=cfg.env,
        )
        (out / "eval.json").write_text(json.dumps(ev, indent=2))
    summary = {
        "start_model": cfg.model,
        "constrained": cfg.constrained,
        "steps": reached,
        "train_seconds": round(seconds, 1),
        "generate_seconds": round(rollout.seconds, 1),
        "samples": sum(s["samples"] for s in steps),
        "first_mean_reward": steps[0]["mean_reward"] if steps else None,
        "last_mean_reward": steps[-1]["mean_reward"] if steps else None,
        "dev_score": ev["score"] if ev else None,
        "dev_success": ev["success"] if ev else None,
        "dev_validity": ev["validity"] if ev else None,
        "model": str(out / "model"),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _plot(path: Path, steps: Sequence[dict[str, Any]]) -> None:
    if not steps:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=110)
    xs = [s["seconds"] / 60 for s in steps]
    for key, label in (
        ("mean_reward", "mean reward"),
        ("success", "success"),
        ("validity", "validity"),
    ):
        ax.plot(xs, [s[key] for s in steps], marker="o", markersize=3, label=label)
    ax.set_xlabel("minutes of training")
    ax.set_ylim(0, 1.05)
    ax.set_title("GRPO: each step's samples (one step: G trees for one prompt)", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
