"""The generation layer: a task in plain language to a valid tree, with an LLM.

:mod:`~minions.generation.prompts` builds the prompt from the agent's primitives,
:mod:`~minions.generation.models` names model files, :mod:`~minions.generation.backends` runs a
model (llama.cpp, transformers, an OpenAI-compatible server) under the compiled grammar through
the shared decoding step of :mod:`~minions.generation.decoding`, and
:mod:`~minions.generation.generate` (``TreeGenerator``) ties them together: task → prompt →
completion → parse → validate. It builds on :mod:`minions.core` and may use ``sim``; the CLI and
the server sit on top of it.
"""
