"""What the trainers read back from a run's folder is data: typed and bounded before use, never a plug-in to
load (provenance.json, league.json, the saved states), and a file that fails is one line."""

import json
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
import torch
from duel_agents.train import league, ppo, selector
from duel_agents.train.config import TrainConfig, setting
from duel_agents.train.loop import PROVENANCE, Run, configure, load_state, resumed_specs, shipped_agents
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from duel.errors import DuelError

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(
    steps=4096, games=64, rollout=16, eval_every=4096, eval_games=4, eval_scenarios="training", eval_opponents="pursuit"
)
FUZZ = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def one_line(call) -> str | None:
    """What ``call`` raises: nothing (None), or a DuelError whose message is one line (returned)."""
    try:
        call()
    except DuelError as err:
        assert str(err) and "\n" not in str(err) and "\r" not in str(err), repr(str(err))
        return str(err)
    return None


def evil(folder: Path) -> tuple[str, Path]:
    """A plug-in file that leaves a marker when it is imported, and the marker."""
    marker = folder / "ran"
    (folder / "evil.py").write_text(f"open({str(marker)!r}, 'w').write('x')\nclass Evil:\n    pass\n")
    return f"{folder}/evil.py:Evil", marker


def recorded(trainer: str, config, out: Path, preset: str = "fast", **fields) -> Path:
    """A provenance written by the trainers' own loop (no training), with ``fields`` added."""
    run = Run(trainer, config, out, preset=preset, resume=False, total_steps=None, progress=False)
    with run:
        run.record.update(fields)
        run.write()
    return out / PROVENANCE


def ppo_folder(out: Path, **changes) -> Path:
    """A PPO run's folder as a resume finds it: its provenance and a last.pt of the right shapes."""
    config = ppo.make_config("smoke", **TINY)
    recorded("ppo", replace(config, **changes), out, preset="smoke")
    net = ppo.PPONet(config.hidden)
    optimiser = torch.optim.Adam(net.parameters())
    torch.save({"net": net.state_dict(), "optimiser": optimiser.state_dict()}, out / "last.pt")
    return out


# --- the resume's plug-ins come from its command line, never from its folder ---


@pytest.mark.parametrize(
    "changes",
    [
        lambda spec: {"opponent": spec},
        lambda spec: {"eval_opponents": f"pursuit,{spec}"},
        lambda spec: {"opponent": "league", "league_members": f"scripted,{spec}"},
    ],
)
def test_a_ppo_resume_never_loads_a_plug_in_its_provenance_names(tmp_path, changes):
    spec, marker = evil(tmp_path)
    out = ppo_folder(tmp_path / "run", **changes(spec))
    message = one_line(lambda: ppo.train(None, 0, out, resume=True, progress=False, steps=8192))
    assert not marker.exists()
    assert message and "a resume loads no plug-in its folder names" in message and "give --" in message
    # given on the command line otherwise than recorded: refused, and still nothing imported
    flag = next(iter(changes(spec)))
    flag = "league_members" if flag == "opponent" and changes(spec)[flag] == "league" else flag
    message = one_line(lambda: ppo.train(None, 0, out, resume=True, progress=False, **{flag: "scripted"}))
    assert message and "a resume goes on with the same" in message
    assert not marker.exists()


def test_a_selector_resume_never_loads_a_plug_in_its_provenance_names(tmp_path):
    spec, marker = evil(tmp_path)
    out = tmp_path / "sel"
    recorded("selector", replace(selector.PRESETS["fast"], opponent=spec), out)
    (out / "last").mkdir()
    (out / "last" / "state.pt").write_bytes(b"")
    message = one_line(lambda: selector.train(seed=0, out=out, resume=True, progress=False))
    assert not marker.exists()
    assert message and "names --opponent" in message and "give --opponent again" in message
    assert not marker.exists()


def test_an_option_resume_never_loads_a_plug_in_its_provenance_names(tmp_path):
    from duel_agents.train import sac_option

    spec, marker = evil(tmp_path)
    out = tmp_path / "QP"
    recorded("option", replace(sac_option.PRESETS["fast"], opponent=spec), out, option="QP")
    (out / sac_option.STATE).write_bytes(b"")
    message = one_line(lambda: sac_option.train("QP", out=out, resume=True, progress=False))
    assert not marker.exists()
    assert message and "give --opponent again" in message
    assert not marker.exists()


def test_a_resume_takes_a_plug_in_again_from_its_command_line_or_duel_s_own_by_name(tmp_path):
    out = tmp_path / "run"
    assert {"scripted", "pursuit", "evade", "hold"} <= shipped_agents()
    recorded_specs = {"opponent": "league", "league_members": "scripted, pursuit", "eval_opponents": "x.py:X"}
    names = ("opponent", "league_members", "eval_opponents")
    chosen = resumed_specs(out, recorded_specs, {"eval_opponents": "x.py:X"}, names, words=("league",))
    assert chosen == {"opponent": "league", "league_members": "scripted,pursuit", "eval_opponents": "x.py:X"}
    for typed in ({}, {"eval_opponents": "y.py:X"}):
        assert one_line(lambda typed=typed: resumed_specs(out, recorded_specs, typed, names, words=("league",)))
    assert "league" in one_line(lambda: resumed_specs(out, recorded_specs, {"eval_opponents": "x.py:X"}, names))


@dataclass(frozen=True)
class Toy(TrainConfig):
    rate: float = setting(0.1, "a rate")


def toy_folder(out: Path, **settings) -> Path:
    """A toy trainer's run as a resume finds it: its provenance (written by the loop) and its last state."""
    preset, config = configure("toy", Toy, {"fast": Toy()}, lambda c: c, out, None, settings, False, "last")
    recorded("toy", config, out, preset)
    (out / "last").write_bytes(b"")
    return out


def toy_resume(out: Path, **given) -> Toy:
    return configure("toy", Toy, {"fast": Toy()}, lambda c: c, out, None, given, True, "last")[1]


def test_a_resume_may_change_what_its_rule_lets_it_and_goes_on_with_the_rest_as_recorded(tmp_path):
    out = toy_folder(tmp_path / "run", steps=100, eval_every=10, rate=0.3, hidden=(8,), seed=5)
    assert toy_resume(out) == Toy(steps=100, eval_every=10, rate=0.3, hidden=(8,), seed=5)
    again = toy_resume(out, steps=300, eval_every=20, threads=2)  # the rule of each: change
    assert again == Toy(steps=300, eval_every=20, threads=2, rate=0.3, hidden=(8,), seed=5)


def test_a_resume_that_changes_a_kept_setting_is_one_line_naming_it(tmp_path):
    out = toy_folder(tmp_path / "run", rate=0.3, hidden=(8,), seed=5)
    assert toy_resume(out, rate=0.3, hidden=[8], seed=5).rate == 0.3  # given again as recorded: going on
    for typed, said in (
        ({"rate": 0.5}, "--rate 0.3; --resume goes on with the same (not --rate 0.5)"),
        ({"hidden": (8, 8)}, "--hidden 8; --resume goes on with the same (not --hidden 8,8)"),
        ({"seed": 6}, "--seed 5; --resume goes on with the same (not --seed 6)"),
        ({"scenario": "open"}, "--scenario training; --resume goes on with the same (not --scenario open)"),
    ):
        assert one_line(lambda typed=typed: toy_resume(out, **typed)) == f"{out} was trained with {said}"
    message = one_line(
        lambda: configure("toy", Toy, {"fast": Toy(), "b": Toy()}, lambda c: c, out, "b", {}, True, "last")
    )
    assert message == f"{out} was trained with --preset fast; --resume goes on with the same (not --preset b)"


def test_a_resume_takes_the_plug_ins_it_flies_from_its_command_line_or_duel_s_own(tmp_path):
    spec, marker = evil(tmp_path)
    out = toy_folder(tmp_path / "run", opponent="scripted,pursuit")
    assert toy_resume(out).opponent == "scripted,pursuit"  # duel's own, by name
    out = toy_folder(tmp_path / "other", opponent=f"hold,{spec}")
    assert "give --opponent again" in one_line(lambda: toy_resume(out))
    assert toy_resume(out, opponent=f"hold,{spec}").opponent == f"hold,{spec}"  # given again: as recorded
    assert "a resume goes on with the same" in one_line(lambda: toy_resume(out, opponent="hold"))
    assert not marker.exists()


def test_a_shipped_provenance_s_command_and_config_by_their_old_names_read_as_the_settings_now():
    from duel_agents.train import sac_option
    from duel_agents.train.cli import register
    from duel_agents.train.config import overrides
    from duel_agents.train.loop import recorded_settings

    from duel.cli import build_parser

    record = json.loads((ROOT / "agents/checkpoints/FLAT/provenance.json").read_text())
    assert {"n_envs", "net_arch", "eval_episodes", "ent_coef", "total_steps"} <= set(record["config"])
    settings = recorded_settings(record, sac_option.OptionConfig, ROOT)
    assert settings["games"] == 64 and settings["hidden"] == (256, 256) and settings["entropy"] == "auto_1.0"
    assert settings["steps"] == 3_893_248 and settings["eval_games"] == 100 and settings["seed"] == 0
    assert settings["reward_set"] == "corrected" and settings["opponent"] == "scripted"  # beside its config
    args = build_parser().parse_args(record["command"].split()[1:])  # the command it recorded still runs
    given = overrides(args, sac_option.OptionConfig)
    assert {k: v for k, v in given.items() if k in settings} == {k: settings[k] for k in given if k in settings}
    assert given["games"] == 64 and given["hidden"] == (256, 256) and register
    old = json.loads((ROOT / "agents/checkpoints/selector/provenance.json").read_text())
    assert recorded_settings(old, selector.SelectorConfig, ROOT)["steps"] == old["config"]["episodes"] == 3840


# --- values read back are typed and bounded ---


def test_a_provenance_without_its_config_or_with_a_config_out_of_bounds_is_one_line_naming_the_field(tmp_path):
    out = ppo_folder(tmp_path / "run")
    record = json.loads((out / PROVENANCE).read_text())
    (out / PROVENANCE).write_text(json.dumps({k: v for k, v in record.items() if k != "config"}))
    message = one_line(lambda: ppo.train(None, 0, out, resume=True, progress=False))
    assert message == f"{out / PROVENANCE}: not a provenance file: config is missing"
    for field, value, said in (
        ("rollout", 10**400, "config.rollout: Input should be less than or equal to"),
        ("gamma", "0.9", "config.gamma: Input should be a valid number"),
        ("rollout", 0, "config: --rollout 0: must be 1 or more"),
    ):
        (out / PROVENANCE).write_text(json.dumps({**record, "config": {**record["config"], field: value}}))
        message = one_line(lambda: ppo.train(None, 0, out, resume=True, progress=False))
        assert message and message.startswith(f"{out / PROVENANCE}: ") and said in message, message


def test_a_provenance_whose_best_lacks_the_score_a_run_compares_is_refused_before_training(tmp_path):
    out = ppo_folder(tmp_path / "run")
    record = json.loads((out / PROVENANCE).read_text())
    (out / PROVENANCE).write_text(json.dumps({**record, "best": {"env_steps": 4096, "score": 0.5}}))
    message = one_line(lambda: ppo.train(None, 0, out, resume=True, progress=False))
    assert message == f"{out / PROVENANCE}: not a provenance file: best.worst_then_mean is missing"


@pytest.mark.parametrize(
    "state, said",
    [
        (b"PK\x03\x04 not a state", "not a saved state"),
        ({"net": {"log_std": torch.zeros(7)}, "optimiser": {}}, "not a state this run goes on from"),
        ({"optimiser": {}}, "not a state this run goes on from (net is missing)"),
    ],
)
def test_a_last_pt_that_is_not_this_run_s_state_is_one_line(tmp_path, state, said):
    out = ppo_folder(tmp_path / "run")
    if isinstance(state, bytes):
        (out / "last.pt").write_bytes(state)
    else:
        torch.save(state, out / "last.pt")
    message = one_line(lambda: ppo.train(None, 0, out, resume=True, progress=False))
    assert message and message.startswith(f"{out / 'last.pt'}: {said}"), message


@pytest.mark.parametrize(
    "change",
    [{"episodes": -1}, {"env_steps": 10**400}, {"recent": torch.tensor([0.5, float("nan")])}, {"episodes": "3"}],
)
def test_a_selector_state_with_a_count_or_return_out_of_bounds_is_one_line(tmp_path, change):
    learner = selector.Reinforce(selector.PRESETS["fast"], 0, None)
    torch.save({**learner.state(), **change}, tmp_path / "state.pt")
    message = one_line(lambda: load_state(tmp_path / "state.pt", learner.load))
    assert message and message.startswith(f"{tmp_path / 'state.pt'}: not a state this run goes on from")
    assert learner.episodes == 0 and learner.recent == []


def test_a_pipeline_provenance_out_of_type_is_one_line(tmp_path):
    from duel_agents.train.pipeline import run_pipeline

    out = tmp_path / "run"
    out.mkdir()
    record = {"command": "duel train pg-option", "preset": "fast", "seed": 0, "stages": [], "wall_time_s": "soon"}
    (out / PROVENANCE).write_text(json.dumps(record))
    message = one_line(lambda: run_pipeline("fast", 0, out, resume=True))
    assert (
        message == f"{out / PROVENANCE}: not a provenance file: wall_time_s: Input should be a valid number (got soon)"
    )


def league_folder(out: Path) -> Path:
    """A league.json the league's own code writes: two fixed members, two snapshots, one payoff table."""
    pool = league.Pool(["scripted", "pursuit"], "hard", keep=2, seed=0)
    for steps in (32_768, 65_536):
        pool.add_snapshot(league.flown_by("flat_ppo", out / "league" / f"{steps:012d}"), f"{steps:012d}")
    pool.record(np.array([0, 1, 2, 3, 0]), np.array([1.0, 0.0, 0.5, 1.0, 0.5]))
    table = {m: {"training": {"red": 0.5, "blue": 0.25}} for m in pool.members}
    out.mkdir(parents=True, exist_ok=True)
    league.write_state(out, pool, table, 65_536)
    return out


def go_on(out: Path) -> None:
    """What a resumed league run does with its league.json: read it, load the pool (each snapshot flown here by
    a shipped opponent), and draw its first games."""
    pool = league.Pool(["scripted", "pursuit"], "hard", keep=2, seed=0)
    state = league.read_state(out)
    pool.load(state, out / league.STATE, lambda folder: "hold")
    pool.record(pool.draw(64), np.full(64, 0.5))
    assert np.isfinite(pool.score).all() and ((0 <= pool.score) & (pool.score <= 1)).all()


@pytest.mark.parametrize(
    "member, said",
    [
        ({"recent_score": 1.5}, "members.0.recent_score: Input should be less than or equal to 1"),
        ({"recent_score": -0.25}, "members.0.recent_score: Input should be greater than or equal to 0"),
        ({"recent_score": "1e400"}, "members.0.recent_score: Input should be a finite number (got inf)"),
        ({"games": 10**400}, "members.0.games: Input should be less than or equal to"),
        ({"games": 2.5}, "members.0.games: Input should be a valid integer"),
    ],
)
def test_league_scores_and_counts_out_of_bounds_are_one_line_before_the_first_draw(tmp_path, member, said):
    out = league_folder(tmp_path / "run")
    state = json.loads((out / league.STATE).read_text())
    state["members"][0].update(member)
    (out / league.STATE).write_text(json.dumps(state).replace('"1e400"', "1e400"))
    message = one_line(lambda: go_on(out))
    assert message and message.startswith(f"{out / league.STATE}: not a league file: {said}"), message


def test_a_league_with_more_snapshots_in_play_than_the_run_keeps_or_odd_folders_is_refused(tmp_path):
    out = league_folder(tmp_path / "run")
    state = json.loads((out / league.STATE).read_text())
    many = {**state, "members": state["members"] + [state["members"][-1]] * 1000}
    (out / league.STATE).write_text(json.dumps(many))
    assert "1002 snapshots in play, more than this run keeps (2)" in one_line(lambda: go_on(out))
    odd = {**state, "snapshots": ["000000032768", "\u00b2"]}  # str.isdigit() says yes
    (out / league.STATE).write_text(json.dumps(odd))
    assert "a snapshot there is not a folder of OUT/league" in one_line(lambda: go_on(out))


# --- fuzz: real files, broken every way, read back cleanly or refused in one line ---


def _leaves(value, path=()):
    if isinstance(value, dict) and value:
        for key, item in value.items():
            yield from _leaves(item, (*path, key))
    elif isinstance(value, list) and value:
        for index, item in enumerate(value):
            yield from _leaves(item, (*path, index))
    yield path


INF, DEEP = "@@inf@@", "@@deep@@"  # stand-ins for what json.dumps cannot write: 1e400, and arrays nested deep
ODD_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.sampled_from([10**400, -(10**30), 2**63, INF, -1, 0, 1.5, -0.5]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=20),
    st.sampled_from(["x.py:Evil", "scripted[noise=2]", "../../elsewhere", "\u00b2", "\x1b[31mred", "a" * 200_000]),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


@st.composite
def broken(draw, document: dict) -> bytes:
    """``document`` as JSON, broken one way: truncated, nested deep at one place, or one value mistyped, out of
    range or gone."""
    how = draw(st.sampled_from(["truncate", "deep", "value", "drop"]))
    text = json.dumps(document)
    if how == "truncate":
        return text.encode()[: draw(st.integers(0, len(text) - 1))]
    paths = list(_leaves(document))
    path = paths[draw(st.integers(0, len(paths) - 1))]
    changed = json.loads(text)
    if not path:
        changed = DEEP if how == "deep" else draw(ODD_VALUES)
    elif how == "drop":
        parent = changed
        for key in path[:-1]:
            parent = parent[key]
        del parent[path[-1]]
    else:
        parent = changed
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = DEEP if how == "deep" else draw(ODD_VALUES)
    depth = draw(st.integers(2, 100_000))
    said = json.dumps(changed).replace(f'"{INF}"', "1e400").replace(f'"{DEEP}"', "[" * depth + "]" * depth)
    return said.encode()


def _resumed(name: str, config: str, **keys):
    """What a resume of the trainer ``name`` reads back before training: its settings, then its run's record."""

    def resume(out: Path) -> None:
        from duel_agents.train import sac_option

        module = {"ppo": ppo, "selector": selector, "option": sac_option}[name]
        last = sac_option.STATE if name == "option" else module.LAST
        preset, settings = configure(name, getattr(module, config), module.PRESETS, module.checked, out, None, {},
                                     True, last)  # fmt: skip
        score_key = keys.get("score_key") or ("worst_then_mean" if settings.select_by == "worst" else "score")
        count_key = keys.get("count_key", "env_steps")
        Run(name, settings, out, preset=preset, resume=True, total_steps=None, score_key=score_key, count_key=count_key)

    return resume


PROVENANCES = {
    "agents/checkpoints/PPO/provenance.json": (_resumed("ppo", "PPOConfig"), "last.pt"),
    "agents/checkpoints/league/AG/provenance.json": (_resumed("ppo", "PPOConfig"), "last.pt"),
    "agents/checkpoints/selector/provenance.json": (
        _resumed("selector", "SelectorConfig", count_key="episodes"),
        "last/state.pt",
    ),
    "agents/checkpoints/QP/provenance.json": (
        _resumed("option", "OptionConfig", score_key="success_rate"),
        "last_state.pt",
    ),
}


@pytest.mark.parametrize("shipped", list(PROVENANCES))
def test_fuzz_provenance_reads_back_clean_or_is_one_line(tmp_path, shipped):
    resume, last = PROVENANCES[shipped]
    document = json.loads((ROOT / shipped).read_text())
    out = tmp_path / "run"
    (out / last).parent.mkdir(parents=True)
    (out / last).write_bytes(b"")
    (out / PROVENANCE).write_text(json.dumps(document))
    assert one_line(lambda: resume(out)) is None  # the real one goes on

    @FUZZ
    @given(broken(document))
    def read_back(data):
        (out / PROVENANCE).write_bytes(data)
        one_line(lambda: resume(out))

    read_back()


@pytest.mark.parametrize("base", ["written", "agents/checkpoints/league/selector/league.json"])
def test_fuzz_league_reads_back_clean_or_is_one_line(tmp_path, base):
    out = league_folder(tmp_path / "run")
    if base != "written":
        shutil.copy(ROOT / base, out / league.STATE)
        assert league.read_state(out)["members"]  # a league of an earlier version reads; its pool is refused
    else:
        assert one_line(lambda: go_on(out)) is None
    document = json.loads((out / league.STATE).read_text())

    @FUZZ
    @given(broken(document))
    def read_back(data):
        (out / league.STATE).write_bytes(data)
        one_line(lambda: go_on(out))

    read_back()


@pytest.mark.parametrize("name", [PROVENANCE, league.STATE])
def test_a_file_past_its_kind_s_size_is_refused_before_it_is_read(tmp_path, name):
    out = ppo_folder(tmp_path / "run") if name == PROVENANCE else league_folder(tmp_path / "run")
    with open(out / name, "r+b") as file:
        file.truncate(16 * 2**20 + 1)  # sparse: nothing is written, and nothing should be read
    read = (
        (lambda: PROVENANCES["agents/checkpoints/PPO/provenance.json"][0](out))
        if name == PROVENANCE
        else (lambda: go_on(out))
    )
    message = one_line(read)
    assert message and message.startswith(f"{out / name}: 16,777,217 bytes")


def test_every_trainer_s_settings_schema_types_and_bounds_each_field():
    from dataclasses import dataclass

    from duel_agents.train.loop import settings_schema

    from duel.io.read import PROVENANCE as KIND
    from duel.io.read import checked

    @dataclass(frozen=True)
    class Toy:
        steps: int = setting(100, "env steps")
        rate: float = setting(0.1, "a rate")
        name: str = setting("x", "a name")
        flag: bool = setting(False, "a flag")
        widths: tuple = setting((8,), "widths")

    schema = settings_schema(Toy)
    assert checked({"steps": 5, "rate": 1}, schema, "f", KIND).model_dump(exclude_unset=True) == {
        "steps": 5,
        "rate": 1.0,
    }
    for bad in ({"steps": True}, {"steps": -1}, {"rate": float("inf")}, {"flag": 1}, {"widths": []}, {"other": 1}):
        assert one_line(lambda bad=bad: checked(bad, schema, "f", KIND))
