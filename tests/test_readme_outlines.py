"""The README's outlines example runs as written, with the embedded model in place of ``path``."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import re
import warnings
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"```python\n(.*?)```", re.DOTALL)


def _outlines_block() -> str:
    blocks = [b for b in BLOCK.findall(README.read_text(encoding="utf-8")) if "CFG(lark)" in b]
    assert len(blocks) == 1, "the README has one outlines example"
    return str(blocks[0])


def test_the_example_uses_the_grammar_the_cli_prints() -> None:
    from minions import compile_grammar, load_agent

    code = _outlines_block()
    assert 'compile_grammar(primitives=robot, format="lark")' in code
    lark = compile_grammar(primitives=load_agent("sim.robot:RobotAgent"), format="lark").text
    assert lark.startswith("// Lark for llguidance")


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("outlines") is None, reason="outlines (the outlines extra)"
)
def test_the_outlines_example_writes_a_valid_tree() -> None:
    from minions import load_backend

    backend = load_backend("hf", "smollm2-135m")  # converts the embedded GGUF once, into the cache
    path = str(backend.lm.config._name_or_path)  # type: ignore[attr-defined]
    assert Path(path, "config.json").is_file()
    code, n = re.subn(r'^path = ".*"', f"path = {path!r}", _outlines_block(), flags=re.M)
    assert n == 1
    out = io.StringIO()
    with contextlib.redirect_stdout(out), warnings.catch_warnings():
        warnings.filterwarnings("ignore", "`torch.jit", DeprecationWarning)
        exec(compile(code, "README.md (outlines example)", "exec"), {})
    assert out.getvalue().strip() == "valid"
