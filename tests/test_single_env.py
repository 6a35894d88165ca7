"""duel.single_agent_env / duel/Duel-v0: one side of the game against any plug-in, as a Gymnasium env."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import duel
from duel.arena.play import play_game
from duel.errors import ActionError, DuelError, PluginError


def test_the_registered_env_passes_gymnasium_and_sb3_checks():
    env = gymnasium.make("duel/Duel-v0", opponent="pursuit", scenario="pursued")
    assert env.spec.id == "duel/Duel-v0"
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(duel.single_agent_env("scripted", normalize=True), warn=False)


def play_out(env, seed, policy=lambda obs: np.zeros(3)):
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            return total, steps, info, terminated, truncated


def test_a_seed_is_one_game_and_it_is_the_game_duel_run_plays():
    env = duel.single_agent_env("scripted", "training", side="blue")
    first, again = play_out(env, 7), play_out(env, 7)
    assert first[:2] == again[:2] and first[2]["outcome"] == again[2]["outcome"]
    reference = play_game("scripted", "hold", "training", seed=7)  # hold flies zeros, as our policy here
    assert (first[1], first[2]["outcome"]) == (reference.steps, reference.outcome)
    assert first[0] == {"red": -1.0, "blue": 1.0, None: 0.0}[reference.winner]


def test_rewards_end_and_truncation():
    lost = play_out(duel.single_agent_env("pursuit", "training", side="red"), 0)
    timeout = play_out(duel.single_agent_env("hold", "training", max_steps=5), 0)
    assert timeout[1] == 5 and timeout[4] and not timeout[3] and timeout[2]["outcome"] == "timeout"
    shaped = play_out(
        duel.single_agent_env("hold", "training", max_steps=5, step_reward=lambda obs: obs[..., 6] / 100.0), 0
    )
    assert shaped[0] > 0.0
    assert lost[3] and lost[2]["winner"] == "blue" and lost[0] == -1.0  # pursuit captures a red flying straight


def test_normalized_observations_are_of_order_one():
    env = duel.single_agent_env("scripted", "training", normalize=True)
    obs, _ = env.reset(seed=0)
    seen = [obs]
    for _ in range(300):
        obs, _, terminated, truncated, _ = env.step(np.array([0.5, 0.0, 0.3]))
        seen.append(obs)
        if terminated or truncated:
            break
    assert np.abs(np.array(seen)).max() < 3.0 and env.observation_space.contains(obs)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"side": "green"}, DuelError, "side 'green': choose red or blue"),
        ({"opponent": "nosuch"}, PluginError, "unknown agent 'nosuch'"),
        ({"scenario": "trainig"}, DuelError, "unknown scenario 'trainig'"),
    ],
)
def test_bad_arguments_are_one_line(kwargs, error, message):
    with pytest.raises(error, match=message):
        duel.single_agent_env(**kwargs)


@pytest.mark.slow  # a training, its evaluation and a tournament, end to end: a minute or two
def test_the_ppo_example_trains_saves_evaluates_and_enters_a_tournament(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run(
        [sys.executable, "examples/train_ppo.py", "--steps", "512", "--games", "2", "--out", str(tmp_path)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "red success rate" in proc.stdout and (tmp_path / "ppo.zip").is_file()
    lines = (tmp_path / "tournament" / "results.jsonl").read_text().splitlines()
    assert len(lines) == 12 and not any(json.loads(line)["outcome"] == "forfeit" for line in lines)
    assert {json.loads(line)["red"] for line in lines} == {"ppo", "pursuit", "scripted"}  # its short name
    agent = duel.load_agent(f'sb3[path="{tmp_path}/ppo.zip"]')
    assert agent.normalized  # trained with normalize=True: the plug-in feeds it the same
    assert agent.act(np.zeros(13, np.float32), {}).shape == (3,)
    again = subprocess.run(
        [sys.executable, "examples/train_ppo.py", "--steps", "512", "--out", str(tmp_path)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert again.returncode == 2 and again.stderr == (
        f"train_ppo.py: error: --out {tmp_path}: already holds a run; give each run its own folder\n"
    )


def test_the_sb3_plugin_refuses_models_it_cannot_fly(tmp_path):
    from stable_baselines3 import SAC

    other = tmp_path / "pendulum.zip"
    SAC("MlpPolicy", gymnasium.make("Pendulum-v1"), learning_starts=0, device="cpu").save(str(other))
    with pytest.raises(PluginError, match=r"made for observations \(3,\) and actions \(1,\)"):
        duel.load_agent(f'sb3[path="{other}"]')
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    with pytest.raises(PluginError, match="junk.zip: not a Stable-Baselines3 model"):
        duel.load_agent(f'sb3[path="{tmp_path}/junk.zip"]')
    with pytest.raises(PluginError, match="no such model file"):
        duel.load_agent('sb3[path="nowhere.zip"]')


def test_the_vector_face_replays_from_a_seed_and_reports_what_ended():
    envs = gymnasium.make_vec(
        "duel/Duel-v0",
        num_envs=16,
        vectorization_mode="vector_entry_point",
        opponent="scripted",
        scenario="pursued",
        max_steps=300,
    )
    assert envs.single_observation_space.shape == (13,) and envs.action_space.shape == (16, 3)

    def run(seed):
        obs, _ = envs.reset(seed=seed)
        trail, ends = [obs], []
        for _ in range(400):
            obs, reward, terminated, truncated, infos = envs.step(np.full((16, 3), 0.2))
            trail.append(obs)
            for g in np.flatnonzero(infos["_final_obs"]):
                ends.append((g, infos["outcome"][g], reward[g], bool(terminated[g]), bool(truncated[g])))
                assert not np.array_equal(infos["final_obs"][g], obs[g])  # obs is the new start
        return np.array(trail), ends

    (first, ended), (again, ended_again) = run(5), run(5)
    assert np.array_equal(first, again) and ended == ended_again and len(ended) >= 16
    for g, code, reward, terminated, truncated in ended:
        assert truncated == (code == duel.Outcome.TIMEOUT) and terminated != truncated
        assert reward == {"red": 1.0, "blue": -1.0, None: 0.0}[duel.Outcome(code).winner]
    batch = duel.batch_env(4)
    assert batch.single_observation_space.shape == (13,) and batch.observation_space.shape == (4, 2, 13)
    assert batch.action_space.contains(np.zeros((4, 2, 3), np.float32))


@pytest.mark.slow  # as the PPO example
def test_the_self_play_example_trains_both_sides_and_enters_a_tournament(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run(
        [sys.executable, "examples/self_play.py", "--steps", "512", "--out", str(tmp_path)],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line) for line in (tmp_path / "tournament" / "results.jsonl").read_text().splitlines()]
    assert len(lines) == 12 and not any(r["outcome"] == "forfeit" for r in lines)
    assert not duel.load_agent(f'sb3[path="{tmp_path}/self_play.zip"]').normalized  # raw observations


def test_render_modes_give_frames_and_live_recordings(tmp_path):
    from rerun.chunk import RrdReader

    assert duel.parallel_env().metadata["render_modes"] == ["rgb_array", "rerun"]
    env = duel.single_agent_env("pursuit", "training", render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.3, 0.0, 0.5]))
    frame = env.render()
    assert frame.shape == (540, 960, 3) and frame.dtype == np.uint8
    red, blue = ((frame == colour).all(axis=2) for colour in ([212, 60, 50], [50, 110, 230]))
    for track in (red, blue):  # each side's track in the view from above and in the altitude profile
        assert track[:, :530].sum() > 20 and track[:, 600:].sum() > 20
    env.step(np.array([0.3, 0.0, 0.5]))
    assert (env.render() != frame).any(axis=2).sum() > 100  # the frame follows the game
    live = tmp_path / "live.rrd"
    game = duel.parallel_env("pursued", render_mode="rerun", rerun_path=str(live), max_steps=40)
    game.reset(seed=1)
    while game.agents:
        game.step({"red": np.zeros(3), "blue": np.zeros(3)})
    game.close()
    rows = sum(
        chunk.num_rows
        for chunk in RrdReader(str(live)).stream()
        if chunk.entity_path == "/world/red" and not chunk.is_static
    )
    assert rows == 41  # the start and every step, logged as played
    with pytest.raises(DuelError, match="render_mode 'human': choose None, 'rgb_array', 'rerun'"):
        duel.parallel_env(render_mode="human")


class Counting:
    """Flies straight and counts its decisions, over every instance: a refused step must make none."""

    calls = 0

    def act(self, obs, info):
        Counting.calls += 1
        return np.zeros(3)


@pytest.mark.parametrize(
    "actions, message",
    [
        (np.zeros(3), r"actions have shape (3,), expected (4, 3): one action per game"),
        (np.zeros((1, 3)), r"actions have shape (1, 3), expected (4, 3): one action per game"),
        (0.5, r"actions have shape (), expected (4, 3): one action per game"),
        (np.zeros((4, 1)), r"actions have shape (4, 1), expected (4, 3): one action per game"),
        (np.zeros((4, 2, 3)), r"actions have shape (4, 2, 3), expected (4, 3): one action per game"),
        ([[0, 0, 0]] * 3, r"actions have shape (3, 3), expected (4, 3): one action per game"),
        ([[0, "up", 0]] * 4, "actions are not numbers: list"),
        (np.full((4, 3), "0"), "actions are not numbers: ndarray of <U1"),
        (np.array([[0, 0, 0]] * 3 + [[0, np.inf, 0]]), "game 3: action is not finite: [0.0, inf, 0.0]"),
    ],
)
def test_the_vector_face_takes_exactly_one_finite_action_per_game(actions, message):
    envs = duel.vector_env(4, opponent="tests.test_single_env:Counting")
    envs.reset(seed=0)
    calls = Counting.calls
    with pytest.raises(ActionError) as caught:
        envs.step(actions)
    assert str(caught.value) == message and isinstance(caught.value, ValueError)
    assert Counting.calls == calls and envs.games.core.steps.tolist() == [0, 0, 0, 0]
    envs.step(np.zeros((4, 3), np.float32))
    assert Counting.calls == calls + 4 and envs.games.core.steps.tolist() == [1, 1, 1, 1]


@pytest.mark.parametrize(
    "action, message",
    [
        (np.array([0.0, np.nan, 0.0]), "red: action is not finite"),
        (np.zeros(2), r"red: action has shape \(2,\), expected \(3,\)"),
        ("up", "red: action is not numeric"),
    ],
)
def test_the_single_face_refuses_a_bad_action_before_the_opponent_moves(action, message):
    env = duel.single_agent_env("tests.test_single_env:Counting")
    env.reset(seed=0)
    calls = Counting.calls
    with pytest.raises(ActionError, match=message):
        env.step(action)
    assert Counting.calls == calls and env.game.core.steps[0] == 0
    env.step(np.zeros(3))
    assert Counting.calls == calls + 1


def test_the_rerun_mode_with_no_viewer_warns_once_and_does_not_wait_for_one(monkeypatch):
    import socket

    import gymnasium
    from gymnasium.utils.env_checker import check_env

    import duel.envs.render

    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        closed = probe.getsockname()
    monkeypatch.setattr(duel.envs.render, "VIEWER", closed)
    connects = []
    monkeypatch.setattr("rerun.RecordingStream.connect_grpc", lambda *a, **k: connects.append(a))
    game = duel.parallel_env("pursued", render_mode="rerun", max_steps=5)
    with pytest.warns(UserWarning, match=f"no Rerun viewer at 127.0.0.1:{closed[1]}, so nothing is shown"):
        game.reset(seed=1)
    while game.agents:
        game.step({"red": np.zeros(3), "blue": np.zeros(3)})
    game.close()
    assert connects == []  # the SDK never tried, so closing never waits its 5 s for a viewer
    with pytest.warns(UserWarning, match="no Rerun viewer"):
        check_env(gymnasium.make("duel/Duel-v0", opponent="scripted").unwrapped)  # every render mode, passed


def test_named_shaping_sets_are_the_options_rewards_under_the_games_rules():
    from duel.sim.rewards import CORRECTED, SCALE, terms

    obs = np.zeros((3, 13), np.float32)
    obs[:, 10] = [500.0, 2000.0, 5000.0]  # d: too close, in range, too far
    obs[:, 11] = np.radians([10.0, 25.0, 90.0])  # q_m
    obs[:, 12] = np.radians([170.0, 15.0, 5.0])  # q_t
    pursuit = duel.parallel_env(step_reward="pursuit").step_reward
    # QP corrected: 0.5(R_mq1+R_mq2) + 0.5(R_d1+R_d2/5) - 0.5 R_tq2, by hand for the three rows
    by_hand = [
        0.5 * (-10 / 180 + 1) + 0.5 * (0 - 3 / 5) - 0.0,
        0.5 * (-25 / 180 + 0) + 0.5 * (1 + 0) - 0.5,
        0.5 * (-90 / 180 + 0) + 0.5 * (0 - 3 / 5) - 0.5,
    ]
    assert np.allclose(pursuit(obs), SCALE * np.array(by_hand))
    # Under a scenario's own cone (30 degrees) the second row has the opponent in ours.
    wide = duel.parallel_env(step_reward="pursuit", q_max_deg=30).step_reward
    assert wide(obs)[1] == pytest.approx(SCALE * (by_hand[1] + 0.5))
    escape = duel.batch_env(2, step_reward="escape").step_reward
    assert np.allclose(escape(obs), SCALE * CORRECTED["QE"](terms(obs)))
    env = gymnasium.make("duel/Duel-v0", step_reward="advantage")
    env.reset(seed=0)
    _, reward, *_ = env.step(np.zeros(3))
    assert reward != 0.0  # the shaping is paid every step, not only at the end
    with pytest.raises(DuelError, match="step_reward 'chase': no such shaping set; known: pursuit, escape"):
        duel.vector_env(2, step_reward="chase")


def test_the_sb3_vector_face_follows_sb3s_conventions_and_trains_ppo_and_sac(tmp_path):
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from duel.envs.sb3 import normalization_path, save_normalization

    venv = duel.sb3_vec_env(8, opponent="pursuit", scenario="pursued", max_steps=40)
    venv.seed(7)
    first = venv.reset()
    venv.seed(7)
    assert np.array_equal(first, venv.reset()) and first.shape == (8, 13)
    ends = []
    for _ in range(45):
        obs, rewards, dones, infos = venv.step(np.full((8, 3), 0.3))
        for i in np.flatnonzero(dones):
            ends.append(infos[i])
            assert infos[i]["terminal_observation"].shape == (13,)
            assert not np.array_equal(infos[i]["terminal_observation"], obs[i])  # obs: the next game's start
    assert len(ends) >= 8
    assert all(e["TimeLimit.truncated"] == (e["outcome"] == "timeout") for e in ends)
    assert all(e["is_success"] == (e["outcome"] in ("red_capture", "blue_ground")) for e in ends)
    PPO("MlpPolicy", VecMonitor(venv), n_steps=32, batch_size=64, seed=0, device="cpu").learn(512)

    normalized = VecNormalize(duel.sb3_vec_env(4, max_steps=30), norm_reward=False)
    model = SAC("MlpPolicy", normalized, seed=0, device="cpu", learning_starts=20, buffer_size=500)
    model.learn(200)
    model.save(tmp_path / "sac.zip")
    spec = f'sb3[path="{tmp_path}/sac.zip"]'
    raw = duel.load_agent(spec)  # no statistics saved yet: flown on raw observations
    assert raw.statistics is None
    assert save_normalization(normalized, tmp_path / "sac.zip") == normalization_path(tmp_path / "sac.zip")
    flown = duel.load_agent(spec)
    obs = venv.reset()[:4]
    expected, _ = model.predict(normalized.normalize_obs(obs), deterministic=True)
    assert np.allclose(flown.act_batch(obs, {}), np.clip(expected, -1, 1), atol=1e-5)
    assert not np.allclose(raw.act_batch(obs, {}), flown.act_batch(obs, {}), atol=1e-3)
    assert str(tmp_path / "sac.vecnormalize.json") in flown.files


def test_the_sb3_plugin_never_loads_pickled_normalization_and_checks_saved_statistics(tmp_path):
    import json

    from stable_baselines3 import PPO

    from duel.envs.sb3 import normalization_path

    model = tmp_path / "ppo.zip"
    PPO("MlpPolicy", duel.sb3_vec_env(2), n_steps=8, batch_size=8, device="cpu").save(model)
    (tmp_path / "vec_normalize.pkl").write_bytes(b"cos\nsystem\n(S'touch pwned'\ntR.")
    with pytest.raises(PluginError, match="vec_normalize.pkl beside it looks like pickled VecNormalize"):
        duel.load_agent(f'sb3[path="{model}"]')
    assert not (tmp_path / "pwned").exists()
    normalization_path(model).write_text(
        json.dumps(
            {"format": "duel-vecnormalize-1", "mean": [0] * 12, "var": [1] * 12, "clip_obs": 10, "epsilon": 1e-8}
        )
    )
    with pytest.raises(PluginError, match="statistics for 13 observations expected"):
        duel.load_agent(f'sb3[path="{model}"]')


def test_the_vector_face_normalizes_and_shapes_as_the_single_face_does():
    """Same seeds, same games: each vector row's observation and reward is the single env's, with normalize
    and step_reward on both."""
    from duel.envs.single import NORMALIZE_CENTER, NORMALIZE_SCALE
    from duel.sim.rewards import Shaping

    many = duel.vector_env(3, "hold", "pursued", normalize=True, step_reward="pursuit")
    raw = duel.vector_env(3, "hold", "pursued")
    obs, _ = many.reset(seed=4)
    plain, _ = raw.reset(seed=4)
    assert np.allclose(obs, (plain - NORMALIZE_CENTER) / NORMALIZE_SCALE, atol=1e-5)
    assert np.abs(obs).max() < 10  # order one, not metres
    actions = np.tile([0.2, 0.1, -0.3], (3, 1))
    obs, reward, *_ = many.step(actions)
    plain, plain_reward, *_ = raw.step(actions)
    shaping = Shaping("pursuit")(plain)
    assert np.allclose(reward, plain_reward + shaping) and (shaping != 0).all()
    assert np.allclose(obs, (plain - NORMALIZE_CENTER) / NORMALIZE_SCALE, atol=1e-5)
