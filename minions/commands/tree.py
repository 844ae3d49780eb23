"""``minions tree render|convert|prompt``: pictures of a tree, BehaviorTree.CPP conversion, and
the paper's technical / spoon-fed prompts.

A TREE argument is a file in the minions format (``<BehaviorTree>...``) or a BehaviorTree.CPP
document (``<root>...``), told apart by its root element; ``-`` reads standard input.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..core.errors import ConfigError
from ..core.tree import DEFAULT_LIMITS, Node
from ._common import add_agent_arg, resolve_agent

_TREE_HELP = "a minions or BehaviorTree.CPP XML file ('-' reads standard input)"


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "tree",
        help="draw a tree, convert it to/from BehaviorTree.CPP, write its prompts",
        description="Draw a tree, convert it to or from BehaviorTree.CPP v4 XML, or write the "
        "paper's technical and spoon-fed prompts for it. TREE is a minions or BehaviorTree.CPP "
        "XML file, told apart by its root element; '-' reads standard input.",
    )
    tsub = parser.add_subparsers(dest="tree_command", metavar="ACTION")

    from ..core.render import FORMATS

    render = tsub.add_parser("render", help="draw the tree as ASCII, Graphviz DOT or Mermaid")
    render.add_argument("tree", metavar="TREE", help=_TREE_HELP)
    render.add_argument("--format", choices=FORMATS, default="ascii", help="default: ascii")
    render.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    render.add_argument(
        "--plain",
        action="store_true",
        help="ASCII characters only for the ascii format (no box drawing)",
    )
    render.add_argument(
        "--color",
        choices=("auto", "always", "never"),
        default="auto",
        help="colour the ascii format (auto: when stdout is a terminal)",
    )
    render.set_defaults(func=_render)

    convert = tsub.add_parser(
        "convert", help="convert between the minions format and BehaviorTree.CPP v4 XML"
    )
    convert.add_argument("tree", metavar="TREE", help=_TREE_HELP)
    convert.add_argument(
        "--to",
        choices=("btcpp", "minions"),
        required=True,
        help="output format (the input's is detected)",
    )
    convert.add_argument("-o", "--output", metavar="FILE", help="write to FILE instead of stdout")
    convert.add_argument(
        "--agent",
        default=None,
        metavar="A",
        help="agent (package.module:Class or file.py:Class) whose primitives "
        "give the node types of BehaviorTree.CPP actions without metadata",
    )
    convert.add_argument(
        "--tree-id",
        default=None,
        metavar="ID",
        help="BehaviorTree.CPP tree ID: which tree to import, or the exported "
        "tree's ID (default: main_tree_to_execute / MainTree)",
    )
    convert.add_argument(
        "--compact", action="store_true", help="one-line minions XML (with --to minions)"
    )
    convert.set_defaults(func=_convert)

    prompt = tsub.add_parser("prompt", help="write the paper's technical / spoon-fed prompts")
    prompt.add_argument("tree", metavar="TREE", help=_TREE_HELP)
    prompt.add_argument(
        "--style", choices=("technical", "spoonfed", "both"), default="both", help="default: both"
    )
    add_agent_arg(prompt)
    prompt.add_argument(
        "--no-agent",
        action="store_true",
        help="phrase leaves by their primitive names; load no agent",
    )
    prompt.add_argument(
        "--json", action="store_true", help="print one JSON object with a key per style"
    )
    prompt.set_defaults(func=_prompt)

    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


# -- actions -------------------------------------------------------------------------------------


def _render(args: argparse.Namespace) -> int:
    from ..core.render import render, to_ascii, to_rich

    tree = _load(args.tree)
    if args.format == "ascii":
        colour = args.color == "always" or (
            args.color == "auto" and not args.output and sys.stdout.isatty()
        )
        if colour and not args.output:
            from rich.console import Console

            Console(force_terminal=True, highlight=False, soft_wrap=True).print(to_rich(tree))
            return 0
        text = to_ascii(tree, unicode=not args.plain)
    else:
        text = render(tree, args.format)
    return _emit(text, args.output)


def _convert(args: argparse.Namespace) -> int:
    from ..core.btcpp import MAIN_TREE, to_btcpp

    agent = resolve_agent(args.agent) if args.agent else None
    tree = _load(args.tree, primitives=agent, tree_id=args.tree_id)
    if args.to == "btcpp":
        text = to_btcpp(tree, tree_id=args.tree_id or MAIN_TREE)
    else:
        text = tree.to_xml(pretty=not args.compact)
    return _emit(text, args.output)


def _prompt(args: argparse.Namespace) -> int:
    from ..core.describe import STYLES, describe

    primitives = None if args.no_agent else resolve_agent(args.agent)
    tree = _load(args.tree)
    styles = STYLES if args.style == "both" else (args.style,)
    texts = {style: describe(tree, primitives, style) for style in styles}
    if args.json:
        print(json.dumps(texts))
    elif len(texts) == 1:
        print(next(iter(texts.values())))
    else:
        for style, text in texts.items():
            print(f"{style}: {text}")
    return 0


# -- helpers -------------------------------------------------------------------------------------


def _load(path: str, *, primitives: object = None, tree_id: str | None = None) -> Node:
    """Read a tree file in either format; a missing file is a usage error."""
    from ..core.btcpp import from_btcpp, is_btcpp
    from ..core.tree import parse_xml

    limit = DEFAULT_LIMITS.max_bytes + 1
    try:
        if path == "-":
            data = sys.stdin.buffer.read(limit)
        else:
            with open(path, "rb") as handle:
                data = handle.read(limit)
    except OSError as exc:
        raise ConfigError(f"cannot read {path!r}: {exc.strerror or exc}") from None
    if is_btcpp(data):
        return from_btcpp(data, primitives=primitives, tree_id=tree_id)
    return parse_xml(data)


def _emit(text: str, output: str | None) -> int:
    text = text if text.endswith("\n") else text + "\n"
    if not output:
        sys.stdout.write(text)
        return 0
    try:
        with open(output, "w", encoding="utf-8") as handle:
            handle.write(text)
    except OSError as exc:
        print(
            f"minions tree: error: cannot write {output!r}: {exc.strerror or exc}", file=sys.stderr
        )
        return 1
    return 0
