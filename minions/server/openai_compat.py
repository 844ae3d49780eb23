"""The OpenAI-compatible side: a chat request's task, and the answer as JSON or as server-sent
events in OpenAI's chunk format."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator, Sequence
from typing import Any

from fastapi import HTTPException

from ..core.validate import ValidationReport
from ..generation.generate import Generation
from .schemas import ChatChoice, ChatChoiceMessage, ChatRequest, ChatResponse, IssueOut, Usage
from .security import error_body
from .state import ServerState


def issues(report: ValidationReport) -> list[IssueOut]:
    return [IssueOut(**issue.to_dict()) for issue in report.issues]


def chat_task(request: ChatRequest) -> str:
    """The task of a chat request: the text of its last user message."""
    for message in reversed(request.messages):
        if message.role != "user":
            continue
        content = message.content
        if isinstance(content, list):
            texts = [str(p.get("text", "")) for p in content if p.get("type") == "text"]
            content = "\n".join(t for t in texts if t)
        if content and content.strip():
            return content.strip()
        break
    raise HTTPException(
        422,
        "messages: no user message with text; the last user message is the task the tree is for",
    )


def chat_response(ident: str, created: int, model: str, gens: Sequence[Generation]) -> ChatResponse:
    prompt = gens[0].prompt_tokens if gens else 0
    completion = sum(g.tokens_generated for g in gens)
    return ChatResponse(
        id=ident,
        created=created,
        model=model,
        choices=[
            ChatChoice(
                index=i,
                message=ChatChoiceMessage(content=g.xml),
                finish_reason=g.finish_reason,
                valid=g.valid,
                issues=issues(g.report),
            )
            for i, g in enumerate(gens)
        ],
        usage=Usage(
            prompt_tokens=prompt, completion_tokens=completion, total_tokens=prompt + completion
        ),
    )


def _sse(data: dict[str, Any] | str) -> bytes:
    text = data if isinstance(data, str) else json.dumps(data, separators=(",", ":"))
    return f"data: {text}\n\n".encode()


async def chat_stream(
    ident: str, created: int, state: ServerState, n: int, future: asyncio.Future[list[Generation]]
) -> AsyncIterator[bytes]:
    """Server-sent events in OpenAI's chunk format: the role, the tree line by line, the end.

    The tree is sent once it is complete (the backends do not stream tokens yet)."""

    def chunk(index: int, delta: dict[str, str], finish: str | None = None) -> bytes:
        return _sse(
            {
                "id": ident,
                "object": "chat.completion.chunk",
                "created": created,
                "model": state.model_id,
                "choices": [{"index": index, "delta": delta, "finish_reason": finish}],
            }
        )

    for i in range(n):
        yield chunk(i, {"role": "assistant", "content": ""})
    timeout = state.settings.request_timeout_s
    try:
        gens = await asyncio.wait_for(future, timeout)
    except TimeoutError:
        yield _sse(error_body(504, f"no tree after {timeout:g} s"))
        yield _sse("[DONE]")
        return
    except Exception as exc:
        yield _sse(error_body(500, f"generation failed: {exc}"))
        yield _sse("[DONE]")
        return
    for i, gen in enumerate(gens):
        for line in gen.xml.splitlines(keepends=True):
            yield chunk(i, {"content": line})
        yield chunk(i, {}, gen.finish_reason)
    yield _sse("[DONE]")
