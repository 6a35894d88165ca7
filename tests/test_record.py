"""Recordings read back with rerun's RrdReader and compared with the game that made them."""

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rerun.chunk import RrdReader

import duel
from duel.arena.play import play_game
from duel.errors import RecordingError
from duel.io.record import attitude_quaternions, write_recording


class Phased:
    """Holds course; says it runs option "SC" for 30 steps, then "QP"."""

    def reset(self, side, seed):
        self.steps = 0
        self.option = "SC"

    def act(self, obs, info):
        self.steps += 1
        self.option = "SC" if self.steps < 30 else "QP"
        return np.zeros(3)


def columns(chunk):
    """A chunk as {column: python values}; times as integer nanoseconds, wall-clock log_time dropped."""
    batch = chunk.to_record_batch()
    out = {}
    for name, column in zip(batch.schema.names, batch.columns):
        if name == "log_time":
            continue
        if pa.types.is_duration(column.type):
            column = column.cast(pa.int64())
        out[name] = column.to_pylist()
    return out


def read(path):
    """entity -> {column: values in step order} for the recording's temporal data, plus static."""
    reader = RrdReader(path)
    temporal, static = {}, {}
    for chunk in reader.stream(store=reader.recordings()[0]):
        table = columns(chunk)
        entity = str(chunk.entity_path)
        if chunk.is_static:
            static.setdefault(entity, {}).update(table)
            continue
        rows = temporal.setdefault(entity, {})
        for key, values in table.items():
            rows.setdefault(key, []).extend(values)
    for rows in temporal.values():
        order = np.argsort(rows["step"], kind="stable")
        for key in rows:
            rows[key] = [rows[key][i] for i in order]
    views = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        table = columns(chunk)
        views.update(v[0] for v in table.get("ViewBlueprint:class_identifier", []) if v)
    return temporal, static, views


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    scenario = duel.load_scenario("training")
    result = play_game("tests.test_record:Phased", "scripted", scenario, seed=5, record=True)
    path = tmp_path_factory.mktemp("rec") / "game.rrd"
    write_recording(path, result.trace, scenario.game_rules(), "test game", f"outcome {result.outcome}")
    return result, path, read(path)


def test_positions_on_the_step_timeline_match_the_game(recorded):
    result, _, (temporal, _, _) = recorded
    state = result.trace.arrays()["state"]
    assert len(state) == result.steps + 1
    for i, side in enumerate(("red", "blue")):
        rows = temporal[f"/world/{side}"]
        assert rows["step"] == list(range(result.steps + 1))
        positions = np.array([p[0] for p in rows["Points3D:positions"]])
        assert np.allclose(positions, state[:, i, :3], rtol=1e-6, atol=0.5)  # stored as float32
        sim_time = np.array(rows["sim_time"]) / 1e9
        assert np.allclose(sim_time, np.arange(result.steps + 1) * 0.1)


def test_distance_angles_and_timers_match_the_game(recorded):
    result, _, (temporal, static, _) = recorded
    arrays = result.trace.arrays()
    state = arrays["state"]
    distance = np.array([v[0] for v in temporal["/metrics/distance"]["Scalars:scalars"]])
    assert np.allclose(distance, np.linalg.norm(state[:, 1, :3] - state[:, 0, :3], axis=1))
    q_m = np.array(temporal["/metrics/q_m"]["Scalars:scalars"])  # (T, 2): red, blue
    assert np.allclose(q_m, np.degrees(arrays["q"]))
    assert 0 <= q_m.min() and q_m.max() <= 180
    assert static["/metrics/q_m"]["SeriesLines:names"] == [["red", "blue"]]
    timer = [v[1] for v in temporal["/metrics/capture_timer"]["Scalars:scalars"]]
    assert timer == arrays["timers"][:, 1].tolist()
    if result.outcome == "blue_capture":
        assert timer[-1] == 21


def test_option_timeline_marks_each_change(recorded):
    _, _, (temporal, static, _) = recorded
    rows = temporal["/option/red"]
    # Step k shows the option that chose the action flown in step k; act call 30 chose "QP".
    assert rows["step"] == [0, 30] and [s[0] for s in rows["StateChange:state"]] == ["SC", "QP"]
    assert "/option/blue" not in temporal  # scripted exposes no option


def test_outcome_log_line_and_cones(recorded):
    result, _, (temporal, static, _) = recorded
    log = temporal["/log/outcome"]
    assert log["TextLog:text"] == [[f"outcome {result.outcome}"]] and log["step"] == [result.steps]
    assert "LineStrips3D:strips" in static["/world/red/cone"]
    assert len(temporal["/world/blue/cone"]["Transform3D:translation"]) == result.steps + 1


def test_default_blueprint_shows_3d_series_and_options(recorded):
    *_, (_, _, views) = recorded
    assert {"3D", "TimeSeries", "StateTimeline", "TextLog"} <= views


def test_the_blueprint_sent_from_cached_chunks_is_the_one_rerun_would_send(recorded, tmp_path, monkeypatch):
    from duel.io import record

    def moved(rec, path):
        raise AttributeError("rerun's internals moved")

    result, _, (_, _, views) = recorded
    monkeypatch.setattr(record, "_save_with_cached_blueprint", moved)  # the public way instead
    path = tmp_path / "public.rrd"
    write_recording(path, result.trace, duel.load_scenario("training").game_rules(), "test game", "outcome")
    assert read(path)[2] == views


def test_the_blueprint_opens_the_file_as_the_apps_default(recorded):
    # The viewer takes a file's blueprint as its default layout only when the blueprint store and its
    # activation come first: sent after the recording's first message, it is in the file but not shown.
    _, path, _ = recorded
    printed = subprocess.run(
        [str(Path(sys.executable).with_name("rerun")), "rrd", "print", str(path)], capture_output=True, text=True
    ).stdout
    kinds = re.findall(r"StoreInfo \{\s*store_id: StoreId\(\s*(\w+),", printed)
    assert kinds[0] == "Blueprint", kinds[:3]
    activation = printed.index("BlueprintActivationCommand")
    assert "make_default: true" in printed[activation : activation + 200]
    assert activation < printed.index("Recording,")


def test_cone_attitude_points_along_the_velocity():
    theta, phi = np.radians([0, 30, -45, 10]), np.radians([0, 90, -120, 179])
    for q, t, p in zip(attitude_quaternions(theta, phi), theta, phi):
        x, y, z, w = q
        # Rotate +X by the quaternion.
        forward = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
        expected = [math.cos(t) * math.cos(p), math.sin(t), math.cos(t) * math.sin(p)]
        assert forward == pytest.approx(expected, abs=1e-12)


def test_missing_folder_is_refused_and_nothing_is_left(tmp_path):
    result = play_game("hold", "hold", duel.load_scenario("training", max_steps=5), seed=0, record=True)
    with pytest.raises(RecordingError, match="does not exist"):
        write_recording(tmp_path / "no" / "x.rrd", result.trace, duel.Rules(), "t", "o")
    write_recording(tmp_path / "x.rrd", result.trace, duel.Rules(), "t", "o")
    assert [p.name for p in tmp_path.iterdir()] == ["x.rrd"]


def test_live_logging_and_a_recorded_file_hold_the_same_entities(tmp_path):
    """One viewer layout: the tracks, cones, metrics and option timeline of a recorded game are all in the
    live log of the same game."""
    from rerun.chunk import RrdReader

    live = tmp_path / "live.rrd"
    env = duel.single_agent_env("rule_option", "pursued", render_mode="rerun", rerun_path=str(live))
    env.reset(seed=3)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(3))
        done = terminated or truncated
    env.close()
    game = play_game("hold", "rule_option", "pursued", 3, record=True)
    recorded = write_recording(
        tmp_path / "file.rrd", game.trace, duel.load_scenario("pursued").game_rules(), game.title, game.summary
    )

    def entities(path):
        return {
            str(chunk.entity_path)
            for chunk in RrdReader(str(path)).stream()
            if str(chunk.entity_path).startswith(("/world", "/metrics", "/option", "/log", "/description"))
        }

    assert entities(live) == entities(recorded)
    assert {"/world/tracks/red", "/world/tracks/blue", "/option/blue", "/log/outcome"} <= entities(live)


@given(data=st.data())
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_a_damaged_recording_is_one_line_or_reads(recorded, tmp_path, data):
    """A recording cut short, with bytes flipped, or padded: one RecordingError line, or it reads (never
    another exception, nor a panic from Rerun's reader)."""
    from duel.io.record import read_chunks

    original = recorded[1].read_bytes()
    damage = data.draw(st.sampled_from(["cut", "flip", "pad"]))
    at = data.draw(st.integers(0, len(original) - 1))
    if damage == "cut":
        damaged = original[:at]
    elif damage == "flip":
        damaged = original[:at] + bytes([original[at] ^ data.draw(st.integers(1, 255))]) + original[at + 1 :]
    else:
        damaged = original + data.draw(st.binary(min_size=1, max_size=64))
    path = tmp_path / "damaged.rrd"
    path.write_bytes(damaged)
    try:
        read_chunks(path)
    except RecordingError as err:
        assert "\n" not in str(err) and str(err).startswith(str(path))


def test_a_recording_on_which_rerun_s_reader_aborts_is_one_line(tmp_path):
    """tests/data/rerun_abort.rrd is a real recording with one byte flipped (found by the fuzz test above): on
    it, rerun-sdk 0.41's reader aborts the process that reads it (SIGABRT, a panic in its compiled code)."""
    damaged = Path(__file__).parent / "data" / "rerun_abort.rrd"
    for args in (["export", str(damaged), str(tmp_path / "out.acmi")], ["replay", str(damaged), "--web"]):
        proc = subprocess.run(
            [sys.executable, "-m", "duel.cli", *args], capture_output=True, text=True, timeout=300, check=False
        )
        assert proc.returncode == 2, proc.stderr[-300:]
        assert (
            proc.stderr
            == f"duel: error: {damaged}: a damaged or truncated Rerun recording (it cannot be read to its end)\n"
        )
    assert not (tmp_path / "out.acmi").exists()
