"""outlines as a baseline for ``minions bench decode``: its CFG type, fed our compiled Lark grammar.

outlines (``pip install outlines``, the ``outlines`` extra) constrains transformers' own
``generate`` with a logits processor; for a context-free grammar its default backend is
llguidance, given the grammar text as is, so the grammar of ``minions grammar compile --format
lark`` works unchanged. Here it runs on the very model object of our transformers backend (the
embedded GGUF dequantised by transformers), with the benchmark's policy: greedy, the repetition
penalty over the last ``repetition_last_n`` tokens of the completion (a small logits processor in
front of outlines' own), the same token budget, stop at the end token.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

from ..core.errors import MissingDependency
from ..generation.backends.base import Completion, DecodingParams, FinishReason


def outlines_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("outlines") is not None


class OutlinesBaseline:
    """Grammar-constrained generation by outlines on ``backend``'s transformers model."""

    name = "outlines"

    def __init__(self, backend: Any, lark: str) -> None:
        try:
            import outlines
            from outlines.processors.base_logits_processor import OutlinesLogitsProcessor
        except ImportError as exc:
            raise MissingDependency("outlines", "outlines") from exc
        import torch

        self._torch = torch
        self.backend = backend
        self.model = outlines.from_transformers(backend.lm, backend.tokenizer)
        # outlines' own CFG processor (llguidance backend), built by outlines from the grammar
        generator: Any = outlines.Generator(self.model, outlines.types.CFG(lark))
        self.grammar = generator.logits_processor
        self._chat = outlines.inputs.Chat
        ends = sorted(backend._eos)
        self._ends = ends

        class _Policy(OutlinesLogitsProcessor):  # type: ignore[misc]
            """The repetition penalty of the policy, then outlines' grammar mask; timed."""

            def __init__(self, inner: Any) -> None:
                super().__init__("torch")
                self.inner = inner
                self.reset_counts(DecodingParams())

            def reset_counts(self, params: DecodingParams) -> None:
                self.params = params
                self.prompt_len = -1
                self.steps = 0
                self.mask_seconds = 0.0
                self.first_call = 0.0

            def reset(self) -> None:
                self.inner.reset()

            def process_logits(self, input_ids: Any, logits: Any) -> Any:
                if self.prompt_len < 0:
                    self.prompt_len = int(input_ids.shape[1])
                    self.first_call = time.perf_counter()
                self.steps += 1
                out = input_ids[:, self.prompt_len :]
                pen = self.params.repetition_penalty
                if pen != 1.0 and out.shape[1]:
                    last_n = self.params.repetition_last_n
                    recent = out[:, -last_n:] if last_n else out
                    score = torch.gather(logits, 1, recent)
                    score = torch.where(score > 0, score / pen, score * pen)
                    logits = logits.scatter(1, recent, score)
                started = time.perf_counter()
                logits = self.inner.process_logits(input_ids, logits)
                self.mask_seconds += time.perf_counter() - started
                return logits

        self._policy = _Policy(self.grammar)

    def generate(self, messages: list[dict[str, str]], params: DecodingParams) -> Completion:
        """One tree for chat ``messages`` (outlines applies the model's chat template)."""
        if params.temperature != 0:
            raise ValueError("the outlines baseline is greedy (temperature 0) only")
        policy = self._policy
        policy.reset()
        policy.reset_counts(params)
        started = time.perf_counter()
        with self._torch.inference_mode(), warnings.catch_warnings():
            # llguidance.torch (outlines' mask) uses torch.jit.script, deprecated in torch 2.1x
            warnings.filterwarnings("ignore", "`torch.jit", DeprecationWarning)
            text = self.model.generate(
                self._chat(messages),
                output_type=policy,
                max_new_tokens=params.max_tokens,
                do_sample=False,
                temperature=None,
                top_p=None,
                top_k=None,
                repetition_penalty=1.0,
                eos_token_id=self._ends,
                pad_token_id=self._ends[0],
            )
        seconds = time.perf_counter() - started
        steps = policy.steps
        finish: FinishReason = "length" if steps >= params.max_tokens else "stop"
        generated = steps if finish == "length" else max(0, steps - 1)
        return Completion(
            text=str(text),
            tokens_generated=generated,
            tokens_forced=0,
            seconds=seconds,
            finish_reason=finish,
            constrained=True,
            prompt_tokens=max(0, policy.prompt_len),
            tokens_sampled=steps,
            prefill_seconds=(policy.first_call - started) if steps else seconds,
            mask_seconds=policy.mask_seconds,
        )
