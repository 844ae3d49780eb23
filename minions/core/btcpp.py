"""Export to BehaviorTree.CPP v4 XML (so a tree runs on a ROS 2 robot and opens in Groot2) and
import back.

The export of the paper's example::

    <root BTCPP_format="4" main_tree_to_execute="MainTree">
      <BehaviorTree ID="MainTree">
        <Fallback>
          <Sequence>
            <Condition ID="is_good_part_detected"/>
            <Action ID="pick_up_part"/>
          </Sequence>
          <Action ID="state_seek_source_area"/>
        </Fallback>
      </BehaviorTree>
      <TreeNodesModel>
        <Condition ID="is_good_part_detected">
          <MetadataFields>
            <Metadata minions_node_type="Condition"/>
          </MetadataFields>
        </Condition>
        ...
      </TreeNodesModel>
    </root>

Mapping: Selector → ``Fallback``, Sequence → ``Sequence``, Condition → ``<Condition ID=.../>``,
every other leaf kind (ActuatorAction, StateAction, a user's) → ``<Action ID=.../>``; other
composites keep their tag (BehaviorTree.CPP has an ``Inverter``, for example) and, unless they are
built into BehaviorTree.CPP, are declared in the model as a ``Control`` (or a ``Decorator`` when
the kind takes one child). BehaviorTree.CPP knows only actions and conditions, so the minions node
type of each primitive travels in the ``<TreeNodesModel>`` as BehaviorTree.CPP's own node
metadata (``<MetadataFields><Metadata minions_node_type="StateAction"/></MetadataFields>``, what
``BehaviorTreeFactory::addMetadataToManifest`` writes), which BehaviorTree.CPP and Groot2 read
and keep. ``from_btcpp(to_btcpp(t)) == t`` for every tree whose root is ``BehaviorTree`` and
whose primitive names each have one node type.

Import accepts what Groot2 and BehaviorTree.CPP write: explicit (``<Action ID="x"/>``) and
compact (``<x/>``) leaves, ``Fallback``/``ReactiveFallback`` (as Selector),
``Sequence``/``ReactiveSequence`` (as Sequence), ``<SubTree ID=.../>`` (inlined), several trees
with ``main_tree_to_execute``. A leaf without metadata takes its node type from ``primitives``
when given, else ``Condition`` or ``ActuatorAction``. Parsing is as safe as
:func:`minions.core.tree.parse_xml`: no DTD, no entities, no network, bounded size, depth and nodes.
"""

from __future__ import annotations

import re

from lxml import etree

from . import nodes
from .errors import ConfigError, TreeParseError
from .primitives import PrimitiveSet, primitives_of
from .tree import DEFAULT_LIMITS, Node, ParseLimits, safe_root

BTCPP_FORMAT = "4"
MAIN_TREE = "MainTree"
METADATA_KEY = "minions_node_type"
"""The metadata field of a ``<TreeNodesModel>`` entry that holds the minions node type."""

_TO_BTCPP = {"Selector": "Fallback", "Sequence": "Sequence"}
_FROM_BTCPP = {
    "Fallback": "Selector",
    "ReactiveFallback": "Selector",
    "Sequence": "Sequence",
    "ReactiveSequence": "Sequence",
}
_LEAF_TAGS = ("Action", "Condition")
_MODEL_TAGS = ("Action", "Condition", "Control", "Decorator", "SubTree")
BUILTINS = frozenset(
    {
        "AlwaysFailure",
        "AlwaysSuccess",
        "Delay",
        "EntryUpdatedAction",
        "EntryUpdatedDecorator",
        "Fallback",
        "ForceFailure",
        "ForceSuccess",
        "IfThenElse",
        "Inverter",
        "KeepRunningUntilFailure",
        "LoopBool",
        "LoopDouble",
        "LoopInt",
        "LoopString",
        "Parallel",
        "ParallelAll",
        "Precondition",
        "ReactiveFallback",
        "ReactiveSequence",
        "Repeat",
        "RetryUntilSuccessful",
        "RunOnce",
        "Script",
        "ScriptCondition",
        "Sequence",
        "SequenceWithMemory",
        "SetBlackboard",
        "SkipUnlessUpdated",
        "Sleep",
        "SubTree",
        "Switch2",
        "Switch3",
        "Switch4",
        "Switch5",
        "Switch6",
        "Timeout",
        "TryCatch",
        "UnsetBlackboard",
        "WaitValueUpdate",
        "WasEntryUpdated",
        "WhileDoElse",
    }
)
"""Node names built into BehaviorTree.CPP 4, which need no ``<TreeNodesModel>`` entry."""

_HEAD = re.compile(
    rb"\A(?:\xef\xbb\xbf)?\s*(?:<\?xml.*?\?>\s*)?(?:<!--.*?-->\s*)*<root[\s/>]", re.DOTALL
)


# -- export -------------------------------------------------------------------------------------


def to_btcpp(
    tree: Node,
    *,
    tree_id: str = MAIN_TREE,
    registry: nodes.NodeRegistry | None = None,
) -> str:
    """``tree`` as a BehaviorTree.CPP v4 document with the ``<TreeNodesModel>`` Groot2 needs.

    A tree whose root is not ``BehaviorTree`` is exported as the one child of the main tree.
    """
    reg = registry or nodes.registry
    if not tree_id:
        raise ConfigError("the BehaviorTree.CPP tree ID must not be empty")
    root = etree.Element("root", BTCPP_format=BTCPP_FORMAT, main_tree_to_execute=tree_id)
    main = etree.SubElement(root, "BehaviorTree", ID=tree_id)
    if tree.kind == "BehaviorTree":
        _set_attrs(main, tree, "/BehaviorTree")
        body = tree.children
    else:
        body = (tree,)
    model: dict[tuple[str, str], etree._Element] = {}
    for index, child in enumerate(body):
        _export(child, main, f"/BehaviorTree/{child.kind}[{index + 1}]", reg, model)
    models = etree.SubElement(root, "TreeNodesModel")
    for key in sorted(model):
        models.append(model[key])
    etree.indent(root, space="  ")
    return etree.tostring(root, encoding="unicode") + "\n"


def _export(
    node: Node,
    parent: etree._Element,
    path: str,
    reg: nodes.NodeRegistry,
    model: dict[tuple[str, str], etree._Element],
) -> None:
    kind = reg.get(node.kind)
    is_leaf = kind.is_leaf if kind is not None else not node.children
    if is_leaf:
        tag = "Condition" if node.kind == "Condition" else "Action"
        name = (node.text or "").strip()
        elem = etree.SubElement(parent, tag, ID=name)
        _set_attrs(elem, node, path)
        if (tag, name) not in model:
            entry = etree.Element(tag, ID=name)
            for key, _ in node.attrs:
                etree.SubElement(entry, "input_port", name=key)
            fields = etree.SubElement(entry, "MetadataFields")
            etree.SubElement(fields, "Metadata", {METADATA_KEY: node.kind})
            model[(tag, name)] = entry
        return
    tag = _TO_BTCPP.get(node.kind, node.kind)
    if node.kind not in _TO_BTCPP and tag in (*_LEAF_TAGS, "BehaviorTree", "root"):
        raise ConfigError(
            f"{path}: a node kind named {tag!r} cannot be exported to "
            "BehaviorTree.CPP, where that tag means something else"
        )
    elem = etree.SubElement(parent, tag)
    _set_attrs(elem, node, path)
    if tag not in BUILTINS:
        one_child = kind is not None and kind.max_children == 1
        model_tag = "Decorator" if one_child else "Control"
        model.setdefault((model_tag, tag), etree.Element(model_tag, ID=tag))
    counts: dict[str, int] = {}
    for child in node.children:
        counts[child.kind] = counts.get(child.kind, 0) + 1
        _export(child, elem, f"{path}/{child.kind}[{counts[child.kind]}]", reg, model)


def _set_attrs(elem: etree._Element, node: Node, path: str) -> None:
    for key, value in node.attrs:
        if key == "ID":
            raise ConfigError(f"{path}: the attribute 'ID' is BehaviorTree.CPP's own; rename it")
        elem.set(key, value)


# -- import -------------------------------------------------------------------------------------


def is_btcpp(text: str | bytes) -> bool:
    """Whether ``text`` looks like a BehaviorTree.CPP document (its root element is ``<root>``)."""
    data = text.encode("utf-8") if isinstance(text, str) else text
    return _HEAD.match(data[:65536]) is not None


def from_btcpp(
    text: str | bytes,
    *,
    primitives: PrimitiveSet | type | object | None = None,
    tree_id: str | None = None,
    limits: ParseLimits = DEFAULT_LIMITS,
) -> Node:
    """The minions tree of a BehaviorTree.CPP (v4, or v3) document: its main tree, or ``tree_id``.

    Raises :class:`~minions.core.errors.TreeParseError` (with a line) for unsafe or malformed XML
    and for documents that are not BehaviorTree.CPP trees.
    """
    root = _safe_root(text, limits)
    pset = None if primitives is None else primitives_of(primitives)
    trees: dict[str, etree._Element] = {}
    for index, elem in enumerate(root.iterchildren("BehaviorTree")):
        trees.setdefault(elem.get("ID") or f"BehaviorTree_{index}", elem)
    if not trees:
        raise TreeParseError(
            "a BehaviorTree.CPP document needs a <BehaviorTree> under <root>", line=_line(root)
        )
    wanted = tree_id or root.get("main_tree_to_execute")
    if wanted is None:
        if len(trees) > 1:
            raise TreeParseError(
                f"the document has {len(trees)} trees ({', '.join(sorted(trees))}) and no "
                "main_tree_to_execute; name one"
            )
        wanted = next(iter(trees))
    if wanted not in trees:
        raise TreeParseError(
            f"no <BehaviorTree ID={wanted!r}>; the document has: {', '.join(sorted(trees))}"
        )
    model = _read_model(root)
    state = _Import(trees, model, pset, limits)
    main = trees[wanted]
    attrs = _attrs(main)
    children = tuple(state.convert(child, 2, (wanted,)) for child in _elements(main))
    return Node("BehaviorTree", children, None, attrs, _line(main))


def _safe_root(text: str | bytes, limits: ParseLimits) -> etree._Element:
    root, _ = safe_root(text, limits=limits, root="root")
    if root.tag != "root":
        raise TreeParseError(
            f"a BehaviorTree.CPP document's root element is <root>, found <{root.tag}>",
            line=_line(root),
        )
    return root


def _read_model(root: etree._Element) -> dict[str, dict[str, str | None]]:
    """``ID -> {model tag: minions node type or None}`` from ``<TreeNodesModel>``."""
    model: dict[str, dict[str, str | None]] = {}
    for section in root.iterchildren("TreeNodesModel"):
        for entry in _elements(section):
            node_id = entry.get("ID")
            if entry.tag not in _MODEL_TAGS or not node_id:
                continue
            meta = None
            for field in entry.iter("Metadata"):
                meta = meta or field.get(METADATA_KEY)
            model.setdefault(node_id, {}).setdefault(str(entry.tag), meta)
    return model


def _line(elem: etree._Element) -> int | None:
    line = elem.sourceline  # lxml-stubs type it loosely
    return line if isinstance(line, int) else None


def _elements(elem: etree._Element) -> list[etree._Element]:
    return [child for child in elem if isinstance(child.tag, str)]


def _attrs(elem: etree._Element, skip: str = "ID") -> tuple[tuple[str, str], ...]:
    return tuple(sorted((str(k), str(v)) for k, v in elem.attrib.items() if k != skip))


class _Import:
    def __init__(
        self,
        trees: dict[str, etree._Element],
        model: dict[str, dict[str, str | None]],
        pset: PrimitiveSet | None,
        limits: ParseLimits,
    ) -> None:
        self.trees = trees
        self.model = model
        self.pset = pset
        self.limits = limits
        self.count = 0

    def convert(self, elem: etree._Element, depth: int, stack: tuple[str, ...]) -> Node:
        self.count += 1
        line = _line(elem)
        if self.count > self.limits.max_nodes:
            raise TreeParseError(f"more than {self.limits.max_nodes:,} nodes", line=line)
        if depth > self.limits.max_depth:
            raise TreeParseError(f"nesting deeper than {self.limits.max_depth} levels", line=line)
        tag = str(elem.tag)
        if tag.startswith("{"):
            raise TreeParseError(f"namespaced tag {tag!r} is not a node", line=line)
        if tag == "SubTree":
            return self._subtree(elem, depth, stack)
        if tag in _LEAF_TAGS:
            node_id = elem.get("ID")
            if node_id is None:
                raise TreeParseError(f"<{tag}> needs an ID attribute", line=line)
            return self._leaf(tag, node_id, _attrs(elem), line)
        if tag in ("Control", "Decorator"):
            node_id = elem.get("ID")
            if not node_id:
                raise TreeParseError(f"<{tag}> needs an ID attribute", line=line)
            tag = node_id
        elif not _elements(elem) and tag not in _FROM_BTCPP:
            declared = self.model.get(tag, {})
            for leaf_tag in ("Condition", "Action"):
                if leaf_tag in declared:  # compact notation: <is_good_part_detected/>
                    return self._leaf(leaf_tag, tag, _attrs(elem, skip=""), line)
        kind = _FROM_BTCPP.get(tag, tag)
        children = tuple(self.convert(child, depth + 1, stack) for child in _elements(elem))
        skip = "ID" if elem.tag in ("Control", "Decorator") else ""
        return Node(kind, children, None, _attrs(elem, skip=skip), line)

    def _leaf(
        self, tag: str, node_id: str, attrs: tuple[tuple[str, str], ...], line: int | None
    ) -> Node:
        kind = self.model.get(node_id, {}).get(tag)
        if kind is None and self.pset is not None:
            prim = self.pset.get(node_id)
            if prim is not None and (prim.node_type == "Condition") == (tag == "Condition"):
                kind = prim.node_type
        if kind is None:
            kind = "Condition" if tag == "Condition" else "ActuatorAction"
        return Node(kind, (), node_id or None, attrs, line)

    def _subtree(self, elem: etree._Element, depth: int, stack: tuple[str, ...]) -> Node:
        node_id = elem.get("ID") or ""
        if node_id not in self.trees:
            raise TreeParseError(
                f"<SubTree ID={node_id!r}> names no tree; the document has: "
                f"{', '.join(sorted(self.trees))}",
                line=_line(elem),
            )
        if node_id in stack:
            raise TreeParseError(
                f"SubTree {node_id!r} includes itself: {' -> '.join((*stack, node_id))}",
                line=_line(elem),
            )
        body = _elements(self.trees[node_id])
        if len(body) != 1:
            raise TreeParseError(
                f"<BehaviorTree ID={node_id!r}> must have exactly one child",
                line=_line(self.trees[node_id]),
            )
        return self.convert(body[0], depth, (*stack, node_id))
