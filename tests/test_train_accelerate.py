"""SFT under ``accelerate launch`` with two CPU processes (gloo): the same per-step losses as one
process with the same global batch, within :data:`SFT_TOLERANCE`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from sim.envs.foraging.trees import CLEAN, FIND

ROOT = Path(__file__).resolve().parent.parent

SFT_TOLERANCE = 1e-4
"""Relative tolerance on each step's loss and gradient norm (measured: 5e-7 at worst).

They differ at all because the arithmetic is not the same: one process pads the shorter row
into a batch of two, where each of two processes runs its row alone (other matrix shapes, other
summation order), and gloo sums the two gradients before the optimizer steps. The token-level
mean is the same (transformers' ``average_tokens_across_devices``): the mean of the two rows'
own means instead would be 1.871 at step 1 against 1.800, 4% off, 400 times the tolerance."""

FIND_ROW = {"prompt": "Grab the good parts you see.", "tree": FIND, "task": "find"}
CLEAN_ROW = {"prompt": "Put the scrap parts you see in the dump.", "tree": CLEAN, "task": "clean"}


def _sft_args(data: Path, out: Path, batch_size: int) -> list[str]:
    return [
        "train",
        "sft",
        "--data",
        str(data),
        "-o",
        str(out),
        "--max-steps",
        "3",
        "--batch-size",
        str(batch_size),
        "--shots",
        "0",
        "--dev-fraction",
        "0",
        "--save-steps",
        "100",
        "--logging-steps",
        "1",
        "--learning-rate",
        "2e-3",
        "--warmup-ratio",
        "0",
        "--lora-dropout",
        "0",  # the same dropout masks cannot be drawn for one row alone and for two together
        "--threads",
        "1",  # per process (two threads were slower on 2 busy cores, see TrainerConfig)
        "--device",
        "cpu",
        "--no-eval",
    ]


def _steps(out: Path) -> list[dict[str, Any]]:
    return [h for h in json.loads((out / "history.json").read_text())["log"] if "loss" in h]


@pytest.mark.slow
def test_sft_under_accelerate_launch_matches_one_process(tmp_path: Path) -> None:
    """Two rows of different lengths: one process with batch 2 against two processes with
    batch 1 each (the same global batch), three optimizer steps."""
    from minions.cli import main

    data = tmp_path / "rows.jsonl"
    data.write_text("".join(json.dumps(r) + "\n" for r in (FIND_ROW, CLEAN_ROW)))
    started = time.perf_counter()
    assert main(_sft_args(data, tmp_path / "one", 2)) == 0  # also converts the base once
    one_seconds = time.perf_counter() - started
    launch = [sys.executable, "-m", "accelerate.commands.launch", "--multi_gpu"]
    launch += ["--num_processes", "2", "--num_machines", "1", "--mixed_precision", "no"]
    launch += ["--dynamo_backend", "no", "--main_process_port", "0", "-m", "minions.cli"]
    env = {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "CUDA_VISIBLE_DEVICES": "",  # CPU processes over gloo even on a machine with GPUs
        "HF_HOME": str(tmp_path / "hf"),  # no accelerate config file of the user's
    }
    started = time.perf_counter()
    proc = subprocess.run(
        [*launch, *_sft_args(data, tmp_path / "two", 1)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    two_seconds = time.perf_counter() - started
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert proc.stdout.count('"output_dir"') == 1  # rank 0 alone prints its summary
    history = json.loads((tmp_path / "two" / "history.json").read_text())
    assert history["processes"] == 2 and (tmp_path / "two" / "adapter.gguf").is_file()
    one, two = _steps(tmp_path / "one"), _steps(tmp_path / "two")
    assert [h["step"] for h in one] == [h["step"] for h in two] == [1, 2, 3]
    worst = 0.0
    for a, b in zip(one, two, strict=True):
        assert a["num_tokens"] == b["num_tokens"]  # the same rows in every step
        for key in ("loss", "grad_norm"):
            assert b[key] == pytest.approx(a[key], rel=SFT_TOLERANCE), (a["step"], key)
            worst = max(worst, abs(b[key] - a[key]) / abs(a[key]))
    assert one[-1]["loss"] < one[0]["loss"]  # it trained
    print(
        f"sft: one process {one_seconds:.1f} s, accelerate launch (2 processes) "
        f"{two_seconds:.1f} s; losses {[h['loss'] for h in one]} vs {[h['loss'] for h in two]}; "
        f"largest relative difference {worst:.1e}"
    )
