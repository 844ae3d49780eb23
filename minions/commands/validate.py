"""``minions validate PATH...``: check trees in .xml and .jsonl files against grammar and agent."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..core.errors import ConfigError
from ..core.tree import DEFAULT_LIMITS
from ..core.validate import Issue, ValidationReport, Validator
from ._common import add_agent_arg, add_grammar_arg, resolve_agent, resolve_grammar


def register(sub: Any) -> None:
    parser = sub.add_parser(
        "validate",
        help="validate behavior trees (.xml files, or .jsonl with a 'tree' key)",
        description="Validate trees against a grammar and an agent's primitives. Exit 0 when "
        "all are valid, 1 when any is invalid, 2 on a usage error.",
    )
    parser.add_argument("paths", nargs="+", metavar="PATH", help=".xml or .jsonl file")
    add_agent_arg(parser)
    add_grammar_arg(parser)
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object per tree: source, valid, issues"
    )
    parser.set_defaults(func=run)


def _trees(path: Path) -> Iterator[tuple[str, str | None, Issue | None]]:
    """(label, xml, problem) for every tree in a file."""
    if path.suffix == ".jsonl":
        with path.open("rb") as handle:
            for number, raw in enumerate(handle, 1):
                label = f"{path}:{number}"
                if not raw.strip():
                    continue
                if len(raw) > DEFAULT_LIMITS.max_bytes:
                    yield (
                        label,
                        None,
                        Issue("input", "line is larger than the size limit", "", number),
                    )
                    continue
                try:
                    obj = json.loads(raw)
                except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                    yield label, None, Issue("input", f"not JSON: {exc}", "", number)
                    continue
                if not isinstance(obj, dict) or not isinstance(obj.get("tree"), str):
                    yield (
                        label,
                        None,
                        Issue("input", "expected an object with a string 'tree'", "", number),
                    )
                    continue
                yield label, obj["tree"], None
    else:
        with path.open("rb") as handle:
            data = handle.read(DEFAULT_LIMITS.max_bytes + 1)
        yield str(path), data.decode("utf-8", errors="replace"), None


def run(args: argparse.Namespace) -> int:
    paths = [Path(p) for p in args.paths]
    for path in paths:
        if not path.is_file():
            raise ConfigError(f"{path}: no such file")
        if path.suffix not in (".xml", ".jsonl"):
            raise ConfigError(f"{path}: expected a .xml or .jsonl file")
    validator = Validator(resolve_grammar(args.grammar), resolve_agent(args.agent))
    total = invalid = 0
    for path in paths:
        for label, xml, problem in _trees(path):
            total += 1
            report = ValidationReport((problem,)) if problem else validator.validate(xml or "")
            invalid += not report.valid
            _print(label, report, args.json)
    if not args.json:
        print(f"{total - invalid} of {total} tree(s) valid", file=sys.stderr)
    return 1 if invalid else 0


def _print(label: str, report: ValidationReport, as_json: bool) -> None:
    if as_json:
        print(json.dumps({"source": label, **report.to_dict()}))
        return
    if report.valid:
        print(f"{label}: valid")
        return
    print(f"{label}: invalid ({len(report.issues)} issue{'s' * (len(report.issues) != 1)})")
    for issue in report.issues:
        print(f"  {issue}")
