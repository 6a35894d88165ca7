"""Option plug-ins, shipped checkpoints, training and the SuperSuit path."""

import hashlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from duel_agents.envs.supersuit_vec import sb3_vec_env
from duel_agents.options import NAMES
from duel_agents.policies.option_agent import CHECKPOINTS, default_checkpoint, load_checkpoint, load_policy
from duel_agents.policies.policy_file import load_policy_file
from duel_agents.train.sac_option import task_score

import duel
from duel.cli import main
from duel.errors import DuelError, PluginError

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = [name for name in NAMES if default_checkpoint(name).is_file()]


def duel_main(args: list[str]) -> int:
    """``duel`` in this process (a fresh interpreter costs seconds of imports): its exit code, argparse's too."""
    try:
        return main(args)
    except SystemExit as end:
        return end.code


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_checkpoint_still_scores(name):
    provenance = json.loads((CHECKPOINTS / name / "provenance.json").read_text())
    assert provenance["option"] == name and provenance["command"].startswith("duel train option")
    agent = duel.load_agent(f"option-{name}")
    assert agent.option == name and agent.policy.prior_name == provenance.get("prior")
    score = task_score(name, agent.act_batch, episodes=100)
    # The shipped score was measured on 100 episodes of the same seed: it must still be met exactly.
    assert score["success_rate"] == pytest.approx(provenance["best"]["success_rate"], abs=0.02)


@pytest.mark.parametrize("name", SHIPPED[:1])
def test_option_plugin_plays_a_recorded_game_with_its_option_on_the_timeline(name, tmp_path):
    from duel.arena.play import play_game

    result = play_game(f"option-{name}", "scripted", "training", seed=1, record=True)
    assert result.trace.options["red"] == [name] * (result.steps + 1)


def test_missing_corrupt_and_mismatched_checkpoints_are_one_line(tmp_path, capsys):
    with pytest.raises(PluginError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "none.zip")
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(PluginError, match="bad.zip: not a readable SAC checkpoint"):
        load_checkpoint(bad)
    import gymnasium as gym
    from stable_baselines3 import SAC

    wrong = tmp_path / "wrong.zip"
    SAC("MlpPolicy", gym.make("Pendulum-v1"), learning_starts=0, device="cpu").save(str(wrong))
    with pytest.raises(PluginError, match=r"observation shape \(3,\) and action shape \(1,\) do not match"):
        load_checkpoint(wrong)
    capsys.readouterr()
    assert duel_main(["train", "export-policy", str(wrong), "QP"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "do not match" in err


class _Payload:
    """Unpickling this runs code: it writes a file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (Path.write_text, (Path(self.marker), "pwned"))


def test_a_checkpoint_that_carries_code_never_runs_it(tmp_path, capsys):
    import pickle
    import zipfile

    marker = tmp_path / "pwned"
    crafted = tmp_path / "best.zip"  # SB3's format: a zip whose "data" unpickles
    with zipfile.ZipFile(crafted, "w") as archive:
        archive.writestr("data", pickle.dumps(_Payload(marker)))
    assert duel_main(["run", "--red", f"option-QP[checkpoint={crafted}]", "--blue", "hold"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "an SB3 training checkpoint, which unpickles" in err and not marker.exists()
    # A policy file whose weights are a pickle with a payload: torch's weights-only loader refuses it.
    policy = tmp_path / "policy"
    shutil.copytree(default_checkpoint("QP").parent, policy, ignore=shutil.ignore_patterns("*.zip", "tb"))
    torch.save(_Payload(marker), policy / "best.pt")
    meta = json.loads((policy / "best.json").read_text())
    meta["weights"]["sha256"] = hashlib.sha256((policy / "best.pt").read_bytes()).hexdigest()
    (policy / "best.json").write_text(json.dumps(meta))
    with pytest.raises(PluginError, match="best.pt: not the weights best.json describes"):
        load_policy_file(policy / "best.json")
    assert not marker.exists()


def _policy_copy(tmp_path) -> Path:
    folder = tmp_path / "QP"
    shutil.copytree(default_checkpoint("QP").parent, folder, ignore=shutil.ignore_patterns("*.zip", "tb"))
    return folder


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda f: (f / "best.json").write_text("{nope"), "not a checkpoint description (not valid JSON"),
        (lambda f: (f / "best.json").write_text("[1, 2]"), "not a duel-checkpoint description (format list)"),
        (lambda f: _edit(f, task="XX"), "task: Input should be 'AG', 'QE', 'SC', 'QP' or 'FLAT' (got XX)"),
        (lambda f: _edit(f, task="FLAT"), "kind 'option' for task FLAT: expected 'game'"),
        (lambda f: _edit(f, sizes=_sizes(observation=99)), "sizes 99 -> 3: a policy reading heading features takes 15"),
        (lambda f: _edit(f, sizes=_sizes(hidden=[10**9])), "sizes.hidden.0: Input should be less than or equal to"),
        (lambda f: _edit(f, weights={"file": "../../etc/passwd", "sha256": "0"}), "must lie beside it"),
        (lambda f: (f / "best.pt").unlink(), "weights file best.pt is missing"),
        (lambda f: (f / "best.pt").write_bytes(b"changed"), "does not match the SHA-256"),
        (
            lambda f: _edit(f, sizes=_sizes(hidden=[64, 64])),
            "best.pt: 286,424 bytes, too big for a weights file best.json describes",
        ),
        (lambda f: _edit(f, sizes=_sizes(hidden=[256, 256, 256])), "best.pt: not the weights best.json describes"),
    ],
)
def test_a_damaged_policy_file_is_one_line(tmp_path, damage, message):
    folder = _policy_copy(tmp_path)
    damage(folder)
    with pytest.raises(DuelError, match=re.escape(message)):
        load_policy_file(folder)


def _edit(folder: Path, **changes) -> None:
    meta = json.loads((folder / "best.json").read_text())
    (folder / "best.json").write_text(json.dumps({**meta, **changes}))


def _sizes(observation=15, hidden=(256, 256)) -> dict:
    return {"observation": observation, "action": 3, "hidden": list(hidden)}


def test_a_training_writes_its_best_policy_as_data_that_flies_as_the_model(tmp_path):
    from duel_agents.policies.option_agent import OptionPolicy
    from duel_agents.train.sac_option import train

    train(
        "QP",
        seed=0,
        out=tmp_path,
        steps=64,
        eval_every=64,
        games=4,
        learning_starts=16,
        eval_games=2,
        progress=False,
    )  # one evaluation: best and last are the same weights
    assert sorted(p.name for p in tmp_path.glob("best*")) == ["best.json", "best.pt"]
    model = OptionPolicy.of_model(load_checkpoint(tmp_path / "last.zip"))
    data = load_policy(str(tmp_path / "best.json"))
    seen = torch.as_tensor(np.random.default_rng(0).normal(size=(256, 15)).astype(np.float32) * 1000.0)
    with torch.no_grad():
        assert torch.equal(model.actor(seen), data.actor(seen))


@pytest.mark.parametrize(
    "args, message",
    [
        (["train", "option", "XX", "--out", "x"], "invalid choice: 'XX'"),
        (["train", "option", "QP", "--preset", "slow", "--out", "x"], "unknown preset 'slow'; known: paper, fast"),
        (
            ["train", "option", "QP", "--demo-steps", "64", "--prior", "pursuit", "--out", "x"],
            "--demo-steps with --prior pursuit: demonstrations are actions to fly",
        ),
        (["train", "option", "QP", "--demo-steps", "64", "--demonstrator", "nosuch", "--out", "x"], "nosuch"),
    ],
)
def test_training_refuses_unknown_names(args, message, tmp_path, capsys):
    args = [a if a != "x" else str(tmp_path / "out") for a in args]
    assert duel_main(args) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "out").exists()


@pytest.mark.slow  # 6,000 SAC steps: learning takes that long (the resume is checked fast below)
def test_a_short_training_run_beats_its_untrained_start(tmp_path):
    from duel_agents.envs.option_env import OptionVecEnv
    from duel_agents.policies.option_agent import OptionPolicy
    from duel_agents.train.sac_option import train
    from stable_baselines3 import SAC

    # Without its pursuit prior, so that what is measured is what SAC learned.
    provenance = train(
        "QP",
        "fast",
        seed=0,
        out=tmp_path,
        steps=6_000,
        eval_every=3_000,
        prior="none",
        reward_set="paper",
        progress=False,
    )
    assert provenance["env_steps"] >= 6_000 and len(provenance["evaluations"]) == 2
    trained = SAC.load(str(tmp_path / "last.zip"), device="cpu")
    untrained = SAC(
        "MlpPolicy", OptionVecEnv("QP", 2, opponent="hold"), seed=0, device="cpu", policy_kwargs=trained.policy_kwargs
    )
    after, before = mean_q_m(OptionPolicy.of_model(trained)), mean_q_m(OptionPolicy.of_model(untrained))
    assert after < before - 10  # degrees: the trained pursuer keeps its nose nearer the opponent


def test_a_resume_goes_on_with_the_run_s_own_settings_and_refuses_another_reward_set(tmp_path):
    """What the slow learning run checks of its resume, on a tiny run: the same settings, flags and refusal."""
    from duel_agents.train.sac_option import train

    tiny = dict(games=4, learning_starts=16, eval_games=2)
    first = train(
        "QP",
        "fast",
        seed=0,
        out=tmp_path,
        steps=64,
        eval_every=64,
        prior="none",
        reward_set="paper",
        progress=False,
        **tiny,
    )
    provenance = train("QP", "fast", seed=0, out=tmp_path, steps=128, eval_every=64, resume=True, progress=False)
    assert first["env_steps"] >= 64 and provenance["env_steps"] >= 128
    assert [e["env_steps"] for e in provenance["evaluations"]][:1] == [first["env_steps"]]
    assert len(provenance["evaluations"]) == 2 and provenance["resumed_at_env_steps"] == [first["env_steps"]]
    assert provenance["config"]["prior"] == "none" and "--prior none" in provenance["command"]
    assert provenance["config"]["reward_set"] == "paper"
    with pytest.raises(DuelError, match="was trained with --reward-set paper; --resume goes on with the same"):
        train("QP", out=tmp_path, steps=192, resume=True, reward_set="corrected", progress=False)


def test_ctrl_c_saves_and_exits(tmp_path):
    import signal
    import time

    # A suite started in the background inherits SIGINT ignored, and Python then keeps ignoring it:
    # give the trainer the disposition a terminal's Ctrl-C meets.
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "duel.cli",
            "train",
            "option",
            "QE",
            "--out",
            str(tmp_path),
            "--steps",
            "200000",
            "--eval-every",
            "1500",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.time() + 120
    while not (tmp_path / "provenance.json").exists() and time.time() < deadline:
        time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    provenance = json.loads((tmp_path / "provenance.json").read_text())
    saved = load_checkpoint(tmp_path / "last.zip")
    assert saved.num_timesteps == provenance["env_steps"] >= 1500
    assert not list(tmp_path.glob(".*.tmp"))


def mean_q_m(policy, games=32, steps=150):
    from duel_agents.envs.option_env import OptionGames

    env = OptionGames("QP", games, opponent="hold", seed=123)
    env.reset()
    angles = []
    for _ in range(steps):
        angles.append(np.degrees(env.obs[:, 0, 11]).mean())
        env.step(policy(env.obs[:, 0], env.info))
    return float(np.mean(angles[50:]))


def test_supersuit_vec_env_seeds_and_flags_truncation():
    venv = sb3_vec_env(2, "training", max_steps=5)
    venv.seed(3)
    a = venv.reset()
    venv.seed(3)
    assert np.array_equal(a, venv.reset()) and a.shape == (4, 13)
    for _ in range(5):
        venv.step_async(np.zeros((4, 3), np.float32))
        _, _, dones, infos = venv.step_wait()
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all("terminal_observation" in i for i in infos)
    red, blue = infos[0]["terminal_observation"], infos[1]["terminal_observation"]  # game 0: red, then blue
    assert red[0] != blue[0] and np.array_equal(red[:3], blue[3:6]) and np.array_equal(red[3:6], blue[:3])


def test_supersuit_path_trains_a_shared_policy():
    from stable_baselines3 import PPO

    def speed(obs):  # pays for flying fast: both sides, one shared policy, must learn to open the throttle
        return obs[..., 6] / 200.0

    venv = sb3_vec_env(4, "training", step_reward=speed, max_steps=100)
    model = PPO("MlpPolicy", venv, seed=0, n_steps=128, batch_size=256, learning_rate=1e-3, device="cpu")

    def throttle():
        venv.seed(99)
        obs = venv.reset()
        actions, _ = model.predict(obs, deterministic=True)
        return float(actions[:, 0].mean())

    before = throttle()
    model.learn(8_000)
    after = throttle()
    assert after > 0.5 and after > before + 0.3


def test_rule_option_switches_only_when_the_running_option_ends():
    from duel_agents.options import NAMES, option_observation, situation
    from duel_agents.policies.hierarchy import RuleOption

    agent = duel.load_agent("rule_option")
    assert isinstance(agent, RuleOption)
    env = duel.parallel_env("training")
    blue = duel.load_agent("scripted")
    held_on, switches = 0, 0
    for seed in range(3):
        obs, infos = env.reset(seed=seed)
        agent.reset("red", seed)
        blue.reset("blue", seed)
        previous = None
        while env.agents:
            seen = option_observation(obs["red"][None], infos["red"])
            was_ending = agent.option is None or bool(agent.ended(seen)[0])
            action = agent.act(obs["red"], infos["red"])
            if agent.option != previous:
                switches += 1
                assert was_ending and agent.option == NAMES[int(situation(obs["red"]))]
            elif NAMES[int(situation(obs["red"]))] != agent.option:
                held_on += 1  # another situation, but the running option has not ended: no switch
            previous = agent.option
            obs, _, _, _, infos = env.step({"red": action, "blue": blue.act(obs["blue"], infos["blue"])})
    assert switches >= 3 and held_on > 0


def test_shipped_qp_out_captures_pursuit_in_the_training_scene():
    from duel.arena.evaluate import evaluate

    # The first 20 of benchmarks/options.py's 200 games (there: 90.5% against 42.5%).
    qp = evaluate("option-QP", "scripted", "training", episodes=20, seed=0, workers=1)
    pursuit = evaluate("pursuit", "scripted", "training", episodes=20, seed=0, workers=1)
    assert qp.success_rate >= 0.75 and qp.success_rate >= pursuit.success_rate + 0.25


def test_shipped_qp_captures_more_of_its_task_than_pursuit():
    # The first start set of benchmarks/qp_task.py (there: 730 against 701, 62 starts won by QP alone, 33 by
    # pursuit alone, McNemar p = 0.004); the margin asked here leaves room for another machine's rounding.
    qp = task_score("QP", duel.load_agent("option-QP").act_batch, episodes=1000)
    pursuit = task_score("QP", "pursuit", episodes=1000)
    assert qp["successes"] >= pursuit["successes"] + 15


def test_an_option_flying_blue_reads_reds_attitude():
    agent = duel.load_agent("option-QP")
    agent.reset("blue", 0)
    obs = np.array([0, 3000, 0, 2500, 3000, 500, 120, 120, 0, 0.2, 2550, 0.2, 2.0])
    info = {"red": {"theta": 0.0, "phi": 3.0}, "blue": {"theta": 0.0, "phi": 0.2}}
    act = agent.act(obs, info)
    assert np.array_equal(act, agent.act(obs, {**info, "blue": {"theta": 0.3, "phi": -1.0}}))  # its own: unread
    assert not np.array_equal(act, agent.act(obs, {**info, "red": {"theta": 0.0, "phi": -1.0}}))


def test_demonstrations_fill_the_replay_buffer_with_the_demonstrators_flying():
    from duel_agents.envs.option_env import OptionVecEnv
    from duel_agents.train.sac_option import demonstrate, plugin_policy
    from stable_baselines3 import SAC

    env = OptionVecEnv("QP", 8, seed=3)
    model = SAC("MlpPolicy", env, buffer_size=1000, seed=0, device="cpu")
    demonstrate(model, env, plugin_policy("pursuit", 8, 3), steps=8 * 40, seed=3)
    buffer = model.replay_buffer
    assert buffer.pos == 40  # one row per env step, all eight games in it
    # The actions stored are pursuit's on the observations stored (pursuit reads only the 13-vector).
    flown = duel.load_agent("pursuit").act_batch(buffer.observations[:40, :, :13].reshape(-1, 13), {})
    np.testing.assert_allclose(buffer.actions[:40].reshape(-1, 3), flown, atol=1e-6)
    ended = buffer.dones[:40].astype(bool)
    assert ended.any()  # some QP episodes end in 40 steps: their next observation is the final one, not a restart
    starts = buffer.observations[1:40][ended[:-1]]
    assert not np.allclose(buffer.next_observations[:39][ended[:-1]], starts)
    assert model.num_timesteps == 0  # demonstrations are not SAC's own env steps


def test_training_evaluates_against_the_opponent_it_trains_against(tmp_path, monkeypatch):
    import duel_agents.train.sac_option as training
    from duel_agents.train.scores import EVAL_SEED

    met = []
    real_task_score = training.task_score

    def recording_task_score(option, policy, episodes=200, seed=EVAL_SEED, opponent="scripted"):
        met.append(opponent)
        return real_task_score(option, policy, 8, seed, opponent)

    monkeypatch.setattr(training, "task_score", recording_task_score)
    provenance = training.train("SC", seed=0, out=tmp_path, steps=64, eval_every=64, opponent="hold", progress=False)
    assert met == ["hold"] and provenance["config"]["opponent"] == "hold"


def test_a_run_with_demonstrations_records_them_and_resumes_without_more(tmp_path):
    from duel_agents.train.sac_option import train

    from duel.errors import DuelError

    provenance = train("QP", seed=0, out=tmp_path, steps=64, eval_every=64, demo_steps=64, progress=False)
    assert "--demo-steps 64 --demonstrator pursuit" in provenance["command"]
    saved = load_checkpoint(tmp_path / "last.zip")
    saved.load_replay_buffer(str(tmp_path / "last_buffer.pkl"))
    assert saved.replay_buffer.pos == 2 + 2  # rows of 32 games: two demonstrated, then SAC's own two
    with pytest.raises(DuelError, match="trained with --demo-steps 64; --resume goes on with the same"):
        train("QP", out=tmp_path, steps=128, resume=True, demo_steps=32, progress=False)
    resumed = train("QP", out=tmp_path, steps=128, eval_every=32, resume=True, progress=False)
    # Every invocation, as it was given: the start keeps its own --steps and --eval-every.
    assert resumed["command"] == provenance["command"] and resumed["commands"] == [
        provenance["command"],
        f"duel train option QP --out {tmp_path} --steps 128 --eval-every 32 --threads 1 --resume",
    ]


def test_a_resume_keeps_the_run_s_own_length_and_evaluation_period(tmp_path):
    from duel_agents.train.sac_option import train

    train(
        "QP",
        seed=0,
        out=tmp_path,
        steps=64,
        eval_every=32,
        games=4,
        learning_starts=16,
        eval_games=2,
        progress=False,
    )
    resumed = train("QP", out=tmp_path, resume=True, progress=False)  # neither --steps nor --eval-every
    assert resumed["config"]["steps"] == 64 and resumed["config"]["eval_every"] == 32
    assert resumed["env_steps"] == 64  # nothing left to train: the preset's 180,000 steps were not taken up


def test_a_scenarios_wider_cone_reaches_the_hierarchy_that_judges_the_zone():
    """A q_max_deg = 30 scenario: rule_option decides by the 30° cone the game judges, not the default 20°."""
    from duel_agents.options import situation

    from duel.sim.rules import Rules

    wide, default = Rules(q_max_deg=30.0), Rules()
    decisions = differing = 0
    for seed in range(12):
        env = duel.parallel_env("training", q_max_deg=30.0)
        agent, opponent = duel.load_agent("rule_option"), duel.load_agent("scripted")
        agent.reset("red", seed)
        opponent.reset("blue", seed)
        obs, infos = env.reset(seed=seed)
        assert infos["red"]["rules"] == wide
        while env.agents:
            action = agent.act(obs["red"], infos["red"])
            if agent.decided.size:
                decisions += 1
                assert agent.option == NAMES[int(situation(agent.seen, wide)[0])]
                differing += int(situation(agent.seen, wide)[0] != situation(agent.seen, default)[0])
            obs, _, _, _, infos = env.step({"red": action, "blue": opponent.act(obs["blue"], infos["blue"])})
        if differing:
            break
    assert decisions > 0 and differing > 0  # at least one choice the 20° cone would have made otherwise
    batch = duel.batch_env(2, "training", q_max_deg=30.0)
    assert batch.reset()[1]["rules"] == wide
