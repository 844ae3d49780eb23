"""Hugging Face transformers backend: a model directory, a GGUF file, or a hub model by name.

Decoding is our own loop over the model's KV cache, batched: every sequence of a batch has its
own llguidance matcher, and the tokens a grammar forces are appended without sampling, several
per forward pass — rows of a batch that add different numbers of tokens in one step are padded
on the right and the padding is masked out of attention. This is the backend the trainer
samples from (``generate_batch`` with K prompts gives K trees in one batched loop).

A GGUF file is dequantised by transformers on first use (tens of seconds) and saved as a
transformers directory under :func:`minions.generation.models.cache_dir`, so later loads take
seconds. The KV cache of the prompt's stable part (the system prompt and the shots) is kept in
memory and on disk (:class:`~minions.generation.decoding.prefix_store.PrefixStore`), so a new
process evaluates only the task.
"""

from __future__ import annotations

import hashlib
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ...core.errors import BackendError, ConfigError, MissingDependency
from ..decoding.guidance import GuidanceCache, WrapUp
from ..decoding.prefix import shared_prefix
from ..decoding.prefix_store import PrefixStore, dir_identity, file_identity
from ..decoding.sampler import SequenceDecoder
from ..goals import GoalLibrary
from ..models import ModelRef, cache_dir, resolve_model
from .base import (
    DEFAULT_PARAMS,
    Completion,
    Constraint,
    DecodingParams,
    Prompt,
    check_messages,
    is_messages,
    render_plain,
)


def _import_torch() -> tuple[Any, Any]:
    try:
        import torch
        import transformers
    except ImportError as exc:
        raise MissingDependency("transformers and torch", "hf") from exc
    return torch, transformers


def _converted_dir(gguf: Path) -> Path:
    stat = gguf.stat()
    key = hashlib.sha256(f"{gguf.resolve()}:{stat.st_size}:{stat.st_mtime_ns}".encode())
    return cache_dir() / "hf" / f"{gguf.stem}-{key.hexdigest()[:12]}"


def _load(ref: ModelRef, transformers: Any, dtype: Any, cache: bool) -> tuple[Any, Any]:
    tok, lm = _load_base(ref, transformers, dtype, cache)
    if ref.adapter is not None:
        lm = _apply_adapter(lm, Path(ref.adapter))
    return tok, lm


def _apply_adapter(lm: Any, directory: Path) -> Any:
    """The base with a trained LoRA adapter merged in (peft files, or the adapter's GGUF)."""
    return lora_model(lm, directory).merge_and_unload()


def lora_model(lm: Any, directory: str | Path, *, trainable: bool = False) -> Any:
    """``lm`` wrapped in the peft model of a trained adapter directory, not merged: from its peft
    files, or from its GGUF (``adapter.gguf``, the only weights the shipped adapter carries)."""
    try:
        import peft
    except ImportError as exc:
        raise MissingDependency("peft", "train") from exc
    directory = Path(directory)
    if (directory / "adapter_model.safetensors").is_file():
        return peft.PeftModel.from_pretrained(lm, str(directory), is_trainable=trainable)
    import json

    from .lora import GGUF_FILE, read_lora_gguf

    config = json.loads((directory / "adapter_config.json").read_text())
    n_head = int(lm.config.num_attention_heads)
    n_kv = int(getattr(lm.config, "num_key_value_heads", None) or n_head)
    state, _alpha = read_lora_gguf(directory / GGUF_FILE, n_head=n_head, n_head_kv=n_kv)
    model = peft.get_peft_model(lm, peft.LoraConfig(**_lora_kwargs(config)))
    torch = __import__("torch")
    tensors = {k: torch.from_numpy(v).to(lm.dtype) for k, v in state.items()}
    missing = peft.set_peft_model_state_dict(model, tensors)
    if getattr(missing, "unexpected_keys", None):
        raise BackendError(f"{directory}: adapter weights do not fit the base model")
    if not trainable:
        model.eval()
    return model


def _lora_kwargs(config: dict[str, Any]) -> dict[str, Any]:
    keys = ("r", "lora_alpha", "target_modules", "lora_dropout", "bias", "task_type")
    return {k: config[k] for k in keys if k in config}


def _load_base(ref: ModelRef, transformers: Any, dtype: Any, cache: bool) -> tuple[Any, Any]:
    auto_tok, auto_lm = transformers.AutoTokenizer, transformers.AutoModelForCausalLM
    try:
        if ref.kind == "gguf":
            gguf = Path(ref.path)
            converted = _converted_dir(gguf)
            if cache and (converted / "config.json").is_file():
                return (
                    auto_tok.from_pretrained(converted, local_files_only=True),
                    auto_lm.from_pretrained(converted, local_files_only=True, dtype=dtype),
                )
            tok = auto_tok.from_pretrained(gguf.parent, gguf_file=gguf.name, local_files_only=True)
            lm = auto_lm.from_pretrained(
                gguf.parent, gguf_file=gguf.name, local_files_only=True, dtype=dtype
            )
            if cache:
                _save_converted(tok, lm, converted)
            return tok, lm
        local = ref.kind == "hf_dir"  # a hub model was asked for by name: it may download
        return (
            auto_tok.from_pretrained(ref.path, local_files_only=local),
            auto_lm.from_pretrained(ref.path, local_files_only=local, dtype=dtype),
        )
    except ImportError as exc:
        raise MissingDependency(getattr(exc, "name", None) or "accelerate", "hf") from exc
    except (OSError, ValueError) as exc:
        raise BackendError(f"transformers could not load {ref.path}: {exc}") from exc


def _save_converted(tok: Any, lm: Any, target: Path) -> None:
    """Save the dequantised weights as a plain transformers directory (best effort)."""
    import shutil

    partial = target.with_name(target.name + ".part")
    quantizer = getattr(lm, "hf_quantizer", None)
    try:
        # the weights are dequantised floats; only the GGUF marker forbids saving them
        lm.hf_quantizer = None
        if hasattr(lm.config, "quantization_config"):
            del lm.config.quantization_config
        lm.save_pretrained(partial)
        tok.save_pretrained(partial)
        if not target.exists():
            partial.replace(target)
    except (OSError, ValueError, AttributeError):
        pass  # loading from the GGUF file again next time is slower, not wrong
    finally:
        lm.hf_quantizer = quantizer
        shutil.rmtree(partial, ignore_errors=True)


def load_pretrained(
    model: ModelRef | str = "smollm2-135m", *, dtype: Any = None, cache: bool = True
) -> tuple[Any, Any]:
    """``(tokenizer, model)`` in transformers for a model name or reference, nothing on a device.

    A GGUF file is dequantised (and cached as a transformers directory), so a model trained on
    it sees exactly the weights llama.cpp runs. ``dtype`` defaults to float32.
    """
    torch, transformers = _import_torch()
    ref = model if isinstance(model, ModelRef) else resolve_model(model)
    return _load(ref, transformers, dtype or torch.float32, cache)


class TransformersBackend:
    """A causal LM on transformers, CPU or GPU."""

    name = "hf"
    batched = True
    goal_library: GoalLibrary | None = None
    """A goals-first model's library (:mod:`minions.generation.goals`), set by ``load_backend``."""

    def __init__(
        self,
        model: ModelRef | str = "default",
        *,
        device: str | None = None,
        dtype: str | None = None,
        n_threads: int | None = None,
        cache: bool = True,
        prefix_cache: bool = True,
        prefix_store: PrefixStore | None = None,
        persist_prefix: bool = True,
    ) -> None:
        """``prefix_store``: where the prompt prefixes' KV caches go (default: a
        :class:`PrefixStore` under :func:`minions.generation.models.cache_dir`);
        ``persist_prefix=False`` keeps them in memory only (a hub model is never persisted)."""
        torch, transformers = _import_torch()
        self._torch = torch
        ref = model if isinstance(model, ModelRef) else resolve_model(model)
        self.model = ref.path
        self.prompt_format = ref.prompt_format
        self.sampling_defaults = dict(ref.sampling)
        if device in (None, "auto"):
            device = "cuda" if torch.cuda.is_available() else "cpu"
        if device not in ("cpu", "cuda", "mps") and not str(device).startswith("cuda:"):
            raise ConfigError(f"unknown device {device!r}; valid: cpu, cuda, cuda:N, mps, auto")
        self.device = str(device)
        if n_threads or self.device == "cpu":
            # as for llama.cpp: half the cores; with every core, other processes on the machine
            # make torch's thread pool 3x slower than one thread (measured on 2 shared cores)
            import os

            torch.set_num_threads(n_threads or max(1, (os.cpu_count() or 2) // 2))
        torch_dtype = (
            getattr(torch, dtype)
            if dtype
            else (torch.float32 if self.device == "cpu" else torch.bfloat16)
        )
        started = time.perf_counter()
        self.tokenizer, self.lm = _load(ref, transformers, torch_dtype, cache)
        self.lm.to(self.device)
        self.lm.eval()
        self.load_seconds = time.perf_counter() - started
        self._ref: ModelRef | None = ref
        self._dtype = str(torch_dtype)
        self.prefix_store = (
            (prefix_store or PrefixStore())
            if persist_prefix and prefix_cache and ref.kind in ("gguf", "hf_dir")
            else None
        )
        self._setup(prefix_cache)

    @classmethod
    def from_model(
        cls, model: Any, tokenizer: Any, *, name: str | None = None, prefix_cache: bool = True
    ) -> TransformersBackend:
        """A backend over a model already in memory: a transformers causal LM, or a peft model
        being trained (``peft.get_peft_model(...)``), with its tokenizer. Nothing is loaded or
        moved: the model stays on its device, and a model in training mode is switched to eval
        mode only while a call decodes. The in-memory prefix cache follows the weights (see
        :meth:`invalidate`); nothing goes to the on-disk prefix store, since no file names
        these weights. ``name`` is what :attr:`model` reports (default: the model's
        ``name_or_path``)."""
        torch, _ = _import_torch()
        try:
            first = next(iter(model.parameters()))
        except (AttributeError, StopIteration):
            raise ConfigError(f"{type(model).__name__} is not a model with parameters") from None
        if not callable(tokenizer) or not hasattr(tokenizer, "decode"):
            raise ConfigError(f"{type(tokenizer).__name__} is not a tokenizer")
        self = cls.__new__(cls)
        self._torch = torch
        config = getattr(model, "config", None)
        self.model = name or str(getattr(config, "name_or_path", "") or type(model).__name__)
        self.device = str(first.device)
        self.tokenizer, self.lm = tokenizer, model
        self.load_seconds = 0.0
        self._ref = None
        self._dtype = str(first.dtype)
        self.prefix_store = None
        self._setup(prefix_cache)
        return self

    def _setup(self, prefix_cache: bool) -> None:
        """What every backend derives from its tokenizer and model (``self.tokenizer``,
        ``self.lm``)."""
        out = self.lm.get_output_embeddings()
        self.n_vocab = (
            int(out.weight.shape[0]) if out is not None else int(self.lm.config.vocab_size)
        )
        self._eos = self._end_tokens()
        self._pad = (
            self.tokenizer.pad_token_id
            if self.tokenizer.pad_token_id is not None
            else sorted(self._eos)[0]
        )
        self._guidance: GuidanceCache | None = None
        self.prefix_cache = prefix_cache
        self._prefix: tuple[tuple[int, ...], Any] | None = None
        self._weights = self.weights_version()
        self.prefix_loads = 0
        """Prompt prefixes read back from :attr:`prefix_store` (instead of evaluated)."""
        self._lock = threading.Lock()
        import inspect

        base = getattr(self.lm, "get_base_model", None)  # a peft model forwards **kwargs
        names = set(inspect.signature((base() if callable(base) else self.lm).forward).parameters)
        # transformers 5 renamed past_key_values to cache; older releases only know the first
        self._cache_kw = "cache" if "cache" in names else "past_key_values"
        self._keep_kw = next(
            (k for k in ("logits_to_keep", "num_logits_to_keep") if k in names), None
        )

    def _forward(self, cache: Any, *, keep_last: bool = False, **inputs: Any) -> tuple[Any, Any]:
        kw: dict[str, Any] = {**inputs, "use_cache": True}
        if cache is not None:
            kw[self._cache_kw] = cache
        if keep_last and self._keep_kw:
            kw[self._keep_kw] = 1
        try:
            out = self.lm(**kw)
        except RuntimeError as exc:
            raise BackendError(f"the model failed: {exc}") from exc
        new_cache = getattr(out, "cache", None)
        if new_cache is None:
            new_cache = out.past_key_values
        return out.logits, new_cache

    def _end_tokens(self) -> set[int]:
        ends: set[int] = set()
        for value in (
            self.tokenizer.eos_token_id,
            getattr(self.lm.generation_config, "eos_token_id", None),
        ):
            if isinstance(value, int):
                ends.add(value)
            elif isinstance(value, (list, tuple)):
                ends.update(int(v) for v in value)
        for text in ("<|im_end|>", "<end_of_turn>", "<|eot_id|>", "<|endoftext|>"):
            tid = self.tokenizer.convert_tokens_to_ids(text)
            if isinstance(tid, int) and tid >= 0 and tid != self.tokenizer.unk_token_id:
                ends.add(tid)
        if not ends:
            raise BackendError(f"{self.model}: the tokenizer has no end-of-sequence token")
        return ends

    # ----- prompts -------------------------------------------------------------------------

    @property
    def has_chat_template(self) -> bool:
        return bool(getattr(self.tokenizer, "chat_template", None))

    def render(self, prompt: Prompt) -> str:
        if not is_messages(prompt):
            return str(prompt)
        messages = check_messages(prompt)  # type: ignore[arg-type]
        if not self.has_chat_template:
            return render_plain(messages)
        return str(
            self.tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
        )

    def tokenize(self, prompt: Prompt) -> list[int]:
        text = self.render(prompt)
        templated = is_messages(prompt) and self.has_chat_template
        ids = self.tokenizer(text, add_special_tokens=not templated)["input_ids"]
        return [int(i) for i in ids]

    def guidance(self) -> GuidanceCache:
        if self._guidance is None:
            import llguidance.hf

            self._guidance = GuidanceCache(
                llguidance.hf.from_tokenizer(
                    self.tokenizer, n_vocab=self.n_vocab, eos_token=sorted(self._eos)[0]
                )
            )
        return self._guidance

    # ----- decoding ------------------------------------------------------------------------

    def generate(
        self,
        prompt: Prompt,
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> Completion:
        return self._run([prompt], grammar, [params])[0]

    def generate_batch(
        self,
        prompts: Sequence[Prompt],
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> list[Completion]:
        """One batched loop; prompt ``i`` samples with ``seed + i``."""
        if not prompts:
            return []
        per = [
            replace(params, seed=None if params.seed is None else params.seed + i)
            for i in range(len(prompts))
        ]
        return self._run(list(prompts), grammar, per)

    def _run(
        self, prompts: list[Prompt], grammar: Constraint | None, params: list[DecodingParams]
    ) -> list[Completion]:
        token_lists = [self.tokenize(p) for p in prompts]
        stable = self.stable_prefix(prompts[0], token_lists[0])
        matchers: list[Any] = []
        wraps: list[WrapUp | None] = []
        if grammar is not None:
            cache = self.guidance()
            matchers = [cache.matcher(grammar) for _ in prompts]
            wraps = [
                WrapUp(cache.tokenizer, grammar, p.max_tokens) if grammar.nesting_tags else None
                for p in params
            ]
        with self._lock, self._torch.inference_mode():
            self._follow_weights()
            training = bool(getattr(self.lm, "training", False))
            if training:
                self.lm.eval()  # no dropout while decoding; a trainer's model goes back after
            try:
                return self._decode(token_lists, matchers, wraps, params, stable)
            finally:
                if training:
                    self.lm.train()

    # ----- the weights the prefix cache was computed with ------------------------------------

    def weights_version(self) -> tuple[int, ...]:
        """A fingerprint of the weights: each parameter's storage and in-place version counter.

        It changes when an optimizer step, ``load_state_dict`` or any in-place change touches a
        parameter, and when a parameter or module is replaced (a LoRA adapter added or merged);
        reading it costs a pass over the parameter list, not over the weights.
        """
        return tuple(v for p in self.lm.parameters() for v in (p.data_ptr(), int(p._version)))

    def invalidate(self) -> None:
        """Forget the cached prompt prefix: the weights changed in a way
        :meth:`weights_version` cannot see. Also stops using the on-disk prefix store, whose
        files describe the weights as they were loaded."""
        with self._lock:
            self._prefix = None
            self.prefix_store = None
            self._weights = self.weights_version()

    def _follow_weights(self) -> None:
        """Drop the cached prefix when the weights changed since it was computed."""
        now = self.weights_version()
        if now != self._weights:
            self._prefix = None
            self.prefix_store = None  # its files are the loaded weights', not these
            self._weights = now

    PREFIX_MIN = 32
    """Shortest shared prompt prefix worth keeping in the prefix cache."""

    def stable_prefix(self, prompt: Prompt, tokens: list[int]) -> int:
        """How many of ``tokens`` are the prompt's stable part (every chat message but the
        last, as the template renders them); 0 when there is no store to keep it in."""
        if self.prefix_store is None or not is_messages(prompt) or len(prompt) < 2:
            return 0
        head = self.tokenize(check_messages(prompt)[:-1])  # type: ignore[arg-type]
        n = shared_prefix(head, tokens)
        return n if n >= self.PREFIX_MIN else 0

    def _prefix_key(self, prefix: tuple[int, ...]) -> dict[str, Any]:
        import transformers

        from ... import __version__

        ref = self._ref
        if ref is None:
            raise BackendError("a model from memory has no file to key a stored prefix by")
        model = file_identity(ref.path) if ref.kind == "gguf" else dir_identity(ref.path)
        ids = ",".join(map(str, prefix)).encode()
        return {
            "kind": "hf",
            "model": model,
            "adapter": dir_identity(ref.adapter) if ref.adapter else None,
            "tokens": len(prefix),
            "tokens_sha256": hashlib.sha256(ids).hexdigest(),
            "versions": {
                "minions": __version__,
                "torch": self._torch.__version__,
                "transformers": transformers.__version__,
            },
            "dtype": self._dtype,
        }

    def _load_prefix(self, prefix: tuple[int, ...]) -> Any:
        """The KV cache of ``prefix`` from the store, or None."""
        assert self.prefix_store is not None
        payload = self.prefix_store.load(self._prefix_key(prefix))
        if payload is None:
            return None
        from safetensors import SafetensorError
        from safetensors.torch import load
        from transformers import DynamicCache

        try:
            tensors = load(payload)
            layers = len(tensors) // 2
            cache = DynamicCache()
            for i in range(layers):
                k, v = tensors[f"k{i}"], tensors[f"v{i}"]
                if k.shape[-2] != len(prefix) or v.shape[-2] != len(prefix):
                    raise ValueError(f"layer {i} holds {k.shape[-2]} positions")
                cache.update(k.to(self.device), v.to(self.device), i)
        except (SafetensorError, KeyError, ValueError, RuntimeError):
            # checksummed but not a cache of this model: stale, rebuild it
            self.prefix_store.rebuilt += 1
            self.prefix_store.path(self._prefix_key(prefix)).unlink(missing_ok=True)
            return None
        if layers != int(self.lm.config.num_hidden_layers):
            self.prefix_store.rebuilt += 1
            self.prefix_store.path(self._prefix_key(prefix)).unlink(missing_ok=True)
            return None
        self.prefix_loads += 1
        return cache

    def _save_prefix(self, prefix: tuple[int, ...], cache: Any) -> None:
        assert self.prefix_store is not None
        from safetensors.torch import save

        layers = getattr(cache, "layers", None)
        if layers is not None:
            pairs = [(layer.keys, layer.values) for layer in layers]
        else:  # transformers 4.x
            pairs = list(zip(cache.key_cache, cache.value_cache, strict=True))
        tensors: dict[str, Any] = {}
        for i, (k, v) in enumerate(pairs):
            tensors[f"k{i}"] = k.detach().to("cpu").contiguous()
            tensors[f"v{i}"] = v.detach().to("cpu").contiguous()
        self.prefix_store.save(self._prefix_key(prefix), save(tensors))

    def _prefill(self, prompts: list[list[int]], stable: int = 0) -> tuple[Any, Any, Any]:
        """Run the prompts; return the last logits, the KV cache and the attention mask.

        The prompts' longest common prefix (the system prompt and the shots) is computed once
        and kept: the next call with the same prefix starts from a copy of its KV cache. The
        rows' different suffixes follow it, left-padded, the padding masked out.
        """
        torch = self._torch
        b = len(prompts)
        common = shared_prefix(*prompts)
        common = min(common, min(len(p) for p in prompts) - 1)  # every row keeps a suffix
        cache = None
        if self.prefix_cache and common >= self.PREFIX_MIN:
            common, cache = self._cached_prefix(prompts[0], common, min(stable, common))
            if b > 1:
                cache.batch_repeat_interleave(b)
        else:
            common = 0
        width = max(len(p) for p in prompts) - common
        ids = torch.full((b, width), self._pad, dtype=torch.long)
        attn = torch.zeros((b, common + width), dtype=torch.long)
        attn[:, :common] = 1
        for i, p in enumerate(prompts):
            suffix = p[common:]
            ids[i, width - len(suffix) :] = torch.tensor(suffix, dtype=torch.long)
            attn[i, common + width - len(suffix) :] = 1
        pos = (attn.cumsum(-1) - 1).clamp(min=0)[:, common:]
        ids, attn, pos = ids.to(self.device), attn.to(self.device), pos.to(self.device)
        logits, cache = self._forward(
            cache, keep_last=True, input_ids=ids, attention_mask=attn, position_ids=pos
        )
        return logits, cache, attn

    def _cached_prefix(self, prompt: list[int], common: int, stable: int = 0) -> tuple[int, Any]:
        """A copy of the KV cache of ``prompt[:n]`` for the longest usable ``n <= common``.

        In memory the longest shared prefix is kept; when the memory has none, the first
        ``stable`` tokens (the system prompt and the shots) come from the prefix store, or are
        evaluated and written there.
        """
        import copy

        if self._prefix is not None:
            key, stored = self._prefix
            shared = shared_prefix(key, prompt[:common])
            if shared >= self.PREFIX_MIN:
                if shared < len(key):
                    stored.crop(shared - len(key))  # negative: drop that many (any version)
                    self._prefix = (key[:shared], stored)
                return shared, copy.deepcopy(stored)
        if self.prefix_store is not None and stable >= self.PREFIX_MIN:
            key = tuple(prompt[:stable])
            loaded = self._load_prefix(key)
            if loaded is None:
                loaded = self._evaluate(key)
                self._save_prefix(key, loaded)
            self._prefix = (key, loaded)
            return stable, copy.deepcopy(loaded)
        key = tuple(prompt[:common])
        stored = self._evaluate(key)
        self._prefix = (key, stored)
        return common, copy.deepcopy(stored)

    def _evaluate(self, key: tuple[int, ...]) -> Any:
        """The KV cache of the tokens ``key`` from scratch."""
        torch = self._torch
        common = len(key)
        ids = torch.tensor([list(key)], dtype=torch.long, device=self.device)
        pos = torch.arange(common, device=self.device).unsqueeze(0)
        _, stored = self._forward(
            None,
            keep_last=True,
            input_ids=ids,
            attention_mask=torch.ones_like(ids),
            position_ids=pos,
        )
        return stored

    def _decode(
        self,
        prompts: list[list[int]],
        matchers: list[Any],
        wraps: list[WrapUp | None],
        params: list[DecodingParams],
        stable: int = 0,
    ) -> list[Completion]:
        torch = self._torch
        started = time.perf_counter()
        b = len(prompts)
        logits, past, attn = self._prefill(prompts, stable)
        last = logits[:, -1, :].float().cpu().numpy()
        prefill = time.perf_counter() - started
        lengths = [len(p) for p in prompts]
        rows = [
            SequenceDecoder(
                params[i],
                n_vocab=self.n_vocab,
                is_end=self._eos.__contains__,
                matcher=matchers[i] if matchers else None,
                wrap=wraps[i] if wraps else None,
            )
            for i in range(b)
        ]
        forward = 0.0
        while True:
            new = [row.step(last[i]) for i, row in enumerate(rows)]
            k = max(len(s) for s in new)
            if k == 0:
                break
            step_ids = torch.full((b, k), self._pad, dtype=torch.long)
            step_mask = torch.zeros((b, k), dtype=torch.long)
            step_pos = torch.zeros((b, k), dtype=torch.long)
            for i, s in enumerate(new):
                if s:
                    step_ids[i, : len(s)] = torch.tensor(s, dtype=torch.long)
                    step_mask[i, : len(s)] = 1
                step_pos[i] = torch.arange(lengths[i], lengths[i] + k)
                lengths[i] += len(s)
            attn = torch.cat([attn, step_mask.to(self.device)], dim=1)
            tick = time.perf_counter()
            logits, past = self._forward(
                past,
                input_ids=step_ids.to(self.device),
                attention_mask=attn,
                position_ids=step_pos.to(self.device),
            )
            index = torch.tensor([max(0, len(s) - 1) for s in new], device=logits.device)
            last = logits[torch.arange(b, device=logits.device), index].float().cpu().numpy()
            forward += time.perf_counter() - tick
        seconds = time.perf_counter() - started
        results = []
        for i, row in enumerate(rows):
            out = row.out
            text = self.tokenizer.decode(out, skip_special_tokens=False) if out else ""
            results.append(
                Completion(
                    text=text,
                    tokens_generated=len(out),
                    tokens_forced=row.forced,
                    seconds=seconds,
                    finish_reason=row.finish or "length",
                    constrained=bool(matchers),
                    prompt_tokens=len(prompts[i]),
                    tokens_sampled=row.sampled,
                    prefill_seconds=prefill,
                    mask_seconds=row.mask_seconds,
                    forward_seconds=forward,
                    mask_compute_seconds=row.mask_compute_seconds,
                    forced_lookup_seconds=row.forced_seconds,
                    token_ids=tuple(out),
                    sampled=tuple(row.sampled_flags),
                )
            )
        return results
