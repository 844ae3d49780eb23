"""Mutations of behavior trees that stay inside the grammar.

Operators (each drawn with a seeded generator):

* ``leaf`` — a leaf's primitive replaced by another primitive of the same node kind;
* ``insert`` — a new child put into a composite: a random leaf, or a subtree taken from a donor
  (another good tree, or a fresh sample from the grammar);
* ``delete`` — a child removed from a composite that has more than one;
* ``swap`` — two children of a composite exchanged (priority order matters in a Selector);
* ``graft`` — a subtree replaced by a donor subtree;
* ``merge`` — the children of a donor's top composite spliced into the tree's top composite (a
  tree that stores good parts and one that bins scrap make one that does both).

A mutant is kept only when the :class:`~minions.core.validate.Validator` accepts it, so every tree a
search proposes is one the grammar derives and the agent can run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from minions import Grammar, Node, PrimitiveSet, Validator

Path = tuple[int, ...]
OPERATORS = ("leaf", "insert", "delete", "swap", "graft", "merge")
WEIGHTS = (0.25, 0.25, 0.1, 0.1, 0.1, 0.2)


def paths(tree: Node, prefix: Path = ()) -> list[tuple[Path, Node]]:
    """Every node of ``tree`` with its path (child indices from the root)."""
    out = [(prefix, tree)]
    for i, child in enumerate(tree.children):
        out.extend(paths(child, (*prefix, i)))
    return out


def get(tree: Node, path: Path) -> Node:
    for i in path:
        tree = tree.children[i]
    return tree


def replace(tree: Node, path: Path, new: Node | None) -> Node:
    """``tree`` with the node at ``path`` replaced by ``new`` (None removes it)."""
    if not path:
        assert new is not None
        return new
    head, rest = path[0], path[1:]
    kids = list(tree.children)
    if rest:
        kids[head] = replace(kids[head], rest, new)
    elif new is None:
        del kids[head]
    else:
        kids[head] = new
    return tree.with_children(tuple(kids))


def insert(tree: Node, path: Path, index: int, new: Node) -> Node:
    """``tree`` with ``new`` inserted as child ``index`` of the node at ``path``."""
    node = get(tree, path)
    kids = list(node.children)
    kids.insert(index, new)
    return replace(tree, path, node.with_children(tuple(kids)))


class Mutator:
    """Proposes valid mutants of trees for one grammar and agent."""

    def __init__(self, grammar: Grammar, primitives: PrimitiveSet) -> None:
        self.grammar = grammar
        self.primitives = primitives
        self.validator = Validator(grammar, primitives)
        self.leaf_kinds = [k for k in grammar.leaf_kinds() if primitives.names(k)]

    def valid(self, tree: Node) -> bool:
        return self.validator.validate(tree).valid

    def _random_leaf(self, rng: np.random.Generator) -> Node:
        kind = self.leaf_kinds[int(rng.integers(len(self.leaf_kinds)))]
        names = self.primitives.names(kind)
        return Node.leaf(kind, names[int(rng.integers(len(names)))])

    def _donor_part(self, donors: Sequence[Node], rng: np.random.Generator) -> Node | None:
        if not donors:
            return None
        donor = donors[int(rng.integers(len(donors)))]
        nodes = paths(donor)[1:]  # not the root
        if not nodes:
            return None
        return nodes[int(rng.integers(len(nodes)))][1]

    def propose(self, tree: Node, rng: np.random.Generator, donors: Sequence[Node] = ()) -> Node:
        """One mutant of ``tree`` (never checked; see :meth:`mutate`)."""
        op = OPERATORS[int(rng.choice(len(OPERATORS), p=WEIGHTS))]
        nodes = paths(tree)
        composites = [(p, n) for p, n in nodes if n.children]
        if op == "leaf":
            leaves = [(p, n) for p, n in nodes if not n.children and n.text]
            if leaves:
                p, leaf = leaves[int(rng.integers(len(leaves)))]
                names = [x for x in self.primitives.names(leaf.kind) if x != leaf.text]
                if names:
                    return replace(tree, p, leaf.with_text(names[int(rng.integers(len(names)))]))
            op = "insert"
        if op == "swap":
            wide = [(p, n) for p, n in composites if len(n.children) >= 2]
            if wide:
                p, node = wide[int(rng.integers(len(wide)))]
                i, j = rng.choice(len(node.children), size=2, replace=False)
                kids = list(node.children)
                kids[int(i)], kids[int(j)] = kids[int(j)], kids[int(i)]
                return replace(tree, p, node.with_children(tuple(kids)))
            op = "insert"
        if op == "delete":
            wide = [(p, n) for p, n in composites if len(n.children) >= 2]
            if wide:
                p, node = wide[int(rng.integers(len(wide)))]
                return replace(tree, (*p, int(rng.integers(len(node.children)))), None)
            op = "insert"
        if op == "merge" and donors and tree.children and tree.children[0].children:
            donor = donors[int(rng.integers(len(donors)))]
            top = tree.children[0]
            if donor.children and donor.children[0].kind == top.kind:
                extra = [c for c in donor.children[0].children if c not in top.children]
                if rng.random() < 0.5:  # its composite children only (a trailing leaf may not fit)
                    extra = [c for c in extra if c.children]
                at = int(rng.integers(len(top.children) + 1))
                spliced = (*top.children[:at], *extra, *top.children[at:])
                return tree.with_children((top.with_children(spliced), *tree.children[1:]))
            op = "graft"
        if op == "graft":
            part = self._donor_part(donors, rng)
            if part is not None and len(nodes) > 1:
                p, _ = nodes[1:][int(rng.integers(len(nodes) - 1))]
                return replace(tree, p, part)
            op = "insert"
        # insert
        if not composites:
            return tree
        p, node = composites[int(rng.integers(len(composites)))]
        new = self._donor_part(donors, rng) if rng.random() < 0.5 else None
        return insert(
            tree, p, int(rng.integers(len(node.children) + 1)), new or self._random_leaf(rng)
        )

    def mutate(
        self,
        tree: Node,
        rng: np.random.Generator,
        donors: Sequence[Node] = (),
        *,
        tries: int = 20,
        max_nodes: int = 40,
    ) -> Node | None:
        """A valid mutant of ``tree`` that differs from it, or None after ``tries`` proposals."""
        for _ in range(tries):
            child = self.propose(tree, rng, donors)
            if child != tree and child.size <= max_nodes and self.valid(child):
                return child
        return None
