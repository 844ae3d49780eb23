"""LLM backends behind one small protocol.

=========  ===========================================================================
``llama``  llama.cpp (llama-cpp-python): GGUF files; llguidance (default) or GBNF engine
``hf``     Hugging Face transformers: a model directory or a GGUF file, CPU or GPU, batched
``openai`` any OpenAI-compatible HTTP server (llama.cpp server, vLLM, Ollama, OpenAI)
=========  ===========================================================================

``load_backend(name, model, **kw)`` builds one; the backend modules import their heavy
dependencies only when loaded.
"""

from __future__ import annotations

from typing import Any

from ...core.errors import ConfigError
from .base import DEFAULT_PARAMS as DEFAULT_PARAMS
from .base import Backend as Backend
from .base import Completion as Completion
from .base import Constraint as Constraint
from .base import DecodingParams as DecodingParams
from .base import FinishReason as FinishReason
from .base import Message as Message
from .base import Prompt as Prompt

BACKENDS = ("llama", "hf", "openai")
"""Valid backend names (``load_backend`` also takes the aliases in :data:`ALIASES`)."""

ALIASES = {
    "llamacpp": "llama",
    "llama.cpp": "llama",
    "llama-cpp": "llama",
    "transformers": "hf",
    "openai-compatible": "openai",
    "http": "openai",
}


def backend_name(name: str) -> str:
    """The canonical backend name, or :class:`ConfigError` listing the valid ones."""
    canonical = ALIASES.get(name, name)
    if canonical not in BACKENDS:
        raise ConfigError(f"unknown backend {name!r}; valid: {', '.join(BACKENDS)}")
    return canonical


def load_backend(name: str = "llama", model: str = "default", **kw: Any) -> Backend:
    """Load a backend by name with a model (see :mod:`minions.generation.models` for model names).

    Keyword arguments go to the backend's constructor: for ``llama`` ``n_ctx``, ``n_threads``,
    ``n_gpu_layers``, ``engine``, and ``merge`` (a trained adapter merged into its base once
    and cached: None, the default, for the shipped models only; see :func:`llama_weights`);
    for ``hf`` ``device``, ``dtype``; for ``openai`` ``base_url``, ``api_key``,
    ``grammar_mode``, ``timeout``.
    """
    canonical = backend_name(name)
    if canonical == "openai":
        from .openai_compat import OpenAICompatBackend

        backend: Backend = OpenAICompatBackend(model=model, **kw)
        return backend
    from ..models import resolve_model

    ref = resolve_model(model)
    if canonical == "llama":
        if ref.kind != "gguf":
            raise ConfigError(
                f"the llama backend needs a GGUF model; {model!r} is a "
                f"{ref.kind} model (use --backend hf)"
            )
        from .llamacpp import LlamaCppBackend

        merge = kw.pop("merge", None)
        path = ref.path
        if "lora_path" not in kw:
            path, lora = llama_weights(ref, merge=merge)
            if lora is not None:
                kw["lora_path"] = lora
        kw.setdefault("prompt_format", ref.prompt_format)
        kw.setdefault("sampling", ref.sampling)
        llama = LlamaCppBackend(path, **kw)
        llama.goal_library = _goal_library(ref)
        return llama
    from .hf import TransformersBackend

    hf = TransformersBackend(ref, **kw)
    hf.goal_library = _goal_library(ref)
    return hf


def _goal_library(ref: Any) -> Any:
    """A goals-first model's library (its directory's ``goals.json``), else None."""
    from ..goals import GoalLibrary

    return GoalLibrary.of_model(ref.adapter)


def llama_weights(ref: Any, *, merge: bool | None = None) -> tuple[str, str | None]:
    """The files llama.cpp runs for a resolved GGUF model (a ``ModelRef``): ``(model, lora)``.

    A trained adapter directory is merged into its base once and cached
    (:func:`minions.generation.merge.cached_merge`), so no adapter runs at run time: with
    ``merge=None`` (the default) for the shipped models only (a user's adapter runs as it is;
    ``minions train export --format gguf`` merges it), with ``True`` for any, with ``False``
    never. Without the ``gguf`` package, or when the merge cannot be written (a full disk, a
    read-only cache), the default runs the adapter at run time instead."""
    from pathlib import Path

    from ..models import SHIPPED_ADAPTER

    if ref.adapter is None:
        return ref.path, None
    shipped = Path(ref.adapter).resolve().parent == SHIPPED_ADAPTER.parent
    if merge is False or (merge is None and not shipped):
        return ref.path, ref.lora_gguf
    import sys

    from ...core.errors import ConfigError, MissingDependency
    from ..merge import cached_merge

    try:
        return str(cached_merge(ref.adapter)), None
    except (MissingDependency, ConfigError, OSError) as exc:
        if merge:
            raise
        if not isinstance(exc, MissingDependency):  # a full disk, a read-only cache
            print(f"note: running the adapter unmerged ({exc})", file=sys.stderr)
        return ref.path, ref.lora_gguf


__all__ = [
    "ALIASES",
    "BACKENDS",
    "DEFAULT_PARAMS",
    "Backend",
    "Completion",
    "Constraint",
    "DecodingParams",
    "FinishReason",
    "Message",
    "Prompt",
    "backend_name",
    "llama_weights",
    "load_backend",
]
