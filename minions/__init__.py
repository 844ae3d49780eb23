"""minions: command a robot swarm in plain language.

A small local LLM writes a behavior tree for a task; a grammar compiled from the agent's
primitives constrains the decoder so every tree is valid; a fast simulator (``sim``) scores it.

    from minions import compile_grammar, load_agent, parse_xml, validate

    robot = load_agent("sim.robot:RobotAgent")
    tree = parse_xml(open("tree.xml").read())
    print(validate(tree, primitives=robot).summary())
    print(compile_grammar(primitives=robot, format="gbnf"))

``import minions`` stays light: torch, transformers and llama_cpp load only when a backend is used.

The package is three layers, each importing only those below it (``tests/test_layers.py``
enforces it): :mod:`minions.core` (trees, grammars, validation, compilers, sampling,
execution), then the simulator ``sim``, then :mod:`minions.generation` (prompts, models,
backends, decoding), with the CLI (:mod:`minions.cli`) and the server (:mod:`minions.server`)
on top. The names below load on first use, so ``import minions.core`` (or ``import sim``) does
not load the generation layer.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .core.btcpp import from_btcpp as from_btcpp
    from .core.btcpp import to_btcpp as to_btcpp
    from .core.compile import CompiledGrammar as CompiledGrammar
    from .core.compile import compile_grammar as compile_grammar
    from .core.describe import describe as describe
    from .core.describe import describe_all as describe_all
    from .core.errors import AgentError as AgentError
    from .core.errors import BackendError as BackendError
    from .core.errors import ConfigError as ConfigError
    from .core.errors import ExecutionError as ExecutionError
    from .core.errors import GrammarError as GrammarError
    from .core.errors import MinionsError as MinionsError
    from .core.errors import MissingDependency as MissingDependency
    from .core.errors import TreeParseError as TreeParseError
    from .core.errors import TreeValidationError as TreeValidationError
    from .core.execute import TreeRunner as TreeRunner
    from .core.execute import tick as tick
    from .core.grammar import Grammar as Grammar
    from .core.grammar import default_grammar as default_grammar
    from .core.grammar import load_grammar as load_grammar
    from .core.nodes import NodeKind as NodeKind
    from .core.nodes import register_composite as register_composite
    from .core.nodes import register_leaf as register_leaf
    from .core.primitives import Primitive as Primitive
    from .core.primitives import PrimitiveSet as PrimitiveSet
    from .core.primitives import actuator_action as actuator_action
    from .core.primitives import condition as condition
    from .core.primitives import load_agent as load_agent
    from .core.primitives import primitive as primitive
    from .core.primitives import primitives_of as primitives_of
    from .core.primitives import state_action as state_action
    from .core.render import render as render
    from .core.sampling import GenotypeParams as GenotypeParams
    from .core.sampling import Sampler as Sampler
    from .core.sampling import sample_trees as sample_trees
    from .core.tree import Node as Node
    from .core.tree import ParseLimits as ParseLimits
    from .core.tree import parse_file as parse_file
    from .core.tree import parse_xml as parse_xml
    from .core.tree import to_xml as to_xml
    from .core.validate import Issue as Issue
    from .core.validate import ValidationReport as ValidationReport
    from .core.validate import Validator as Validator
    from .core.validate import validate as validate
    from .generation.backends import load_backend as load_backend
    from .generation.decoding.params import DecodingParams as DecodingParams
    from .generation.generate import Generation as Generation
    from .generation.generate import TreeGenerator as TreeGenerator

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    "AgentError": ".core.errors",
    "BackendError": ".core.errors",
    "CompiledGrammar": ".core.compile",
    "ConfigError": ".core.errors",
    "DecodingParams": ".generation.decoding.params",
    "ExecutionError": ".core.errors",
    "Generation": ".generation.generate",
    "GenotypeParams": ".core.sampling",
    "Grammar": ".core.grammar",
    "GrammarError": ".core.errors",
    "Issue": ".core.validate",
    "MinionsError": ".core.errors",
    "MissingDependency": ".core.errors",
    "Node": ".core.tree",
    "NodeKind": ".core.nodes",
    "ParseLimits": ".core.tree",
    "Primitive": ".core.primitives",
    "PrimitiveSet": ".core.primitives",
    "Sampler": ".core.sampling",
    "TreeGenerator": ".generation.generate",
    "TreeParseError": ".core.errors",
    "TreeRunner": ".core.execute",
    "TreeValidationError": ".core.errors",
    "ValidationReport": ".core.validate",
    "Validator": ".core.validate",
    "actuator_action": ".core.primitives",
    "compile_grammar": ".core.compile",
    "condition": ".core.primitives",
    "default_grammar": ".core.grammar",
    "describe": ".core.describe",
    "describe_all": ".core.describe",
    "from_btcpp": ".core.btcpp",
    "load_agent": ".core.primitives",
    "load_backend": ".generation.backends",
    "load_grammar": ".core.grammar",
    "parse_file": ".core.tree",
    "parse_xml": ".core.tree",
    "primitive": ".core.primitives",
    "primitives_of": ".core.primitives",
    "register_composite": ".core.nodes",
    "register_leaf": ".core.nodes",
    "render": ".core.render",
    "sample_trees": ".core.sampling",
    "state_action": ".core.primitives",
    "tick": ".core.execute",
    "to_btcpp": ".core.btcpp",
    "to_xml": ".core.tree",
    "validate": ".core.validate",
}
"""Each public name and the module (relative to this package) that defines it."""

__all__ = [
    "AgentError",
    "BackendError",
    "CompiledGrammar",
    "ConfigError",
    "DecodingParams",
    "ExecutionError",
    "Generation",
    "GenotypeParams",
    "Grammar",
    "GrammarError",
    "Issue",
    "MinionsError",
    "MissingDependency",
    "Node",
    "NodeKind",
    "ParseLimits",
    "Primitive",
    "PrimitiveSet",
    "Sampler",
    "TreeGenerator",
    "TreeParseError",
    "TreeRunner",
    "TreeValidationError",
    "ValidationReport",
    "Validator",
    "actuator_action",
    "compile_grammar",
    "condition",
    "default_grammar",
    "describe",
    "describe_all",
    "from_btcpp",
    "load_agent",
    "load_backend",
    "load_grammar",
    "parse_file",
    "parse_xml",
    "primitive",
    "primitives_of",
    "register_composite",
    "register_leaf",
    "render",
    "sample_trees",
    "state_action",
    "tick",
    "to_btcpp",
    "to_xml",
    "validate",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
