"""The core layer: behavior trees and the grammar model, with no LLM and no simulator.

Trees (:mod:`~minions.core.tree`, :mod:`~minions.core.nodes`), an agent's primitives
(:mod:`~minions.core.primitives`), grammars and their analyses (:mod:`~minions.core.grammar`),
and the three uses of a grammar that must agree: sampling (:mod:`~minions.core.sampling`),
validation (:mod:`~minions.core.validate`) and compilation for constrained decoding
(:mod:`~minions.core.compile`). Around them: the reference interpreter
(:mod:`~minions.core.execute`), tree descriptions for prompts (:mod:`~minions.core.describe`),
pictures (:mod:`~minions.core.render`), BehaviorTree.CPP export (:mod:`~minions.core.btcpp`), and
the error hierarchy every layer raises (:mod:`~minions.core.errors`).

Nothing here imports ``sim``, :mod:`minions.generation`, the CLI or the server
(``tests/test_layers.py``). Users import the public names from :mod:`minions`.
"""
