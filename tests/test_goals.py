"""Goals-first models: the library file, the two-step decoding on the real model, the build.

The generator tests run the embedded SmolLM2 base with the shipped Zones tree adapter's weights
in a model directory that carries a small goal library: whatever the weights prefer, the goals
grammar lets them write only the library's goal strings, so every tree is the library's.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from minions.core.errors import ConfigError
from minions.core.tree import parse_xml
from minions.generation.goals import LIBRARY_FILE, GoalLibrary
from minions.generation.models import SHIPPED_ADAPTER

ZONES = SHIPPED_ADAPTER.parent / "zones-smollm2"  # the shipped Zones tree-writing adapter
EAST = (
    "<BehaviorTree><Sequence><StateAction>state_seek_east_zone</StateAction></Sequence>"
    "</BehaviorTree>"
)
WEST = (
    "<BehaviorTree><Selector><Sequence><Condition>is_near_hazard</Condition>"
    "<StateAction>state_flee_hazard</StateAction></Sequence>"
    "<StateAction>state_seek_west_zone</StateAction></Selector></BehaviorTree>"
)


def _library(**trees: str) -> GoalLibrary:
    return GoalLibrary(env="Zones-v0", trees=trees)


def test_a_library_round_trips_and_its_grammar_admits_exactly_its_goal_strings(
    tmp_path: Path,
) -> None:
    llguidance = pytest.importorskip("llguidance")
    lib = GoalLibrary(env="Zones-v0", trees={"cover:east": EAST, "aggregate:west": WEST})
    path = lib.save(tmp_path / LIBRARY_FILE)
    back = GoalLibrary.load(path)
    assert back == lib and back.tree(" cover:east ") == EAST and back.tree("cover:west") is None
    grammar = llguidance.LLMatcher.grammar_from_lark(lib.constraint.lark)
    assert not llguidance.LLMatcher.validate_grammar(grammar)
    # the Lark text lists the goal strings as literals and nothing else
    assert lib.constraint.lark == 'start: "aggregate:west" | "cover:east"\n'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("not json", "cannot read"),
        ("[1, 2]", "an object with 'env' and 'trees'"),
        ('{"trees": {"cover:east": "<BehaviorTree/>"}}', "names no environment"),
        ('{"env": "Zones-v0", "trees": {}}', "at least one goal string"),
        ('{"env": "Zones-v0", "trees": {"cover:east": ""}}', "no tree for"),
        ('{"env": "Zones-v0", "trees": {"cover:east\\" | /x/": "<B/>"}}', "goal strings may"),
    ],
)
def test_a_broken_library_is_a_clear_error(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / LIBRARY_FILE
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        GoalLibrary.load(path)


def _goals_model(tmp_path: Path, lib: GoalLibrary) -> Path:
    """The shipped Zones adapter's files with a goal library beside them."""
    if not (ZONES / "minions.json").is_file():
        pytest.fail(f"the shipped Zones adapter is missing ({ZONES}): the product is broken")
    model = tmp_path / "goals-model"
    model.mkdir()
    for name in ("minions.json", "adapter.gguf", "adapter_config.json"):
        shutil.copyfile(ZONES / name, model / name)
    lib.save(model / LIBRARY_FILE)
    return model


@pytest.fixture(scope="module")
def goals_backend(tmp_path_factory: pytest.TempPathFactory) -> object:
    pytest.importorskip("llama_cpp")
    from minions.generation.backends import load_backend

    model = _goals_model(
        tmp_path_factory.mktemp("goals"), _library(**{"cover:east": EAST, "aggregate:west": WEST})
    )
    return load_backend("llama", str(model), n_threads=2)


def test_a_goals_first_model_answers_with_its_library_tree(goals_backend: object) -> None:
    from minions.generation.generate import TreeGenerator
    from trainers.datasets.tasks import agent_of

    gen = TreeGenerator(goals_backend, agent=agent_of("Zones-v0"), env="Zones-v0")  # type: ignore[arg-type]
    assert gen.goals is not None
    for task in ("Patrol the east zone.", "All robots to the west zone."):
        out = gen.generate(task)
        assert out.valid, out.reason
        goals = out.extra["goals"]
        assert goals in {"cover:east", "aggregate:west"}
        assert out.tree == parse_xml(gen.goals.trees[goals])
        assert out.to_dict()["goals"] == goals and out.constrained
        assert 0 < out.tokens_generated <= 48
    many = gen.generate_many(["Patrol the east zone.", "All robots to the west zone."])
    assert [g.extra["goals"] for g in many] == [
        gen.generate("Patrol the east zone.").extra["goals"],
        gen.generate("All robots to the west zone.").extra["goals"],
    ]


def test_a_goals_first_model_for_another_world_is_refused(goals_backend: object) -> None:
    from minions.generation.generate import TreeGenerator

    with pytest.raises(ConfigError, match="for Zones-v0, not Foraging-v1"):
        TreeGenerator(goals_backend, env="Foraging-v1")  # type: ignore[arg-type]


def test_a_library_tree_the_robot_cannot_run_is_reported_not_run(tmp_path: Path) -> None:
    pytest.importorskip("llama_cpp")
    from minions.generation.backends import load_backend
    from minions.generation.generate import TreeGenerator
    from trainers.datasets.tasks import agent_of

    foraging_tree = (
        "<BehaviorTree><Sequence><StateAction>state_seek_source_area</StateAction></Sequence>"
        "</BehaviorTree>"
    )
    backend = load_backend(
        "llama", str(_goals_model(tmp_path, _library(**{"cover:east": foraging_tree}))), n_threads=2
    )
    gen = TreeGenerator(backend, agent=agent_of("Zones-v0"), env="Zones-v0")
    out = gen.generate("Patrol the east zone.")
    assert out.extra["goals"] == "cover:east"
    assert not out.valid and "state_seek_source_area" in (out.reason or "")


def test_unconstrained_goals_outside_the_library_are_an_invalid_answer(
    goals_backend: object,
) -> None:
    from minions.generation.generate import TreeGenerator
    from trainers.datasets.tasks import agent_of

    gen = TreeGenerator(
        goals_backend,  # type: ignore[arg-type]
        agent=agent_of("Zones-v0"),
        env="Zones-v0",
        constrain=False,
    )
    out = gen.generate("Write a poem about the sea.")
    if out.extra["goals"] in {"cover:east", "aggregate:west"}:
        assert out.valid
    else:
        assert not out.valid and "not in this model's library" in (out.reason or "")


def test_a_goals_first_model_is_not_trained_on_nor_exported(tmp_path: Path) -> None:
    from trainers.config import SFTConfig
    from trainers.export import export
    from trainers.sft import trained_adapter

    model = _goals_model(tmp_path, _library(**{"cover:east": EAST}))
    with pytest.raises(ConfigError, match="goals-first model"):
        trained_adapter(str(model), SFTConfig(model="smollm2-135m"))
    with pytest.raises(ConfigError, match="goals-first model"):
        export(model, tmp_path / "out.gguf", format="gguf")


def test_goal_rows_never_hold_a_test_prompt_and_answer_compositions() -> None:
    from trainers.datasets.leakage import is_near
    from trainers.goals import GoalsConfig, canonical, goal_rows, suite_specs, test_prompts

    cfg = GoalsConfig(per_style=2)
    tasks = suite_specs(cfg)
    held = test_prompts(cfg.suite)
    rows = goal_rows(tasks, cfg, skip=held)
    assert {a for _, a in rows} == {canonical(t.name, cfg.env) for t in tasks}
    assert len(tasks) == 22 and len(rows) >= 22 * 2
    for text, _ in rows:
        assert text not in held
        assert not any(is_near(text, h) for h in held)
    assert len(suite_specs(GoalsConfig(specs="train"))) == 13


def test_foraging_goal_rows_speak_the_extra_registers_and_never_leak() -> None:
    """Foraging's writer has short forms and chatty talk beside the three styles (a typo now
    and then); every row still names its task's goals and is no test prompt's near-copy."""
    import numpy as np

    from sim.phrases import EXTRA_STYLES, STYLES
    from sim.tasks import prompt_styles, prompt_writer
    from trainers.datasets.leakage import is_near, tokens
    from trainers.goals import GoalsConfig, goal_rows, suite_specs, test_prompts

    assert prompt_styles("Foraging-v1") == STYLES + EXTRA_STYLES
    assert prompt_styles("Zones-v0") == STYLES  # its own clauses: the three styles only
    cfg = GoalsConfig(env="Foraging-v1", per_style=2)
    tasks = suite_specs(cfg)
    held = test_prompts(cfg.suite)
    rows = goal_rows(tasks, cfg, skip=held)
    assert len(rows) >= len(tasks) * 2 * len(STYLES + EXTRA_STYLES) - 4
    blocked = [tokens(h) for h in held]
    for text, _ in rows:
        assert text not in held and not any(is_near(tokens(text), b) for b in blocked)
    write = prompt_writer("Foraging-v1")
    rng = np.random.default_rng(0)
    short = [write("good:waste,scrap:storage", "terse", rng) for _ in range(20)]
    assert max(len(t.split()) for t in short) <= 14 and len(set(short)) >= 15
    talk = [write("!good,scrap:source", "chatty", rng) for _ in range(20)]
    assert min(len(t.split()) for t in talk) >= 8 and len(set(talk)) == 20
    # a part type the task does not name must stay put too (moving it is a side effect): the
    # extra registers say so now and then, the paper styles never
    scrap = ("scrap", "junk", "debris", "broken", "damaged", "bad ones")
    for style, low, high in (("terse", 0.1, 0.7), ("chatty", 0.1, 0.7), ("layman", 0, 0)):
        said = [write("good:waste", style, rng).lower() for _ in range(60)]
        share = sum(any(w in t for w in scrap) for t in said) / len(said)
        assert low <= share <= high, (style, share)
    with pytest.raises(ConfigError, match="unknown prompt style"):
        write("find", "shouting", rng)
    with pytest.raises(ConfigError, match="unknown prompt style"):
        prompt_writer("Zones-v0")("disperse", "terse", rng)


def test_foraging_train_specs_keep_their_composed_tree_and_test_specs_are_searched() -> None:
    """Where the world composes readable trees (foraging), a train spec's tree is the composed
    one that succeeds on every final seed and the search starts from the train tasks' composed
    trees; a test spec is never composed for: its tree is the search's."""
    from dataclasses import replace

    from trainers.goals import GoalsConfig, canonical, composed_start, search_library, suite_specs

    cfg = GoalsConfig(
        env="Foraging-v1",
        tasks=("good:waste",),
        initial=8,
        generations=1,
        children=2,
        search_seeds=(0,),
        rounds=1,
    )
    tasks = suite_specs(cfg)
    train = {str(canonical(t.name, cfg.env)) for t in tasks if t.split == "train"}
    start, donors = composed_start(tasks, cfg)
    assert set(start) <= train and len(start) >= len(train) - 2
    assert "good:waste" not in start and all(f.success_rate == 1.0 for f in start.values())
    assert len(donors) >= len(train) and all(parse_xml(x) for x in donors)
    specs = sorted({str(canonical(t.name, cfg.env)) for t in tasks})
    lib = search_library(specs, cfg, progress=False, start=start, donors=donors)
    found = lib.info["found"]
    assert found["good:waste"]["source"] == "search"
    assert all(found[s]["source"] == "composed" for s in start)
    assert lib.info["donors"] == len(donors)
    assert composed_start(tasks, replace(cfg, composed=False)) == ({}, [])
    zones = GoalsConfig()  # no composer: everything comes from the search
    assert composed_start(suite_specs(zones), zones) == ({}, [])


def test_train_goals_builds_a_model_run_serves_and_resume_keeps_it(tmp_path: Path) -> None:
    pytest.importorskip("peft")
    pytest.importorskip("llama_cpp")
    from minions.cli import main

    out = tmp_path / "goals"
    tiny = [
        "train", "goals", "-o", str(out), "--specs", "train", "--per-style", "1",
        "--epochs", "0.5", "--initial", "16", "--generations", "1", "--children", "2",
        "--search-seeds", "0", "--retry-seeds", "1", "--retry-keep", "2",
    ]  # fmt: skip
    assert main(tiny) == 0
    lib = GoalLibrary.load(out / LIBRARY_FILE)
    assert len(lib.trees) == 13 and lib.env == "Zones-v0"
    assert (out / "adapter.gguf").is_file() and (out / "search-cache.jsonl").is_file()
    build = json.loads((out / "goals-build.json").read_text())
    assert build["config"]["specs"] == "train" and build["config"]["retry_seeds"] == [1]
    assert all(0 <= f["judge_success"] <= 1 for f in lib.info["found"].values())
    rounds = lib.info["search"]["rounds"]
    assert all(r["seeds"] == ([0] if r["round"] == 1 else [1]) for r in rounds)
    adapter_time = (out / "adapter.gguf").stat().st_mtime_ns
    assert main(tiny) == 2  # a written directory is not overwritten without --resume
    assert main([*tiny, "--resume"]) == 0  # the adapter kept, the search replayed from its cache
    assert (out / "adapter.gguf").stat().st_mtime_ns == adapter_time
    assert GoalLibrary.load(out / LIBRARY_FILE).trees == lib.trees
    assert (
        main(["generate", "Patrol the west zone.", "--env", "Zones-v0", "--model", str(out)]) == 0
    )

    # adapting it to a test task it has no goal string for: only that one is searched, the
    # library keeps every tree it had, the adapter trains on (new rows beside a replay)
    adapted = tmp_path / "adapted"
    adapt = [
        "train", "goals", "-o", str(adapted), "--adapt-from", str(out), "--tasks", "cover:east",
        "--per-style", "1", "--epochs", "1", "--initial", "16", "--generations", "1",
        "--children", "2", "--search-seeds", "0", "--retry-seeds", "1", "--retry-keep", "2",
    ]  # fmt: skip
    assert main(adapt) == 0
    new = GoalLibrary.load(adapted / LIBRARY_FILE)
    assert set(new.trees) == {*lib.trees, "cover:east"}
    assert {g: new.trees[g] for g in lib.trees} == lib.trees
    assert new.info["search"]["rounds"][0]["specs"] == ["cover:east"]
    assert set(new.info["found"]) == set(new.trees)
    rows = json.loads((adapted / "goals-train.json").read_text())
    assert rows["new_rows"] > 0 and rows["replay_rows"] == rows["new_rows"]
    build = json.loads((adapted / "goals-build.json").read_text())
    assert build["adapted_from"] == {"model": str(out), "new_specs": ["cover:east"]}
    assert (adapted / "adapter.gguf").read_bytes() != (out / "adapter.gguf").read_bytes()
    meta = json.loads((adapted / "minions.json").read_text())
    assert meta["goals_first"] and meta["adapted_tasks"] == ["cover:east"]
    assert main(["generate", "Cover the east.", "--env", "Zones-v0", "--model", str(adapted)]) == 0
    # nothing left to adapt on: a clear error, nothing written
    again = tmp_path / "again"
    known = [
        "train",
        "goals",
        "-o",
        str(again),
        "--adapt-from",
        str(adapted),
        "--tasks",
        "cover:east",
    ]
    assert main(known) == 2
    assert not again.exists()


def test_the_server_serves_the_zones_default_goals_first_with_two_decoders() -> None:
    """``minions serve --env Zones-v0 --decoders 2``: the shipped goals-first model on both
    decoders; each answer is the library's tree for the goals it names."""
    import asyncio

    httpx = pytest.importorskip("httpx")
    pytest.importorskip("fastapi")
    from minions.generation.models import ENV_ADAPTERS
    from minions.server import ServerSettings, create_app

    model = ENV_ADAPTERS["Zones-v0"]
    lib = GoalLibrary.of_model(model)
    assert lib is not None, f"the shipped Zones-v0 model has no {LIBRARY_FILE}: broken product"
    settings = ServerSettings(
        model=str(model), agent="sim.envs.zones.robot:ZoneRobot", env="Zones-v0", decoders=2
    )
    app = create_app(settings)
    tasks = ["Patrol the east zone.", "All robots to the west zone.", "Flock, avoid the hazard."]

    async def once_loaded() -> tuple[dict[str, object], list[object]]:
        async with app.router.lifespan_context(app):
            transport = httpx.ASGITransport(app=app)
            async with httpx.AsyncClient(
                transport=transport, base_url="http://t", timeout=120
            ) as c:
                for _ in range(600):
                    health = (await c.get("/health")).json()
                    if health["status"] != "loading":
                        break
                    await asyncio.sleep(0.1)
                posts = (c.post("/v1/trees", json={"task": t}) for t in tasks)
                return health, list(await asyncio.gather(*posts))

    health, responses = asyncio.run(once_loaded())
    assert health["status"] == "ok" and health["decoders"] == 2, health
    for r in responses:
        body = r.json()  # type: ignore[attr-defined]
        assert r.status_code == 200 and body["valid"], body  # type: ignore[attr-defined]
        assert parse_xml(body["tree"]) == parse_xml(lib.trees[body["goals"]])
    assert [r.json()["goals"] for r in responses[:2]] == ["cover:east", "aggregate:west"]  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("name", "env"), [("foraging-goals", "Foraging-v1"), ("zones-goals", "Zones-v0")]
)
def test_the_shipped_goals_first_models_resolve_by_name(name: str, env: str) -> None:
    """A missing shipped model fails here (it is the product), never skips."""
    from minions.generation.models import EMBEDDED, SHIPPED_GOALS, resolve_model

    ref = resolve_model(name)
    assert name in EMBEDDED and ref.adapter == str(SHIPPED_GOALS[name])
    lib = GoalLibrary.of_model(ref.adapter)
    assert lib is not None and lib.env == env and len(lib.trees) >= 20


def test_a_later_round_keeps_the_candidate_best_on_the_judge_seeds() -> None:
    """A later round judges each candidate, and the tree it would replace, on training seeds
    200-211: the best candidate replaces the old tree only when it does better there, and a
    tree is weak when it fails a final seed or a judge seed."""
    from trainers.datasets.search import Found
    from trainers.goals import JUDGE_SEEDS, GoalsConfig, _judge, _keep_better, _weak

    def found(xml: str) -> Found:
        return Found("cover:east", xml, 1.0, 1.0, (100,), (), 3)

    cfg, steps, spec = GoalsConfig(), 200, "aggregate:east"
    best = {spec: found(WEST)}
    assert _keep_better(best, {spec: [found(WEST)]}, cfg, steps) == []  # no better: kept
    assert _keep_better(best, {spec: [found(WEST), found(EAST)]}, cfg, steps) == [spec]
    assert best[spec].xml == EAST
    judged = _judge(best, cfg, steps)
    assert judged[spec][0] == 1.0 and not _weak(best[spec], judged[spec])
    assert _weak(best[spec], (1 - 1 / len(JUDGE_SEEDS), 0.9)) and _weak(None, None)
    with pytest.raises(ConfigError, match="evaluation seeds"):
        GoalsConfig(retry_seeds=(0, 1_000_000))


@pytest.mark.parametrize(
    "flags, match",
    [
        (["--retry-seeds", "0,x"], "--retry-seeds takes integers"),
        (["--search-seeds", "one"], "--search-seeds takes integers"),
        (["--retry-seeds", "5,1000000"], "evaluation seeds"),
        (["--retry-keep", "0"], "retry_keep must be >= 1"),
    ],
)
def test_train_goals_refuses_bad_seeds_before_it_trains(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], match: str
) -> None:
    from minions.cli import main

    out = tmp_path / "goals"
    assert main(["train", "goals", "-o", str(out), *flags]) == 2
    assert match in capsys.readouterr().err and not out.exists()


def test_adapt_from_refuses_what_is_not_a_goals_first_model_of_the_world(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from minions.cli import main

    out = tmp_path / "adapted"
    cases = [
        (["--adapt-from", str(ZONES)], "not a goals-first model directory"),  # a tree writer
        (["--adapt-from", str(tmp_path / "nowhere")], "not a goals-first model directory"),
        (["--adapt-from", "foraging-goals"], "a model for Foraging-v1, not Zones-v0"),
        (["--adapt-from", "zones-goals"], "already names every goal string"),
        (["--adapt-from", "zones-goals", "--replay", "-1"], "replay must be >= 0"),
    ]
    for flags, match in cases:
        assert main(["train", "goals", "-o", str(out), "--env", "Zones-v0", *flags]) == 2
        assert match in capsys.readouterr().err and not out.exists()


def test_replay_rows_are_the_models_own_goal_strings_and_never_a_test_prompt() -> None:
    from dataclasses import replace

    from trainers.goals import GoalsConfig, adapt_source, replay_rows, test_prompts

    cfg = GoalsConfig(env="Zones-v0", adapt_from="zones-goals")
    source = adapt_source(cfg)
    assert source.lora_r == 16 and "flock,avoid:hazard" in source.adapted_tasks
    rows = replay_rows(source, cfg, 40, skip=test_prompts(cfg.suite))
    assert len(rows) == 40 and len(set(rows)) == 40
    assert {goals for _, goals in rows} <= set(source.library.trees)
    assert not {text for text, _ in rows} & test_prompts(cfg.suite)
    assert len(replay_rows(source, replace(cfg, replay=0.5), 40)) == 20
    assert len(replay_rows(source, replace(cfg, replay=0.0), 40)) == 0


def test_library_from_takes_the_models_trees_simulated_on_the_final_seeds() -> None:
    from minions.generation.models import SHIPPED_GOALS
    from trainers.goals import GoalsConfig, library_start

    lib = GoalLibrary.of_model(SHIPPED_GOALS["zones-goals"])
    assert lib is not None
    start = library_start(GoalsConfig(library_from="zones-goals"), ["flock", "cover:east", "x:y"])
    assert set(start) == {"flock", "cover:east"}
    for spec, found in start.items():
        assert found.xml == lib.trees[spec] and found.seeds == (100, 101, 102, 103)
        # the same tree on the same seeds: what the build that found it measured
        assert found.success_rate == lib.info["found"][spec]["success"]
    with pytest.raises(ConfigError, match="a library for Foraging-v1, not Zones-v0"):
        library_start(GoalsConfig(library_from="foraging-goals"), ["flock"])
    with pytest.raises(ConfigError, match=r"no goals\.json there"):
        library_start(GoalsConfig(library_from=str(ZONES)), ["flock"])
