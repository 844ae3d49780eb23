"""minions: command a robot swarm in plain language.

A small local LLM writes a behavior tree for a task; a grammar compiled from the agent's
primitives constrains the decoder so every tree is valid; a fast simulator (``sim``) scores it.

    from minions import compile_grammar, load_agent, parse_xml, validate

    robot = load_agent("sim.robot:RobotAgent")
    tree = parse_xml(open("tree.xml").read())
    print(validate(tree, primitives=robot).summary())
    print(compile_grammar(primitives=robot, format="gbnf"))

``import minions`` stays light: torch, transformers and llama_cpp load only when a backend is used.
"""

from .backends import load_backend as load_backend
from .btcpp import from_btcpp as from_btcpp
from .btcpp import to_btcpp as to_btcpp
from .compile import CompiledGrammar as CompiledGrammar
from .compile import compile_grammar as compile_grammar
from .describe import describe as describe
from .describe import describe_all as describe_all
from .errors import AgentError as AgentError
from .errors import BackendError as BackendError
from .errors import ConfigError as ConfigError
from .errors import ExecutionError as ExecutionError
from .errors import GrammarError as GrammarError
from .errors import MinionsError as MinionsError
from .errors import MissingDependency as MissingDependency
from .errors import TreeParseError as TreeParseError
from .errors import TreeValidationError as TreeValidationError
from .execute import TreeRunner as TreeRunner
from .execute import tick as tick
from .generate import Generation as Generation
from .generate import TreeGenerator as TreeGenerator
from .grammar import Grammar as Grammar
from .grammar import default_grammar as default_grammar
from .grammar import load_grammar as load_grammar
from .nodes import NodeKind as NodeKind
from .nodes import register_composite as register_composite
from .nodes import register_leaf as register_leaf
from .primitives import Primitive as Primitive
from .primitives import PrimitiveSet as PrimitiveSet
from .primitives import actuator_action as actuator_action
from .primitives import condition as condition
from .primitives import load_agent as load_agent
from .primitives import primitive as primitive
from .primitives import primitives_of as primitives_of
from .primitives import state_action as state_action
from .render import render as render
from .sampling import Sampler as Sampler
from .sampling import SamplingParams as SamplingParams
from .sampling import sample_trees as sample_trees
from .tree import Node as Node
from .tree import ParseLimits as ParseLimits
from .tree import parse_file as parse_file
from .tree import parse_xml as parse_xml
from .tree import to_xml as to_xml
from .validate import Issue as Issue
from .validate import ValidationReport as ValidationReport
from .validate import Validator as Validator
from .validate import validate as validate

__version__ = "0.1.0"

__all__ = [
    "AgentError",
    "BackendError",
    "CompiledGrammar",
    "ConfigError",
    "ExecutionError",
    "Generation",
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
    "SamplingParams",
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
