"""llama.cpp backend (llama-cpp-python): GGUF models, the model's chat template, and two
grammar engines.

* ``engine="llguidance"`` (default): our own decoding loop. llguidance computes the token mask
  for each sampled token, and the tokens the grammar forces (closing tags, the rest of a
  primitive's name once its prefix is unique) are appended without sampling and evaluated in
  the same ``llama_decode`` batch as the token sampled before them.
* ``engine="gbnf"``: llama.cpp's own GBNF sampler through ``create_completion`` (the baseline;
  it checks the grammar against the whole vocabulary at every step).

The context is reused between calls: a prompt that shares a prefix with the previous one (the
system prompt and the shots) only evaluates its new tokens. That prefix's evaluated state (the
KV cells of the sequence) is also kept on disk (:class:`~minions.generation.decoding.prefix_store.
PrefixStore`), so a new process reads it back instead of evaluating ~700 prompt tokens again.
One call runs at a time (a lock), so a server can share one backend between threads.
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Sequence
from contextlib import AbstractContextManager, nullcontext
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ...core.errors import BackendError, ConfigError, MissingDependency
from ..decoding.background import Job
from ..decoding.cores import FreeCores, ThreadShare
from ..decoding.guidance import GuidanceCache, WrapUp, check_gbnf
from ..decoding.prefix import shared_prefix
from ..decoding.prefix_store import PrefixStore, file_identity
from ..decoding.sampler import SequenceDecoder
from ..gguf_check import check_llama_files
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

if TYPE_CHECKING:
    from ..goals import GoalLibrary
    from .llamacpp_batch import BatchedLlama

Engine = Literal["llguidance", "gbnf"]

ENGINES: tuple[Engine, ...] = ("llguidance", "gbnf")


def _import_llama_cpp() -> Any:
    try:
        import llama_cpp
    except ImportError as exc:
        raise MissingDependency("llama-cpp-python", "llama") from exc
    return llama_cpp


class LlamaCppBackend:
    """A GGUF model on llama.cpp. ``generate`` takes chat messages or a raw prompt."""

    name = "llama"
    batched = False
    goal_library: GoalLibrary | None = None
    """A goals-first model's library (:mod:`minions.generation.goals`), set by ``load_backend``."""

    def __init__(
        self,
        model_path: str,
        *,
        n_ctx: int = 4096,
        n_threads: int | None = None,
        n_threads_batch: int | None = None,
        n_gpu_layers: int = 0,
        engine: Engine = "llguidance",
        n_batch: int = 512,
        lora_path: str | None = None,
        prompt_format: str | None = None,
        sampling: tuple[tuple[str, float], ...] = (),
        verbose: bool = False,
        prefix_store: PrefixStore | None = None,
        persist_prefix: bool = True,
        thread_share: ThreadShare | None = None,
    ) -> None:
        """``prefix_store``: where the evaluated prompt prefixes go (default: a :class:`PrefixStore`
        under :func:`minions.generation.models.cache_dir`); ``persist_prefix=False`` keeps them in
        memory only. ``thread_share``: the cores this backend shares with the other decoders of
        its process (the server's ``--decoders``); the threads are then counted before every
        forward pass, and ``n_threads`` must be left out."""
        if engine not in ENGINES:
            raise ConfigError(
                f"unknown llama.cpp grammar engine {engine!r}; valid: {', '.join(ENGINES)}"
            )
        llama_cpp = _import_llama_cpp()
        self._lc = llama_cpp
        self.model = str(model_path)
        self.lora_path = lora_path
        self.prompt_format = prompt_format
        self.sampling_defaults = dict(sampling)
        """Decoding defaults of a trained model (``TreeGenerator`` starts from them)."""
        """The prompt format the model was trained on (a trained adapter's), else None."""
        self.engine: Engine = engine
        # Decoding (one sampled token plus the forced ones) runs on the cores that other
        # processes leave free, counted again before every tree (:mod:`..decoding.cores`): on two
        # idle cores two threads decode ~1.5x faster than one, and with one core busy elsewhere
        # llama.cpp's spinning thread barrier makes two threads ~2x slower than one. A given
        # ``n_threads`` is kept as it is. Long prompt batches get ``n_threads_batch`` threads
        # when given, switched around the prompt's evaluation; by default the same count.
        # With a ``thread_share`` the free cores are split among the decoders decoding at that
        # moment, asked again before every forward pass.
        if thread_share is not None and n_threads:
            raise ConfigError("thread_share counts the threads itself: leave n_threads out")
        free = FreeCores() if not n_threads else None  # 0 or None: counted
        self.free_cores = free
        self.thread_share = thread_share
        threads = free.free() if free is not None else int(n_threads or 1)
        self._free = threads
        self.n_threads = threads
        self.n_threads_batch = n_threads_batch
        self.n_threads_prompt = n_threads_batch or threads
        started = time.perf_counter()
        # llama.cpp trusts a GGUF header: a truncated adapter crashes the process (see
        # :mod:`..gguf_check`), so the files are checked first, with an error naming what is wrong
        check_llama_files(self.model, lora_path)
        try:
            self.llm = llama_cpp.Llama(
                model_path=self.model,
                n_ctx=n_ctx,
                n_batch=n_batch,
                n_threads=threads,
                n_threads_batch=threads,
                n_gpu_layers=n_gpu_layers,
                verbose=verbose,
                seed=0,
                **({"lora_path": lora_path} if lora_path else {}),
            )
        except (ValueError, RuntimeError) as exc:
            raise BackendError(f"llama.cpp could not load {self.model}: {exc}") from exc
        if lora_path and not getattr(self.llm, "_lora_adapter", None):
            # llama-cpp-python tests the adapter pointer against None, and a failed load returns
            # a NULL pointer, which is not None: decoding through it would crash the process
            self.llm._lora_adapter = None
            self.llm.close()
            raise BackendError(
                f"llama.cpp could not load the LoRA adapter {lora_path} over {self.model} "
                "(verbose=True shows its reason)"
            )
        self.load_seconds = time.perf_counter() - started
        self.n_ctx = n_ctx
        self.n_vocab = int(self.llm.n_vocab())
        self._vocab = self.llm._model.vocab
        self._lock = threading.Lock()
        self._guidance: GuidanceCache | None = None
        self._guidance_lock = threading.Lock()
        self._guidance_job: Job[Any] | None = (
            Job(self._llg_tokenizer, name="minions-vocab") if engine == "llguidance" else None
        )
        self._formatter = self._chat_formatter()
        self.prefix_store = (prefix_store or PrefixStore()) if persist_prefix else None
        self.prefix_loads = 0
        """Prompt prefixes read back from :attr:`prefix_store` (instead of evaluated)."""

    # ----- prompts -------------------------------------------------------------------------

    def _special_text(self, token: int) -> str:
        if token < 0:
            return ""
        return bytes(self.llm.detokenize([token], special=True)).decode("utf-8", "replace")

    def _chat_formatter(self) -> Any:
        template = self.llm.metadata.get("tokenizer.chat_template")
        if not template:
            return None
        from llama_cpp.llama_chat_format import Jinja2ChatFormatter

        return Jinja2ChatFormatter(
            template=template,
            eos_token=self._special_text(self.llm.token_eos()),
            bos_token=self._special_text(self.llm.token_bos()),
            add_generation_prompt=True,
        )

    @property
    def has_chat_template(self) -> bool:
        return self._formatter is not None

    def render(self, prompt: Prompt) -> str:
        """The text the model reads: chat messages through the model's own template."""
        if not is_messages(prompt):
            return str(prompt)
        messages = check_messages(prompt)  # type: ignore[arg-type]
        if self._formatter is None:
            return render_plain(messages)  # a base model without a template
        return str(self._formatter(messages=messages).prompt)

    def tokenize(self, prompt: Prompt) -> list[int]:
        text = self.render(prompt)
        tokens = list(self.llm.tokenize(text.encode("utf-8"), add_bos=True, special=True))
        bos = self.llm.token_bos()
        if len(tokens) > 1 and tokens[0] == bos and tokens[1] == bos:
            tokens = tokens[1:]  # the template wrote the BOS itself
        return tokens

    # ----- decoding ------------------------------------------------------------------------

    def guidance(self) -> GuidanceCache:
        """llguidance's view of this model's vocabulary (built once, in the background from
        the end of ``__init__``, so that it overlaps the first prompt's evaluation)."""
        with self._guidance_lock:
            if self._guidance is None:
                job, self._guidance_job = self._guidance_job, None
                self._guidance = GuidanceCache(
                    job.result() if job is not None else self._llg_tokenizer()
                )
        return self._guidance

    def _llg_tokenizer(self) -> Any:
        """An ``llguidance.LLTokenizer`` over this vocabulary: every token's bytes, control
        tokens marked with a leading 0xFF byte (llguidance's convention for special tokens), and
        llama.cpp's own tokenizer for the forced text (``llguidance.llamacpp`` does the same with
        a deprecated per-token call that costs twice as much)."""
        from llguidance import LLTokenizer

        lc, vocab = self._lc, self._vocab
        size = 1 << 14
        buf = ctypes.create_string_buffer(size + 1)
        control, user = lc.LLAMA_TOKEN_ATTR_CONTROL, lc.LLAMA_TOKEN_ATTR_USER_DEFINED
        tokens: list[bytes] = []
        for token in range(int(lc.llama_vocab_n_tokens(vocab))):
            n = lc.llama_token_to_piece(vocab, token, buf, size, 0, True)
            if n < 0:
                raise BackendError(f"llama.cpp could not write token {token} of {self.model}")
            piece: bytes = buf[:n]  # type: ignore[assignment]  # a char array slices to bytes
            attr = lc.llama_vocab_get_attr(vocab, token)
            if attr & control or (attr & user and piece.startswith(b"<") and piece.endswith(b">")):
                piece = b"\xff" + piece
            tokens.append(piece)
        tokenize = ctypes.cast(lc.llama_cpp._lib.llama_tokenize, ctypes.c_void_p).value
        return LLTokenizer.from_llamacpp(  # type: ignore[attr-defined]
            tokens=tokens,
            vocab_ptr=vocab,
            tokenize_fptr=tokenize,
            eos_token=lc.llama_vocab_eos(vocab),
            slices=None,
        )

    def _logits(self) -> np.ndarray[Any, np.dtype[np.float32]]:
        ptr = self._lc.llama_get_logits_ith(self.llm._ctx.ctx, -1)
        return np.ctypeslib.as_array(ptr, shape=(self.n_vocab,))

    def is_end(self, token: int) -> bool:
        """True for the model's end-of-generation tokens."""
        return bool(self._lc.llama_vocab_is_eog(self._vocab, token))

    def detokenize(self, tokens: Sequence[int]) -> str:
        """The text of ``tokens`` (UTF-8, invalid bytes replaced)."""
        return bytes(self.llm.detokenize(list(tokens))).decode("utf-8", "replace") if tokens else ""

    @property
    def llama_cpp(self) -> Any:
        """The ``llama_cpp`` module: its C API for a caller that runs a context of its own."""
        return self._lc

    def new_context(self, *, n_ctx: int, n_seq_max: int = 1, unified: bool = False) -> Any:
        """A second llama.cpp context over this backend's weights, with its settings (threads,
        attention, KV types, RoPE, so that logits match its own context), ``n_seq_max``
        sequences in ``n_ctx`` cells and one KV stream per sequence unless ``unified``. The
        caller frees it with ``llama_cpp.llama_free``."""
        own = self.llm.context_params
        params = type(own).from_buffer_copy(own)
        params.n_ctx = n_ctx
        params.n_batch = 512
        params.n_ubatch = 512
        params.n_seq_max = n_seq_max
        params.kv_unified = unified
        ctx = self._lc.llama_init_from_model(self.llm._model.model, params)
        if not ctx:
            raise BackendError(
                f"llama.cpp could not create a context of {n_seq_max} sequences in {n_ctx} cells"
            )
        adapter = getattr(self.llm, "_lora_adapter", None)
        if adapter is not None:  # llama.cpp applies a LoRA adapter per context, not per model
            import ctypes

            adapters = (self._lc.llama_adapter_lora_p_ctypes * 1)(adapter)
            scales = (ctypes.c_float * 1)(float(self.llm.lora_scale))
            if self._lc.llama_set_adapters_lora(ctx, adapters, 1, scales):
                self._lc.llama_free(ctx)
                raise BackendError(f"llama.cpp could not apply {self.lora_path} to a new context")
        return ctx

    def batching(self, *, max_batch: int = 16, seq_ctx: int = 1536) -> BatchedLlama:
        """This backend with a ``generate_batch`` that decodes up to ``max_batch`` prompts
        together, one llama.cpp sequence each (see :mod:`.llamacpp_batch`); ``generate`` stays
        this backend's own."""
        from .llamacpp_batch import BatchedLlama

        return BatchedLlama(self, max_batch=max_batch, seq_ctx=seq_ctx)

    PROMPT_BATCH = 64
    """Prompt suffixes at least this long are evaluated with ``n_threads_prompt`` threads."""

    PREFIX_MIN = 32
    """Shortest stable prompt prefix worth keeping on disk."""

    def stable_prefix(self, prompt: Prompt, tokens: list[int]) -> int:
        """How many of ``tokens`` are the prompt's stable part: every chat message but the last
        (the system prompt and the shots), as the model's template renders them."""
        if not is_messages(prompt) or len(prompt) < 2:
            return 0
        head = self.tokenize(check_messages(prompt)[:-1])  # type: ignore[arg-type]
        n = min(shared_prefix(head, tokens), len(tokens) - 1)
        return n if n >= self.PREFIX_MIN else 0

    def _prefix_key(self, prefix: list[int]) -> dict[str, Any]:
        import hashlib

        from ... import __version__

        params = self.llm.context_params
        ids = np.asarray(prefix, dtype=np.int64).tobytes()
        return {
            "kind": "llama",
            "model": file_identity(self.model),
            # an adapter changes every layer's KV: its file is part of the key
            "adapter": file_identity(self.lora_path) if self.lora_path else None,
            "tokens": len(prefix),
            "tokens_sha256": hashlib.sha256(ids).hexdigest(),
            "versions": {"minions": __version__, "llama_cpp": self._lc.__version__},
            "context": {
                "n_ctx": self.n_ctx,
                "type_k": int(params.type_k),
                "type_v": int(params.type_v),
                "flash_attn": int(getattr(params, "flash_attn_type", 0)),
            },
        }

    def _truncate(self, keep: int) -> int:
        """Keep the context's first ``keep`` tokens (or none); the number kept."""
        llm = self.llm
        if keep > 0 and llm._ctx.kv_cache_seq_rm(-1, keep, -1):
            llm.n_tokens = keep
            return keep
        llm.reset()
        return 0

    def _load_prefix(self, prefix: list[int]) -> bool:
        """Restore ``prefix``'s evaluated state from the store; False when absent or unusable."""
        assert self.prefix_store is not None
        key = self._prefix_key(prefix)
        payload = self.prefix_store.load(key)
        if payload is None:
            return False
        llm, lc = self.llm, self._lc
        self._truncate(0)
        llm._ctx.kv_cache_seq_rm(-1, 0, -1)
        buf = (ctypes.c_uint8 * len(payload)).from_buffer_copy(payload)
        if lc.llama_state_seq_set_data(llm._ctx.ctx, buf, len(payload), 0) != len(payload):
            # checksummed but not a state this llama.cpp reads: stale, rebuild it
            self.prefix_store.rebuilt += 1
            self.prefix_store.path(key).unlink(missing_ok=True)
            self._truncate(0)
            llm._ctx.kv_cache_seq_rm(-1, 0, -1)
            return False
        llm.input_ids[: len(prefix)] = prefix
        llm.n_tokens = len(prefix)
        llm._requires_eval = True  # the logits are not part of the state
        self.prefix_loads += 1
        return True

    def _save_prefix(self, prefix: list[int]) -> None:
        """Write the context (which holds exactly ``prefix``) to the store, best effort."""
        assert self.prefix_store is not None
        llm, lc = self.llm, self._lc
        size = int(lc.llama_state_seq_get_size(llm._ctx.ctx, 0))
        buf = (ctypes.c_uint8 * size)()
        n = int(lc.llama_state_seq_get_data(llm._ctx.ctx, buf, size, 0))
        if 0 < n <= size:
            self.prefix_store.save(self._prefix_key(prefix), bytes(buf[:n]))

    def _feed_prompt(self, tokens: list[int], stable: int = 0) -> None:
        """Evaluate ``tokens``, reusing the context's longest common prefix.

        When the context lacks the first ``stable`` tokens (a new process, another prompt),
        they come from the prefix store, or are evaluated and written there.
        """
        llm = self.llm
        cached = list(llm.input_ids[: llm.n_tokens])
        common = min(
            shared_prefix(cached, tokens), len(tokens) - 1
        )  # re-evaluate at least one token for fresh logits
        stable = min(stable, len(tokens) - 1)
        if self.prefix_store is not None and stable >= self.PREFIX_MIN and common < stable:
            if self._load_prefix(tokens[:stable]):
                common = stable
            else:
                common = self._truncate(common)
                self._eval_prompt(tokens[common:stable])
                self._save_prefix(tokens[:stable])
                common = stable
        else:
            common = self._truncate(common)
        self._eval_prompt(tokens[common:])

    def _pick_threads(self) -> None:
        """With no fixed ``n_threads``: decode this tree on the cores free right now (split
        with the decoders decoding beside it, with a ``thread_share``)."""
        if self.free_cores is None:
            return
        self._free = self.free_cores.free()
        self._set_threads(self._free)

    def _share_threads(self) -> None:
        """Before a forward pass: this decoder's part of the free cores now."""
        self._set_threads(self._free)

    def _set_threads(self, free: int) -> None:
        share = self.thread_share
        threads = share.threads(free) if share is not None else free
        if threads != self.n_threads:
            self.n_threads = threads
            self.n_threads_prompt = self.n_threads_batch or threads
            self._lc.llama_set_n_threads(self.llm._ctx.ctx, threads, threads)

    def _sharing(self) -> AbstractContextManager[None]:
        """Counted among the decoders of the ``thread_share`` while a tree is decoded."""
        share = self.thread_share
        return share.decoding() if share is not None else nullcontext()

    def _eval_prompt(self, rest: list[int]) -> None:
        llm = self.llm
        if len(rest) >= self.PROMPT_BATCH and self.n_threads_prompt != self.n_threads:
            self._lc.llama_set_n_threads(llm._ctx.ctx, self.n_threads, self.n_threads_prompt)
            try:
                llm.eval(rest)
            finally:
                self._lc.llama_set_n_threads(llm._ctx.ctx, self.n_threads, self.n_threads)
        else:
            llm.eval(rest)

    def generate(
        self,
        prompt: Prompt,
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> Completion:
        tokens = self.tokenize(prompt)
        if len(tokens) >= self.n_ctx:
            raise BackendError(
                f"the prompt has {len(tokens)} tokens; the context holds "
                f"{self.n_ctx} (pass a larger n_ctx)"
            )
        max_tokens = min(params.max_tokens, self.n_ctx - len(tokens))
        stable = self.stable_prefix(prompt, tokens) if self.prefix_store is not None else 0
        if grammar is not None and self.engine == "gbnf":
            return self._generate_gbnf(tokens, grammar, params, max_tokens, stable)
        matcher = self.guidance().matcher(grammar) if grammar is not None else None
        wrap = (
            WrapUp(self.guidance().tokenizer, grammar, max_tokens)
            if grammar is not None and grammar.nesting_tags
            else None
        )
        with self._lock, self._sharing():
            return self._decode(tokens, matcher, params, max_tokens, wrap, stable)

    def generate_batch(
        self,
        prompts: Sequence[Prompt],
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> list[Completion]:
        """One prompt after another (one llama.cpp context); prompt ``i`` uses ``seed + i``."""
        out = []
        for i, prompt in enumerate(prompts):
            seed = None if params.seed is None else params.seed + i
            out.append(self.generate(prompt, grammar=grammar, params=_with_seed(params, seed)))
        return out

    def _decode(
        self,
        tokens: list[int],
        matcher: Any,
        params: DecodingParams,
        max_tokens: int,
        wrap: WrapUp | None = None,
        stable: int = 0,
    ) -> Completion:
        started = time.perf_counter()
        decoder = SequenceDecoder(
            params,
            n_vocab=self.n_vocab,
            is_end=self.is_end,
            matcher=matcher,
            wrap=wrap,
            max_tokens=max_tokens,
        )
        self._pick_threads()
        self._feed_prompt(tokens, stable)
        prefill = time.perf_counter() - started
        forward = 0.0
        clock = time.perf_counter
        share = self._share_threads if self.thread_share is not None else None
        while new := decoder.step(self._logits()):
            if share is not None:  # decoders sharing the cores: this pass's thread count
                share()
            tick = clock()
            self.llm.eval(new)
            forward += clock() - tick
        out = decoder.out
        text = bytes(self.llm.detokenize(out)).decode("utf-8", "replace") if out else ""
        return Completion(
            text=text,
            tokens_generated=len(out),
            tokens_forced=decoder.forced,
            seconds=time.perf_counter() - started,
            finish_reason=decoder.finish or "length",
            constrained=matcher is not None,
            prompt_tokens=len(tokens),
            tokens_sampled=decoder.sampled,
            prefill_seconds=prefill,
            mask_seconds=decoder.mask_seconds,
            forward_seconds=forward,
            mask_compute_seconds=decoder.mask_compute_seconds,
            forced_lookup_seconds=decoder.forced_seconds,
        )

    def _generate_gbnf(
        self,
        tokens: list[int],
        grammar: Constraint,
        params: DecodingParams,
        max_tokens: int,
        stable: int = 0,
    ) -> Completion:
        if not grammar.gbnf:
            raise ConfigError("the gbnf engine needs a GBNF grammar (Constraint.gbnf)")
        check_gbnf(grammar.gbnf)  # a bad grammar can crash llama.cpp: check it first
        from llama_cpp.llama_grammar import LlamaGrammar

        compiled = LlamaGrammar.from_string(grammar.gbnf, verbose=False)
        return self.native_completion(tokens, params, max_tokens, compiled, stable=stable)

    def native_completion(
        self,
        tokens: list[int],
        params: DecodingParams,
        max_tokens: int,
        grammar: Any = None,
        *,
        stable: int = 0,
    ) -> Completion:
        """Decode with llama.cpp's own sampler (``create_completion``), under a ``LlamaGrammar``
        or free: the baseline the benchmarks compare our loop with.

        The prompt is evaluated first by :meth:`_feed_prompt` (so ``prefill_seconds`` is the
        same as in our loop); llama.cpp's penalty counts its last ``repeat_last_n`` = 64
        tokens, which ``params.repetition_last_n`` must match for an equal policy.
        """
        with self._lock, self._sharing():
            started = time.perf_counter()
            self._pick_threads()
            self._feed_prompt(tokens, stable)
            prefill = time.perf_counter() - started
            result: Any = self.llm.create_completion(
                prompt=tokens,
                max_tokens=max_tokens,
                temperature=params.temperature,
                top_p=params.top_p,
                top_k=params.top_k,
                min_p=0.0,
                repeat_penalty=params.repetition_penalty,
                seed=params.seed if params.seed is not None else -1,
                grammar=grammar,
            )
            seconds = time.perf_counter() - started
        choice = result["choices"][0]
        n = int(result["usage"]["completion_tokens"])
        finish: Literal["stop", "length"] = (
            "length" if choice.get("finish_reason") == "length" else "stop"
        )
        return Completion(
            text=choice["text"],
            tokens_generated=n,
            tokens_forced=0,
            seconds=seconds,
            finish_reason=finish,
            constrained=grammar is not None,
            prompt_tokens=len(tokens),
            tokens_sampled=n + (finish == "stop"),  # the end token was sampled, not returned
            prefill_seconds=prefill,
        )


def _with_seed(params: DecodingParams, seed: int | None) -> DecodingParams:
    from dataclasses import replace

    return replace(params, seed=seed)
