"""The llama.cpp backend with the real embedded model, the backend registry, value objects."""

from __future__ import annotations

from pathlib import Path

import pytest

from minions.core.compile import compile_grammar
from minions.core.errors import ConfigError, GrammarError
from minions.core.primitives import load_agent
from minions.core.validate import validate
from minions.generation.backends import (
    BACKENDS,
    Completion,
    Constraint,
    DecodingParams,
    backend_name,
    load_backend,
)
from minions.generation.models import EMBEDDED, resolve_model
from tests.llm_support import llama_backend, llama_gbnf_backend

pytestmark = pytest.mark.slow

ROBOT = load_agent("sim.robot:RobotAgent")
MESSAGES = [
    {"role": "system", "content": "You write XML behavior trees."},
    {"role": "user", "content": "Find good parts and pick them up."},
]


def _robot_constraint() -> Constraint:
    return Constraint.from_compiled(
        compile_grammar(None, ROBOT, format="lark"),
        compile_grammar(None, ROBOT, format="gbnf"),
        nesting_tags=("Selector", "Sequence"),
        leaf_tags=("ActuatorAction", "Condition", "StateAction"),
    )


# ----- value objects ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"temperature": -0.1}, "temperature must be"),
        ({"temperature": float("nan")}, "temperature must be"),
        ({"top_p": 0.0}, "top_p must be in"),
        ({"top_p": 1.5}, "top_p must be in"),
        ({"top_k": -1}, "top_k must be"),
        ({"max_tokens": 0}, "max_tokens must be"),
        ({"seed": -3}, "seed must be"),
        ({"repetition_penalty": 0.9}, "repetition_penalty must be"),
    ],
)
def test_sampling_params_are_checked(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        DecodingParams(**kwargs)  # type: ignore[arg-type]


def test_constraint_and_completion_are_checked() -> None:
    with pytest.raises(ConfigError, match="needs a Lark or a GBNF"):
        Constraint()
    with pytest.raises(ConfigError, match="XML tag names"):
        Constraint(lark='start: "a"', nesting_tags=("<Sequence>",))
    with pytest.raises(ConfigError, match="tokens_forced <= tokens_generated"):
        Completion("x", 1, 2, 0.1, "stop", True)
    with pytest.raises(ConfigError, match="finish_reason"):
        Completion("x", 1, 0, 0.1, "eos", True)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("name", "canonical"),
    [
        ("llama", "llama"),
        ("llama.cpp", "llama"),
        ("transformers", "hf"),
        ("hf", "hf"),
        ("openai", "openai"),
    ],
)
def test_backend_names(name: str, canonical: str) -> None:
    assert backend_name(name) == canonical


def test_unknown_backend_lists_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match="unknown backend 'vllm'; valid: llama, hf, openai"):
        load_backend("vllm")
    assert BACKENDS == ("llama", "hf", "openai")


# ----- models -----------------------------------------------------------------------------------


def test_embedded_default_model_resolves_without_network() -> None:
    ref = resolve_model("default")
    assert ref.kind == "gguf"
    assert ref.path.endswith("SmolLM2-135M-Instruct.Q4_1.gguf")
    assert Path(ref.path).is_file()
    assert resolve_model("smollm2-135m").path == ref.path


def test_gemma_assembles_once_into_the_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MINIONS_CACHE", str(tmp_path))
    first = resolve_model("gemma3-270m")
    assert Path(first.path).parent == tmp_path
    assert Path(first.path).stat().st_size > 100_000_000
    mtime = Path(first.path).stat().st_mtime_ns
    assert resolve_model("gemma3-270m").path == first.path
    assert Path(first.path).stat().st_mtime_ns == mtime  # not rebuilt
    assert not list(tmp_path.glob("*.part"))


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("smollm3", "unknown model 'smollm3': use one of default"),
        ("HuggingFaceTB/SmolLM2-135M", "hf:owner/name to download"),
        ("hf:justaname", "a hub model is hf:owner/name"),
    ],
)
def test_unknown_models_never_download(name: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        resolve_model(name)


def test_model_paths(tmp_path: Path) -> None:
    (tmp_path / "m.bin").write_bytes(b"x")
    with pytest.raises(ConfigError, match=r"not a \.gguf file"):
        resolve_model(str(tmp_path / "m.bin"))
    with pytest.raises(ConfigError, match=r"no config\.json"):
        resolve_model(str(tmp_path))
    (tmp_path / "config.json").write_text("{}")
    assert resolve_model(str(tmp_path)).kind == "hf_dir"
    assert resolve_model("hf:org/model").kind == "hub"
    assert "gemma3-270m" in EMBEDDED
    with pytest.raises(ConfigError, match="needs a GGUF model"):
        load_backend("llama", str(tmp_path))


# ----- llama.cpp --------------------------------------------------------------------------------


def test_constrained_completion_is_a_tree_with_forced_tokens() -> None:
    backend = llama_backend()
    out = backend.generate(
        MESSAGES, grammar=_robot_constraint(), params=DecodingParams(max_tokens=200)
    )
    assert out.constrained and out.finish_reason == "stop"
    assert out.text.lstrip().startswith("<BehaviorTree>")
    assert out.text.rstrip().endswith("</BehaviorTree>")
    assert 0 < out.tokens_forced < out.tokens_generated <= 200
    assert out.seconds > 0 and out.prompt_tokens > 10


def test_chat_template_is_the_models_own() -> None:
    backend = llama_backend()
    assert backend.has_chat_template
    text = backend.render(MESSAGES)
    assert text.startswith("<|im_start|>system\nYou write XML behavior trees.<|im_end|>")
    assert text.endswith("<|im_start|>assistant\n")
    assert backend.render("raw prompt") == "raw prompt"


def test_sampling_is_seeded_and_passed_per_call() -> None:
    backend = llama_backend()
    grammar = _robot_constraint()
    hot = DecodingParams(temperature=1.0, top_k=50, top_p=0.95, seed=7, max_tokens=60)
    a = backend.generate(MESSAGES, grammar=grammar, params=hot)
    b = backend.generate(MESSAGES, grammar=grammar, params=hot)
    assert a.text == b.text
    others = {
        backend.generate(
            MESSAGES, grammar=grammar, params=DecodingParams(temperature=1.0, seed=s, max_tokens=60)
        ).text
        for s in range(4)
    }
    assert len(others) > 1


def test_generate_batch_gives_one_completion_per_prompt() -> None:
    backend = llama_backend()
    outs = backend.generate_batch(
        [MESSAGES, "<BehaviorTree>"],
        grammar=_robot_constraint(),
        params=DecodingParams(max_tokens=40),
    )
    assert len(outs) == 2 and all(o.constrained for o in outs)


def test_token_limit_is_a_clean_length_finish() -> None:
    out = llama_backend().generate(
        MESSAGES, grammar=_robot_constraint(), params=DecodingParams(max_tokens=5)
    )
    assert out.finish_reason == "length"
    assert out.tokens_generated == 5


def test_budget_closes_the_tree_before_the_limit() -> None:
    # a greedy small model repeats sequences; near the budget the tree is closed instead
    out = llama_backend().generate(
        MESSAGES, grammar=_robot_constraint(), params=DecodingParams(max_tokens=90)
    )
    assert out.finish_reason == "stop", out.text
    assert out.text.rstrip().endswith("</BehaviorTree>")


def test_unconstrained_generation_is_free_text() -> None:
    out = llama_backend().generate(MESSAGES, params=DecodingParams(max_tokens=30))
    assert not out.constrained and out.tokens_forced == 0
    assert out.finish_reason in ("stop", "length")


@pytest.mark.parametrize(
    ("grammar", "match"),
    [
        (Constraint(lark='start: "<BehaviorTree>" missing_rule'), "grammar"),
        (Constraint(gbnf='root ::= "a" undefined-rule'), "GBNF"),
        (Constraint(gbnf='my_rule ::= "a"'), "rule names must match"),
        (Constraint(gbnf='tree ::= "a"'), "no 'root' rule"),
        (Constraint(gbnf='root ::= "a'), "GBNF"),
    ],
)
def test_bad_grammars_are_refused_before_llama_cpp(grammar: Constraint, match: str) -> None:
    with pytest.raises(GrammarError, match=match):
        llama_backend().generate("x", grammar=grammar, params=DecodingParams(max_tokens=2))
    if grammar.gbnf:
        with pytest.raises(GrammarError, match=match):
            llama_gbnf_backend().generate("x", grammar=grammar, params=DecodingParams(max_tokens=2))


def test_gbnf_engine_is_the_llama_cpp_baseline() -> None:
    out = llama_gbnf_backend().generate(
        MESSAGES, grammar=_robot_constraint(), params=DecodingParams(max_tokens=200)
    )
    assert out.constrained and out.tokens_forced == 0
    assert out.finish_reason == "stop", out.text  # greedy: this prompt closes within 200
    assert validate(out.text, primitives=ROBOT).valid


def test_unknown_engine_lists_the_valid_ones() -> None:
    with pytest.raises(ConfigError, match="valid: llguidance, gbnf"):
        load_backend("llama", engine="outlines")


def test_prompt_longer_than_the_context_is_an_error() -> None:
    from minions.core.errors import BackendError

    with pytest.raises(BackendError, match="context holds"):
        llama_backend().generate("word " * 5000, params=DecodingParams(max_tokens=2))


def test_backends_say_whether_they_batch() -> None:
    from minions.generation.backends.hf import TransformersBackend
    from minions.generation.backends.llamacpp import LlamaCppBackend
    from minions.generation.backends.openai_compat import OpenAICompatBackend

    assert TransformersBackend.batched is True
    assert LlamaCppBackend.batched is False
    assert OpenAICompatBackend.batched is False


def test_a_trained_adapter_directory_resolves_over_its_base(tmp_path: Path) -> None:
    from minions.generation.models import resolve_model, smollm2_path

    (tmp_path / "minions.json").write_text('{"base": "smollm2-135m", "prompt_format": "compact"}')
    ref = resolve_model(str(tmp_path))
    assert ref.adapter == str(tmp_path) and ref.prompt_format == "compact"
    assert ref.path == str(smollm2_path()) and ref.kind == "gguf"
    (tmp_path / "minions.json").write_text('{"prompt_format": "compact"}')
    with pytest.raises(ConfigError, match="needs a 'base'"):
        resolve_model(str(tmp_path))
    assert resolve_model("smollm2-135m").adapter is None


@pytest.mark.parametrize(
    ("seqs", "expected"),
    [
        (([1, 2, 3],), 3),
        (([1, 2, 3], [1, 2, 4]), 2),
        (([1, 2, 3], [1, 2]), 2),
        (([1, 2, 3], [1, 2, 3, 4], [1, 9]), 1),
        (([5], [6]), 0),
        (([], [1]), 0),
    ],
)
def test_shared_prefix(seqs: tuple[list[int], ...], expected: int) -> None:
    from minions.generation.decoding.prefix import shared_prefix

    assert shared_prefix(*seqs) == expected
