"""Agent primitives: the leaf behaviors a tree may name, read from the agent class.

Two ways to declare a primitive, and they mix freely:

* the paper's docstring standard — a method whose docstring has the lines
  ``Node Type: Condition|ActuatorAction|StateAction`` and ``Description: ...`` (optional
  ``Technical: ...`` and ``Spoonfed: ...`` lines give the prompt phrasings);
* decorators — ``@condition``, ``@actuator_action``, ``@state_action`` (or ``@primitive(kind)``
  for a leaf kind a user registered), with optional ``description``, ``technical`` and
  ``spoonfed`` phrasings.

Primitives are inherited. :func:`primitives_of` returns the agent's :class:`PrimitiveSet`, the
single source the prompt builder, the grammar compiler, the validator and the simulator read.
Execution calls a primitive through the set (the method recorded when it was declared), never
through an attribute named in the XML.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar, overload

from . import nodes
from .errors import AgentError

F = TypeVar("F", bound=Callable[..., Any])
_MARK = "__minions_primitive__"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_FIELD = re.compile(
    r"^(Node Type|Description|Technical|Spoonfed|Spoon-fed)\s*:\s*(.*)$", re.IGNORECASE
)


@dataclass(frozen=True)
class Primitive:
    """One primitive: its name in trees, its node type, and how prompts phrase it."""

    name: str
    node_type: str
    description: str = ""
    technical: str = ""
    spoonfed: str = ""
    attr: str = ""

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise AgentError(f"primitive name {self.name!r} must match [A-Za-z_][A-Za-z0-9_]*")
        if not self.attr:
            object.__setattr__(self, "attr", self.name)

    @property
    def phrase(self) -> str:
        """A short phrase for the primitive, from its name when nothing else is given."""
        return self.technical or self.name.replace("_", " ")

    def to_dict(self) -> dict[str, str]:
        return {
            "name": self.name,
            "node_type": self.node_type,
            "description": self.description,
            "technical": self.technical,
            "spoonfed": self.spoonfed,
        }


@dataclass(frozen=True)
class _Spec:
    node_type: str
    name: str | None
    description: str | None
    technical: str | None
    spoonfed: str | None


@overload
def primitive(node_type: str, fn: F) -> F: ...
@overload
def primitive(
    node_type: str,
    fn: None = None,
    *,
    name: str | None = ...,
    description: str | None = ...,
    technical: str | None = ...,
    spoonfed: str | None = ...,
) -> Callable[[F], F]: ...
def primitive(
    node_type: str,
    fn: F | None = None,
    *,
    name: str | None = None,
    description: str | None = None,
    technical: str | None = None,
    spoonfed: str | None = None,
) -> F | Callable[[F], F]:
    """Mark a method as a primitive of ``node_type`` (a registered leaf node kind)."""

    def mark(func: F) -> F:
        setattr(func, _MARK, _Spec(node_type, name, description, technical, spoonfed))
        return func

    return mark(fn) if fn is not None else mark


class _Decorator:
    """``@condition`` and friends: bare (``@condition``) or with phrasings (``@condition(...)``)."""

    def __init__(self, node_type: str) -> None:
        self.node_type = node_type
        self.__doc__ = f"Mark a method as a {node_type} primitive."

    @overload
    def __call__(self, fn: F) -> F: ...
    @overload
    def __call__(
        self,
        fn: None = None,
        *,
        name: str | None = ...,
        description: str | None = ...,
        technical: str | None = ...,
        spoonfed: str | None = ...,
    ) -> Callable[[F], F]: ...
    def __call__(
        self,
        fn: F | None = None,
        *,
        name: str | None = None,
        description: str | None = None,
        technical: str | None = None,
        spoonfed: str | None = None,
    ) -> F | Callable[[F], F]:
        mark: Callable[[F], F] = primitive(
            self.node_type,
            name=name,
            description=description,
            technical=technical,
            spoonfed=spoonfed,
        )
        return mark(fn) if fn is not None else mark

    def __repr__(self) -> str:
        return f"<primitive decorator {self.node_type}>"


condition = _Decorator("Condition")
actuator_action = _Decorator("ActuatorAction")
state_action = _Decorator("StateAction")


def parse_docstring(doc: str | None) -> dict[str, str] | None:
    """The paper's primitive fields of a docstring, or None when it declares no primitive."""
    if not doc:
        return None
    fields: dict[str, str] = {}
    current: str | None = None
    for raw in inspect.cleandoc(doc).splitlines():
        line = raw.strip()
        match = _FIELD.match(line)
        if match:
            current = match.group(1).lower().replace("-", "").replace(" ", "_")
            fields[current] = match.group(2).strip()
        elif not line:
            current = None
        elif current is not None:
            fields[current] = f"{fields[current]} {line}".strip()
    if "node_type" not in fields or "description" not in fields:
        return None
    return fields


def _declared(name: str, value: Any) -> Primitive | None:
    func = value.__func__ if isinstance(value, (staticmethod, classmethod)) else value
    if not callable(func):
        return None
    spec: _Spec | None = getattr(func, _MARK, None)
    doc = parse_docstring(getattr(func, "__doc__", None))
    if spec is None and doc is None:
        return None
    doc = doc or {}
    if spec is not None:
        return Primitive(
            name=spec.name or name,
            node_type=spec.node_type,
            description=spec.description or doc.get("description", "") or _first_line(func),
            technical=spec.technical or doc.get("technical", ""),
            spoonfed=spec.spoonfed or doc.get("spoonfed", ""),
            attr=name,
        )
    return Primitive(
        name=name,
        node_type=doc["node_type"],
        description=doc["description"],
        technical=doc.get("technical", ""),
        spoonfed=doc.get("spoonfed", ""),
        attr=name,
    )


def _first_line(func: Any) -> str:
    doc = inspect.getdoc(func) or ""
    return doc.splitlines()[0] if doc else ""


class PrimitiveSet:
    """The ordered primitives of an agent, by name."""

    def __init__(
        self,
        primitives: list[Primitive],
        *,
        owner: str = "agent",
        registry: nodes.NodeRegistry | None = None,
    ) -> None:
        reg = registry or nodes.registry
        self.owner = owner
        self._by_name: dict[str, Primitive] = {}
        for prim in primitives:
            kind = reg.get(prim.node_type)
            if kind is None or not kind.is_leaf:
                raise AgentError(
                    f"{owner}.{prim.attr}: node type {prim.node_type!r} is not a leaf node kind;"
                    f" allowed: {', '.join(reg.leaf_names())}"
                )
            if prim.name in self._by_name:
                raise AgentError(f"{owner}: primitive {prim.name!r} is declared twice")
            self._by_name[prim.name] = prim

    @classmethod
    def from_class(cls, agent: type) -> PrimitiveSet:
        found: dict[str, Primitive] = {}
        for klass in reversed(agent.__mro__):
            for name, value in vars(klass).items():
                prim = _declared(name, value)
                if prim is not None:
                    found[name] = prim
                # an undocumented override keeps the base's declaration (and runs the override)
        return cls(list(found.values()), owner=agent.__name__)

    def __iter__(self) -> Iterator[Primitive]:
        return iter(self._by_name.values())

    def __len__(self) -> int:
        return len(self._by_name)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> Primitive:
        return self._by_name[name]

    def get(self, name: str) -> Primitive | None:
        return self._by_name.get(name)

    def names(self, node_type: str | None = None) -> list[str]:
        return [p.name for p in self if node_type is None or p.node_type == node_type]

    def by_type(self, node_type: str) -> list[Primitive]:
        return [p for p in self if p.node_type == node_type]

    def node_types(self) -> list[str]:
        return sorted({p.node_type for p in self})

    def bind(self, agent: object) -> dict[str, Callable[[], Any]]:
        """The callables of ``agent`` for every primitive, by primitive name."""
        return {p.name: getattr(agent, p.attr) for p in self}

    def to_list(self) -> list[dict[str, str]]:
        return [p.to_dict() for p in self]


_CACHE: dict[type, PrimitiveSet] = {}


def primitives_of(agent: object) -> PrimitiveSet:
    """The primitive set of an agent class or instance (cached per class)."""
    if isinstance(agent, PrimitiveSet):
        return agent
    cls = agent if isinstance(agent, type) else type(agent)
    if cls not in _CACHE:
        _CACHE[cls] = PrimitiveSet.from_class(cls)
    return _CACHE[cls]


def import_object(spec: str, what: str = "agent") -> Any:
    """The object ``package.module:Name`` or ``path/to/file.py:Name`` names (a file is imported
    once per process, under a name of its own); an :class:`AgentError` saying what is wrong."""
    module_part, sep, attr = spec.rpartition(":")
    if not sep or not module_part or not attr:
        raise AgentError(f"{what} must be 'package.module:Class' or 'file.py:Class', got {spec!r}")
    if module_part.endswith(".py") or "/" in module_part or "\\" in module_part:
        path = Path(module_part)
        if not path.is_file():
            raise AgentError(f"{what} file {module_part!r} does not exist")
        digest = hashlib.sha1(str(path.resolve()).encode("utf-8")).hexdigest()[:16]
        mod_name = f"_minions_file_{digest}"  # one module per file, the same in every process
        module = sys.modules.get(mod_name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(mod_name, path)
            if loader_spec is None or loader_spec.loader is None:
                raise AgentError(f"cannot import {module_part!r}")
            module = importlib.util.module_from_spec(loader_spec)
            sys.modules[mod_name] = module
            try:
                loader_spec.loader.exec_module(module)
            except Exception as exc:
                del sys.modules[mod_name]
                raise AgentError(f"importing {module_part!r} failed: {exc}") from exc
    else:
        try:
            module = importlib.import_module(module_part)
        except ImportError as exc:
            raise AgentError(f"cannot import module {module_part!r}: {exc}") from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise AgentError(f"module {module_part!r} has no attribute {attr!r}") from None


def class_spec(cls: type) -> str:
    """The ``module:Class`` that :func:`load_agent` loads ``cls`` from in any process (a class
    from a user's file: ``path/to/file.py:Class``)."""
    module = sys.modules.get(cls.__module__)
    path = getattr(module, "__file__", None)
    if cls.__module__.startswith("_minions_file_") and path:
        return f"{path}:{cls.__qualname__}"
    return f"{cls.__module__}:{cls.__qualname__}"


def load_agent(spec: str) -> type:
    """Load an agent class from ``package.module:Class`` or ``path/to/file.py:Class``."""
    obj = import_object(spec, "agent")
    if not isinstance(obj, type):
        raise AgentError(f"{spec!r} is not a class")
    if len(primitives_of(obj)) == 0:
        raise AgentError(f"{spec!r} declares no primitives")
    return obj
