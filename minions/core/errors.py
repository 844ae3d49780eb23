"""Exceptions raised by minions.

Hierarchy::

    MinionsError
    ├── TreeParseError (ValueError)        XML that is not a behavior tree document
    ├── TreeValidationError (ValueError)   a tree that breaks the grammar or the agent
    ├── GrammarError (ValueError)          a grammar that cannot be used
    ├── AgentError (ValueError)            an agent class or primitive that cannot be used
    ├── ExecutionError (RuntimeError)      a tree that cannot run on an agent
    ├── ConfigError (ValueError)           bad configuration or parameters
    ├── BackendError (RuntimeError)        an LLM backend failed
    └── MissingDependency (ImportError)    an optional extra is not installed
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .validate import ValidationReport


class MinionsError(Exception):
    """Root of every error minions raises on purpose."""


class TreeParseError(MinionsError, ValueError):
    """The text is not a well-formed, safe behavior-tree document."""

    def __init__(self, message: str, *, line: int | None = None) -> None:
        self.line = line
        self.reason = message
        super().__init__(message if line is None else f"line {line}: {message}")


class TreeValidationError(MinionsError, ValueError):
    """A tree breaks the grammar or uses primitives the agent does not have."""

    def __init__(self, report: ValidationReport) -> None:
        self.report = report
        super().__init__(report.summary())


class GrammarError(MinionsError, ValueError):
    """A grammar is malformed: undefined symbols, unreachable rules, ..."""


class AgentError(MinionsError, ValueError):
    """An agent class or one of its primitives is unusable."""


class ExecutionError(MinionsError, RuntimeError):
    """A tree cannot be executed against an agent."""


class ConfigError(MinionsError, ValueError):
    """Bad configuration, parameters or command-line values."""


class BackendError(MinionsError, RuntimeError):
    """An LLM backend failed to load or to generate."""


class MissingDependency(MinionsError, ImportError):
    """An optional dependency is missing; the message is the pip line that installs it."""

    def __init__(self, package: str, extra: str) -> None:
        self.package = package
        self.extra = extra
        super().__init__(
            f"{package} is not installed; install it with: pip install 'minions[{extra}]'"
        )
