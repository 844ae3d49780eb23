"""``loss_on="choices"``: the SFT loss on the tree tokens the robot's grammar leaves open, with
the embedded model's own tokenizer and llguidance's forced bytes (``trainers.data.ChoiceMask``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from minions import ConfigError
from sim.envs.zones.robot import ZoneRobot
from trainers.config import AdaptConfig, SFTConfig
from trainers.data import ChoiceMask, Row, RowEncoder
from trainers.rft import sft_config

pytestmark = pytest.mark.slow

PATROL = (
    "<BehaviorTree><Sequence><StateAction>state_seek_east_zone</StateAction>"
    "<Condition>is_neighbour_near</Condition>"
    "<StateAction>state_move_away_from_neighbours</StateAction></Sequence></BehaviorTree>"
)


@pytest.fixture(scope="module")
def tokenizer() -> object:
    from minions.generation.backends.hf import load_pretrained

    tok, _ = load_pretrained("smollm2-135m")
    return tok


def _pieces(tok: object, ids: list[int], mask: list[int], keep: int) -> list[str]:
    return [tok.decode([i]) for i, m in zip(ids, mask, strict=True) if m == keep]  # type: ignore[attr-defined]


def test_forced_tokens_are_input_only_and_choices_are_targets(tokenizer: object) -> None:
    ids = tokenizer(PATROL, add_special_tokens=False)["input_ids"]  # type: ignore[operator]
    mask = ChoiceMask(tokenizer, ZoneRobot)(ids)
    chosen = "".join(_pieces(tokenizer, ids, mask, 1))
    forced = "".join(_pieces(tokenizer, ids, mask, 0))
    # the decisions: which composite, which leaf kind, which primitive, another child or close
    for word in ("Sequence", "State", "Condition", "seek", "east", "neigh", "move", "away"):
        assert word in chosen, (word, chosen)
    # what the grammar forces: the rest of a tag or a name once it is chosen
    for word in ("Behavior", "Action>", "zone", "</"):
        assert word in forced, (word, forced)
    assert 0 < sum(mask) < len(ids) // 2


def test_the_encoder_puts_the_loss_on_the_choices_only_when_asked(tokenizer: object) -> None:
    row = Row(prompt="Patrol the east zone.", tree=PATROL, task="cover:east", style="layman")
    full = RowEncoder(tokenizer, agent=ZoneRobot).encode(row, 0)
    choices = RowEncoder(tokenizer, agent=ZoneRobot, loss_on="choices").encode(row, 0)
    assert full["input_ids"] == choices["input_ids"]  # the same text, only the targets differ
    n_prompt = full["completion_mask"].index(1)
    assert choices["completion_mask"][:n_prompt] == [0] * n_prompt
    assert sum(full["completion_mask"]) == len(full["input_ids"]) - n_prompt
    assert 0 < sum(choices["completion_mask"]) < sum(full["completion_mask"])
    assert choices["completion_mask"][-1] == 0  # the end of the turn: the grammar stops there


def test_a_tree_the_grammar_refuses_keeps_the_loss_on_every_token(tokenizer: object) -> None:
    foraging = (
        "<BehaviorTree><Sequence><ActuatorAction>pick_up_part</ActuatorAction></Sequence>"
        "</BehaviorTree>"
    )
    choice = ChoiceMask(tokenizer, ZoneRobot)  # the zones robot has no pick_up_part
    ids = tokenizer(foraging, add_special_tokens=False)["input_ids"]  # type: ignore[operator]
    assert choice(ids) == [1] * len(ids) and choice.refused == 1


def test_loss_on_is_checked_and_reaches_each_iterations_sft() -> None:
    with pytest.raises(ConfigError, match="loss_on"):
        SFTConfig(output_dir="x", loss_on="everything")
    with pytest.raises(ConfigError, match="loss_on"):
        AdaptConfig(tasks=("find",), output_dir="x", loss_on="nope")
    with pytest.raises(ConfigError, match="loss_on"):
        RowEncoder(object(), loss_on="nope")
    cfg = AdaptConfig(tasks=("find",), output_dir="x", loss_on="choices")
    assert sft_config(cfg, Path("x/m"), "smollm2-135m").loss_on == "choices"
