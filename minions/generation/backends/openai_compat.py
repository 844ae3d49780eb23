"""OpenAI-compatible HTTP backend: a llama.cpp server, vLLM, Ollama, OpenAI.

Chat messages go to ``/chat/completions``, a raw prompt to ``/completions``. The grammar:

* ``grammar_mode="gbnf"`` sends the compiled GBNF in the request's ``grammar`` field (the
  llama.cpp servers, llama-cpp-python's and llama-server, take it) and trusts the server;
* ``grammar_mode="auto"`` (default) sends it too, then checks the answer against the grammar
  (llguidance, byte by byte): an answer that stopped counts as ``constrained`` only when it is
  a complete sentence of the grammar (the matcher is in an accepting state), not when it is a
  valid prefix that ended early; one cut by ``max_tokens`` counts when it is a valid prefix
  from a server known to enforce grammars. A server that refuses the field (HTTP 400/422
  naming it) or ignores it is remembered as not taking grammars, and later requests go
  without one;
* ``grammar_mode="none"`` never sends one.

An unconstrained answer comes back with ``constrained=False``; :class:`~minions.generation.generate.
TreeGenerator` then validates it and retries with the validator's issues in the prompt, and its
generation reports that validity was not guaranteed.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Literal

from ...core.errors import BackendError, ConfigError, MissingDependency
from ..decoding.guidance import check_gbnf, import_llguidance
from .base import (
    DEFAULT_PARAMS,
    Completion,
    Constraint,
    DecodingParams,
    Prompt,
    check_messages,
    is_messages,
)

GrammarMode = Literal["auto", "gbnf", "none"]
Verdict = Literal["complete", "prefix", "invalid"]
DEFAULT_BASE_URL = "http://127.0.0.1:8080/v1"


class OpenAICompatBackend:
    """A model behind an OpenAI-compatible server."""

    name = "openai"
    batched = False

    def __init__(
        self,
        model: str = "default",
        *,
        base_url: str | None = None,
        api_key: str | None = None,
        grammar_mode: GrammarMode = "auto",
        timeout: float = 120.0,
        max_concurrency: int = 4,
    ) -> None:
        if grammar_mode not in ("auto", "gbnf", "none"):
            raise ConfigError(f"unknown grammar_mode {grammar_mode!r}; valid: auto, gbnf, none")
        if max_concurrency < 1:
            raise ConfigError("max_concurrency must be >= 1")
        try:
            import httpx
        except ImportError as exc:
            raise MissingDependency("httpx", "server") from exc
        self.model = model
        self.base_url = (
            base_url or os.environ.get("MINIONS_OPENAI_BASE_URL") or DEFAULT_BASE_URL
        ).rstrip("/")
        key = api_key if api_key is not None else os.environ.get("OPENAI_API_KEY")
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        self.grammar_mode: GrammarMode = grammar_mode
        self.takes_grammar: bool | None = (
            None if grammar_mode == "auto" else (grammar_mode == "gbnf")
        )
        self.max_concurrency = max_concurrency
        self._client = httpx.Client(
            base_url=self.base_url,
            headers=headers,
            timeout=httpx.Timeout(timeout, connect=min(10.0, timeout)),
        )
        self._checkers: dict[str, str] = {}

    def close(self) -> None:
        self._client.close()

    # ----- requests ------------------------------------------------------------------------

    def _body(self, prompt: Prompt, params: DecodingParams) -> tuple[str, dict[str, Any]]:
        body: dict[str, Any] = {
            "model": self.model,
            "max_tokens": params.max_tokens,
            "temperature": params.temperature,
            "top_p": params.top_p,
        }
        if params.seed is not None:
            body["seed"] = params.seed
        if params.top_k:
            body["top_k"] = params.top_k
        if params.repetition_penalty != 1.0:
            body["repeat_penalty"] = params.repetition_penalty
        if is_messages(prompt):
            body["messages"] = check_messages(prompt)  # type: ignore[arg-type]
            return "/chat/completions", body
        body["prompt"] = str(prompt)
        return "/completions", body

    def _post(self, path: str, body: dict[str, Any]) -> Any:
        import httpx

        try:
            response = self._client.post(path, json=body)
        except httpx.TimeoutException as exc:
            raise BackendError(f"{self.base_url}{path} timed out: {exc}") from exc
        except httpx.HTTPError as exc:
            raise BackendError(f"cannot reach {self.base_url}{path}: {exc}") from exc
        return response

    def generate(
        self,
        prompt: Prompt,
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> Completion:
        path, body = self._body(prompt, params)
        send = grammar is not None and grammar.gbnf is not None and self.takes_grammar is not False
        if grammar is not None and grammar.gbnf is not None and send:
            check_gbnf(grammar.gbnf)  # a bad grammar can crash a llama.cpp server too
            body["grammar"] = grammar.gbnf
        started = time.perf_counter()
        response = self._post(path, body)
        if send and response.status_code in (400, 422) and "grammar" in response.text.lower():
            self.takes_grammar = False
            body.pop("grammar", None)
            send = False
            response = self._post(path, body)
        seconds = time.perf_counter() - started
        if response.status_code != 200:
            raise BackendError(
                f"{self.base_url}{path} answered HTTP {response.status_code}: {response.text[:300]}"
            )
        try:
            data = response.json()
            choice = data["choices"][0]
            text = choice["message"]["content"] if "messages" in body else choice["text"]
        except (ValueError, KeyError, IndexError, TypeError) as exc:
            raise BackendError(
                f"{self.base_url}{path} answered something that is not an "
                f"OpenAI completion: {response.text[:300]}"
            ) from exc
        text = text or ""
        usage = data.get("usage") or {}
        finish: Literal["stop", "length"] = (
            "length" if choice.get("finish_reason") == "length" else "stop"
        )
        constrained = False
        if send and grammar is not None:
            if self.grammar_mode == "gbnf":
                constrained = True
            elif finish == "stop":
                verdict = self.verdict(grammar, text)
                constrained = verdict == "complete"
                if verdict != "prefix":  # an early stop proves neither way
                    self.takes_grammar = constrained
            elif self.takes_grammar:
                constrained = self.verdict(grammar, text) != "invalid"
        return Completion(
            text=text,
            tokens_generated=int(usage.get("completion_tokens") or 0),
            tokens_forced=0,
            seconds=seconds,
            finish_reason=finish,
            constrained=constrained,
            prompt_tokens=int(usage.get("prompt_tokens") or 0),
        )

    def verdict(self, grammar: Constraint, text: str) -> Verdict:
        """``complete`` when ``text`` is a sentence of ``grammar`` (an accepting state),
        ``prefix`` when it is only the start of one, ``invalid`` otherwise."""
        llg = import_llguidance()
        from ..decoding.guidance import guidance_grammar

        key = grammar.lark or grammar.gbnf or ""
        if key not in self._checkers:
            self._checkers[key] = guidance_grammar(grammar)
        tok = llg.LLTokenizer("byte")
        matcher = llg.LLMatcher(tok, self._checkers[key], log_level=0)
        ok = matcher.consume_tokens(tok.tokenize_bytes(text.encode("utf-8")))
        if not ok or matcher.is_error():
            return "invalid"
        return "complete" if matcher.is_accepting() else "prefix"

    def generate_batch(
        self,
        prompts: Sequence[Prompt],
        *,
        grammar: Constraint | None = None,
        params: DecodingParams = DEFAULT_PARAMS,
    ) -> list[Completion]:
        """Concurrent requests (up to ``max_concurrency``); prompt ``i`` uses ``seed + i``."""
        from dataclasses import replace

        def one(i: int) -> Completion:
            seed = None if params.seed is None else params.seed + i
            return self.generate(prompts[i], grammar=grammar, params=replace(params, seed=seed))

        if len(prompts) <= 1 or self.max_concurrency == 1:
            return [one(i) for i in range(len(prompts))]
        with ThreadPoolExecutor(max_workers=min(self.max_concurrency, len(prompts))) as pool:
            return list(pool.map(one, range(len(prompts))))
