"""duel train hierarchy (the options and the selector on the outcome) and ablated selectors (``--without``)."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from duel_agents.options import NAMES, situation
from duel_agents.policies.selector import PGOption, SelectorNet, load_selector
from duel_agents.train import hierarchy
from duel_agents.train.hierarchy import Learner, Rollout, make_config, train, update

import duel
from duel.arena.evaluate import evaluate
from duel.cli import main
from duel.sim.observation import Q_T, D

SHORT = str(Path(__file__).parent / "data" / "short.toml")
TINY = dict(
    steps=4096,
    games=64,
    rollout=16,
    eval_every=4096,
    eval_games=4,
    eval_scenarios=SHORT,
    eval_opponents="pursuit",
    scenario=SHORT,
    opponent="scripted",
)


def test_a_run_saves_a_hierarchy_that_pg_option_flies_and_the_same_seed_trains_the_same_weights(tmp_path):
    out = tmp_path / "h"
    record = train("smoke", 1, out, progress=False, **TINY)
    assert record["trainer"] == "hierarchy" and record["env_steps"] == 4096 and len(record["evaluations"]) == 1
    assert record["commands"][0].startswith("duel train hierarchy --preset smoke --out")
    described = json.loads((out / "selector.json").read_text())
    assert [entry["path"] for entry in described["options"].values()] == [f"{n}/policy.json" for n in NAMES]
    agent = PGOption(str(out))
    assert agent.options.paths == [str(out / n / "policy.json") for n in NAMES]
    result = evaluate(f'pg_option[checkpoint="{out}"]', "scripted", SHORT, episodes=4, seed=3, batch=4)
    assert result.episodes == 4
    train("smoke", 1, tmp_path / "again", progress=False, **TINY)
    for name in ["selector.pt", *(f"{n}/policy.pt" for n in NAMES)]:
        assert (out / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


def test_each_option_learns_only_from_the_steps_it_flew_and_the_selector_from_its_decisions():
    config = make_config("smoke", **TINY)
    learner = Learner(config)
    rollout = Rollout(config, 8)
    rollout.x.normal_(), rollout.q_x.normal_(), rollout.seen.normal_(), rollout.u.normal_()
    rollout.option[:] = NAMES.index("SC")  # every step flown by SC, none decided
    rollout.logp[:] = -3.0
    rollout.advantage, rollout.returns = torch.randn(config.rollout, 8), torch.randn(config.rollout, 8)
    before = [[p.clone() for p in net.actor.parameters()] for net in learner.options]
    chooser = [p.clone() for p in learner.selector.parameters()]
    update(learner, config, rollout)
    moved = [
        any(not torch.equal(a, b) for a, b in zip(old, net.actor.parameters()))
        for old, net in zip(before, learner.options)
    ]
    assert moved == [name == "SC" for name in NAMES]
    assert all(torch.equal(a, b) for a, b in zip(chooser, learner.selector.parameters()))
    rollout.decided[0] = True  # now one row of decisions: the selector moves
    rollout.choice_logp[0] = np.log(0.25)
    update(learner, config, rollout)
    assert any(not torch.equal(a, b) for a, b in zip(chooser, learner.selector.parameters()))


def test_a_decision_is_taken_exactly_when_the_running_option_ends():
    config = make_config("smoke", **TINY)
    rollout = Rollout(config, 3)
    rollout.running[:] = [NAMES.index("QP"), NAMES.index("QP"), -1]
    rollout.steps[:] = [10, hierarchy.OPTION_STEPS, 0]
    seen = np.zeros((3, 15), dtype=np.float32)
    seen[:, D] = 2000.0  # in range; q_m = q_t = 0: each in the other's zone, so QP fails (we are in its zone)
    assert rollout.ends(seen).tolist() == [True, True, True]
    seen[:, Q_T] = np.pi  # q_t = 180 degrees: we are behind it, out of its zone; QP flies on until 500 steps
    assert rollout.ends(seen).tolist() == [False, True, True]


def test_the_selector_starts_by_imitating_the_expert_rules():
    config = make_config("smoke", **TINY)
    selector = SelectorNet(tuple(config.hidden))
    hierarchy._imitate_rules(selector, config)
    games = hierarchy.Games(config, seed=99)
    seen = []
    for _ in range(40):
        seen.append(games.seen())
        games.step(np.zeros((len(games.sides), 3)))
    seen = np.concatenate(seen)
    chosen = selector(torch.as_tensor(seen)).argmax(1).numpy()
    agree = (chosen == situation(seen[:, :13].astype(np.float64))).mean()
    assert agree >= 0.9, agree


@pytest.mark.parametrize(
    "args, message",
    [
        (["--options", "nowhere"], "--options: "),
        (["--prior", "evade"], "--prior evade: the options correct pursuit"),
        (["--selector-init", "agents/checkpoints/league/selector"], "chooses among 5 options, not 4"),
        (["--side", "both"], "--side both: the hierarchy learns against others"),
    ],
)
def test_bad_settings_are_one_line_and_write_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "h"
    assert main(["train", "hierarchy", "--preset", "smoke", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not out.exists()


def test_a_selector_trained_without_an_option_never_flies_it(tmp_path):
    from duel_agents.train.selector import train as train_selector

    out = tmp_path / "sel"
    train_selector(
        "fast", 0, out, progress=False, steps=64, eval_every=64, eval_games=4, scenario=SHORT, without="QP,SC"
    )
    net, _ = load_selector(out)
    assert net.without == ("QP", "SC")
    assert json.loads((out / "selector.json").read_text())["without"] == ["QP", "SC"]
    agent = PGOption(str(out))
    agent.reset("red", 0)
    env = duel.batch_env(16, "training", seed=2)
    obs, info = env.reset()
    flown = set()
    for _ in range(300):  # the training scene's games pass through every situation
        actions = np.zeros((16, 2, 3))
        actions[:, 0] = agent.act_batch(obs[:, 0], info)
        flown |= {NAMES[i] for i in agent.running}
        obs, _, _, _, info = env.step(actions)
    assert flown == {"AG", "QE"}


@pytest.mark.parametrize("without", ["XX", "AG,QE,SC,QP"])
def test_an_ablation_that_names_no_option_or_every_option_is_refused(tmp_path, capsys, without):
    assert main(["train", "selector", "--out", str(tmp_path / "s"), "--without", without]) == 2
    assert "--without" in capsys.readouterr().err and not (tmp_path / "s").exists()


def test_the_league_pipeline_trains_flat_then_the_hierarchy_from_copies_of_it(tmp_path):
    from duel_agents.train.pipeline import run_pipeline

    flat = dict(steps=4096, games=64, rollout=16, minibatches=4, eval_every=4096, eval_games=2, threads=1)
    flat.update(scenario=SHORT, eval_scenarios=SHORT)
    joint = {**TINY, "opponent": "scripted,pursuit", "threads": 1}
    record = run_pipeline("league", 0, tmp_path / "run", selector_settings=joint, flat_settings=flat)
    assert [stage["stage"] for stage in record["stages"]] == ["FLAT", "hierarchy"]
    command = record["stages"][-1]["commands"][0]
    assert (
        command.startswith("duel train hierarchy --preset fast")
        and f"--option-init {tmp_path / 'run' / 'FLAT'}" in command
    )
    flat_net = json.loads((tmp_path / "run" / "FLAT" / "policy.json").read_text())
    assert flat_net["network"] == "ppo" and (tmp_path / "run" / "hierarchy" / "selector.json").is_file()
    assert evaluate(str(tmp_path / "run"), "pursuit", SHORT, episodes=2, batch=2).episodes == 2  # the folder flies


def test_an_option_saved_again_under_the_same_name_is_flown_with_its_new_weights(tmp_path):
    """A training's evaluations load its options from the same paths each time: a cache by path alone flew the
    first evaluation's weights in every later one."""
    from duel_agents.policies.option_agent import load_policy as load_option
    from duel_agents.policies.ppo_agent import PPONet, save_policy

    net, path = PPONet(), tmp_path / "policy.json"
    seen = torch.as_tensor(np.random.default_rng(0).normal(size=(4, 15)).astype(np.float32))
    save_policy(net, path, "pursuit", task="QP")
    first = load_option(str(path)).actor(seen)
    assert load_option(str(path)) is load_option(str(path))  # unchanged: loaded once
    with torch.no_grad():
        net.actor[-1].bias += 1.0
    save_policy(net, path, "pursuit", task="QP")
    assert not torch.allclose(first, load_option(str(path)).actor(seen))


def test_a_league_run_puts_snapshots_of_the_hierarchy_in_its_pool_flown_as_pg_option(tmp_path):
    out = tmp_path / "h"
    league = dict(opponent="league", league_members="scripted", league_snapshot_every=2048, league_payoff_games=1)
    league.update(league_exploit_steps=65_536)  # one update of duel exploit's best response at the evaluation
    train("smoke", 0, out, progress=False, **{**TINY, **league})
    state = json.loads((out / "league.json").read_text())
    assert len(state["snapshots"]) == sum(m["spec"].startswith("pg_option[") for m in state["members"]) == 2
    snapshot = out / "league" / state["snapshots"][0]
    assert PGOption(str(snapshot)).options.paths == [str(snapshot / n / "policy.json") for n in NAMES]
    assert state["payoff"] and "scripted" in state["payoff"][-1]["table"]
    exploited = state["payoff"][-1]["exploitability"]  # the curve's one point, as exploit.json measured it
    measured = json.loads((out / "exploit" / f"{4096:012d}" / "exploit.json").read_text())
    assert exploited == {k: measured[k] for k in ("score", "ci95", "steps", "games")} and exploited["games"] == 128
    assert measured["agent"] == f'pg_option[checkpoint="{out / "last"}"]'


def test_a_rollout_keeps_each_options_input_statistics_and_updates_the_critics():
    """The options were trained on their statistics: updated on the states of their situation alone, they would
    move each actor's inputs (a copied whole-game policy fell from 91% to 39% captures that way)."""
    config = make_config("smoke", **TINY)
    learner = Learner(config)
    games = hierarchy.Games(config, seed=4)
    before = [(net.mean.clone(), net.var.clone(), net.count.clone()) for net in learner.options]
    critic = learner.critic.base.count.clone()
    rollout = Rollout(config, len(games.sides))
    rollout.collect(learner, games)
    assert all(
        torch.equal(m, net.mean) and torch.equal(v, net.var) and torch.equal(c, net.count)
        for (m, v, c), net in zip(before, learner.options)
    )
    assert learner.critic.base.count > critic
    assert rollout.decided[0].all() and (rollout.option >= 0).all()  # every game chose at its first step


def test_options_copied_from_one_policy_start_with_its_value_as_every_options_q(tmp_path):
    from duel_agents.policies.ppo_agent import PPONet, save_policy

    flat = PPONet()
    with torch.no_grad():
        flat.mean.normal_(), flat.var.uniform_(0.5, 2.0), flat.critic[-1].bias.fill_(0.7)
    save_policy(flat, tmp_path / "policy.json", "pursuit")
    learner = Learner(make_config("smoke", **TINY, option_init=str(tmp_path)))
    seen = torch.as_tensor(np.random.default_rng(1).normal(size=(6, 15)).astype(np.float32))
    x = learner.critic.base.normalised(seen)
    assert torch.allclose(x, flat.normalised(seen))
    q = learner.critic(x)
    assert torch.allclose(q, flat.value(x)[:, None].expand(6, len(NAMES)), atol=1e-6)
    assert all(torch.equal(net.actor[0].weight, flat.actor[0].weight) for net in learner.options)


def test_the_shipped_pg_option_joint_was_made_by_the_league_pipeline_and_still_scores():
    from duel_agents.policies.selector import JOINT_SELECTOR

    pipeline = json.loads((JOINT_SELECTOR.parent / "provenance.json").read_text())
    assert pipeline["command"] == "duel train pg-option --preset league --seed 0 --out runs/pg"
    assert [stage["stage"] for stage in pipeline["stages"]] == ["FLAT", "hierarchy"]
    joint = pipeline["stages"][1]["commands"][0]
    assert (
        joint.startswith("duel train hierarchy --preset fast --out runs/pg/hierarchy")
        and "--option-init runs/pg/FLAT" in joint
    )
    assert pipeline["wall_time_s"] <= 45 * 60  # the pipeline from nothing on this 2-core machine
    record = json.loads((JOINT_SELECTOR / "provenance.json").read_text())
    described = json.loads((JOINT_SELECTOR / "selector.json").read_text())
    assert described["provenance"]["env_steps"] == record["best"]["env_steps"] and "without" not in described
    # 100 of these 100 starts captured, the first of benchmarks/results/targets_joint.json's 500
    result = evaluate("pg_option_joint", "scripted", "training", episodes=100, seed=2026, batch=100)
    assert result.outcomes["red_capture"] >= 97
    as_blue = evaluate("pursuit", "pg_option_joint", "pursued", episodes=40, seed=5, batch=40)
    assert as_blue.outcomes["red_capture"] + as_blue.outcomes["blue_ground"] <= 2  # it does not lose to pursuit


def test_the_option_reward_is_the_running_options_own_task_reward_and_nothing_between_options():
    from duel.sim.rewards import CORRECTED, terms

    after = np.zeros((3, 13))
    after[:, D], after[:, Q_T] = 2500.0, [0.2, 1.0, 2.5]
    running = np.array([NAMES.index("QP"), NAMES.index("QE"), -1])
    reward = hierarchy._task_rewards(running, after)
    assert reward[0] == CORRECTED["QP"](terms(after))[0] and reward[1] == CORRECTED["QE"](terms(after))[1]
    assert reward[2] == 0.0 and reward[0] != reward[1]
