"""Typed request and response bodies (pydantic), shared by the endpoints and the OpenAPI docs.

Our own endpoints (``/v1/trees``, ``/v1/simulate``, ``/v1/validate``) forbid unknown fields;
the OpenAI-compatible ``/v1/chat/completions`` ignores the ones it does not use, as OpenAI
clients send many.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Style = Literal["layman", "technical", "spoonfed"]
MAX_TASK_CHARS = 4000
MAX_TREE_CHARS = 1_000_000


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ErrorDetail(BaseModel):
    message: str
    type: str
    code: int
    param: str | None = None


class ErrorResponse(BaseModel):
    """Every 4xx / 5xx answer (the OpenAI error shape, so OpenAI clients show the message)."""

    error: ErrorDetail


class Health(BaseModel):
    status: Literal["ok", "loading", "error"]
    model: str | None = None
    backend: str | None = None
    agent: str
    env: str
    batching: bool | None = None
    queued: int = 0
    running: int = 0
    decoders: int = 1
    detail: str | None = None


class ModelCard(BaseModel):
    id: str
    object: Literal["model"] = "model"
    created: int
    owned_by: str = "minions"


class ModelList(BaseModel):
    object: Literal["list"] = "list"
    data: list[ModelCard]


# ----- /v1/trees --------------------------------------------------------------------------


class TreeRequest(_Strict):
    task: str = Field(
        min_length=1,
        max_length=MAX_TASK_CHARS,
        description="what the swarm should do, in plain language",
    )
    style: Style | None = Field(None, description="prompt style (default: the server's)")
    shots: int | None = Field(None, ge=0, le=2, description="examples in the prompt (0-2)")
    temperature: float | None = Field(None, ge=0.0, le=2.0, description="0 is greedy")
    top_p: float | None = Field(None, gt=0.0, le=1.0)
    seed: int | None = Field(None, ge=0, le=2**31 - 1)
    max_tokens: int | None = Field(None, ge=1, description="token limit of the tree")
    repeat_penalty: float | None = Field(
        None, ge=1.0, le=2.0, description="repetition penalty (llama.cpp's name; 1 is off)"
    )
    repeat_last_n: int | None = Field(
        None,
        ge=0,
        le=4096,
        description="the penalty counts the last N tokens, forced ones included (llama.cpp's "
        "rule); 0: the tokens sampled in the answer",
    )


class IssueOut(BaseModel):
    code: str
    message: str
    path: str = ""
    line: int | None = None
    found: str | None = None
    allowed: list[str] = Field(default_factory=list)


class TreeResponse(BaseModel):
    tree: str = Field(description="the behavior tree (XML)")
    valid: bool
    issues: list[IssueOut]
    reason: str | None = None
    constrained: bool
    finish_reason: Literal["stop", "length"]
    tokens: int = Field(description="tokens generated")
    tokens_forced: int = Field(description="of them, forced by the grammar (not sampled)")
    prompt_tokens: int
    seconds: float = Field(description="decoding time")
    wall_seconds: float = Field(description="time in the server, queueing included")
    model: str
    goals: str | None = Field(
        default=None, description="the goal string a goals-first model wrote (its tree's key)"
    )


# ----- /v1/chat/completions (OpenAI-compatible) --------------------------------------------


class ChatMessage(BaseModel):
    model_config = ConfigDict(extra="ignore")

    role: Literal["system", "user", "assistant", "developer", "tool"]
    content: str | list[dict[str, Any]] | None = None


class ChatRequest(BaseModel):
    model_config = ConfigDict(extra="ignore")

    model: str | None = None
    messages: list[ChatMessage] = Field(min_length=1)
    temperature: float | None = Field(None, ge=0.0, le=2.0)
    top_p: float | None = Field(None, gt=0.0, le=1.0)
    max_tokens: int | None = Field(None, ge=1)
    max_completion_tokens: int | None = Field(None, ge=1)
    repeat_penalty: float | None = Field(
        None, ge=1.0, le=2.0, description="repetition penalty (llama.cpp's name; 1 is off)"
    )
    repeat_last_n: int | None = Field(
        None,
        ge=0,
        le=4096,
        description="the penalty counts the last N tokens, forced ones included (llama.cpp's "
        "rule); 0: the tokens sampled in the answer",
    )
    n: int = Field(1, ge=1)
    seed: int | None = Field(None, ge=0, le=2**31 - 1)
    stream: bool = False
    user: str | None = None


class ChatChoiceMessage(BaseModel):
    role: Literal["assistant"] = "assistant"
    content: str


class ChatChoice(BaseModel):
    index: int
    message: ChatChoiceMessage
    finish_reason: Literal["stop", "length"]
    valid: bool = Field(description="minions: the tree is valid for the agent")
    issues: list[IssueOut] = Field(default_factory=list, description="minions: why not")


class Usage(BaseModel):
    prompt_tokens: int
    completion_tokens: int
    total_tokens: int


class ChatResponse(BaseModel):
    id: str
    object: Literal["chat.completion"] = "chat.completion"
    created: int
    model: str
    choices: list[ChatChoice]
    usage: Usage


# ----- /v1/simulate and /v1/validate -------------------------------------------------------


class SimulateRequest(_Strict):
    tree: str = Field(min_length=1, max_length=MAX_TREE_CHARS, description="behavior tree XML")
    seed: int = Field(0, ge=0, le=2**31 - 1)
    steps: int | None = Field(None, ge=1, description="simulation steps (server-bounded)")
    agents: int | None = Field(None, ge=1, description="robots (server-bounded)")
    parts: int | None = Field(None, ge=0, description="parts per kind (server-bounded)")


class SimulateResponse(BaseModel):
    env: str
    seed: int
    seconds: float
    metrics: dict[str, Any]


class ValidateRequest(_Strict):
    tree: str = Field(min_length=1, max_length=MAX_TREE_CHARS, description="behavior tree XML")


class ValidateResponse(BaseModel):
    valid: bool
    issues: list[IssueOut]
