"""The decoding step every backend shares: constraint, sampling, budget and wrap-up, prefix.

:mod:`~minions.generation.decoding.params` (``DecodingParams``: how tokens are picked) and
:mod:`~minions.generation.decoding.constraint` (``Constraint``: the grammar, as Lark and GBNF)
are what a caller hands a backend;
:mod:`~minions.generation.decoding.guidance` checks a grammar before an engine sees it, builds
llguidance matchers (cached per grammar) and closes a tree within the token budget (``WrapUp``);
:mod:`~minions.generation.decoding.sampler` holds greedy, top-k, top-p and repetition penalty in
numpy and ``SequenceDecoder``, the one step each decoding loop runs per token: mask, sample,
append forced tokens, stop or hit the length; :mod:`~minions.generation.decoding.prefix_store`
keeps the evaluated prompt prefix (the system prompt and the shots) on disk, checked, for the
llama.cpp and transformers backends, and :mod:`~minions.generation.decoding.prefix` measures how
much of a prompt a kept prefix covers (``shared_prefix``, for every backend's cache).
"""
