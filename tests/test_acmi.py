"""Tacview ACMI export: the text parses, and its tracks are the recording's."""

import math
import uuid

import numpy as np
import pytest
import rerun as rr

import duel
from duel.arena.play import play_game
from duel.cli import main
from duel.errors import RecordingError
from duel.io.acmi import REFERENCE, to_metres, write_acmi
from duel.sim.core import SIDES


def parse_acmi(text: str) -> dict:
    """A small ACMI 2.2 reader: header properties, object properties, and per frame each object's T."""
    lines = text.splitlines()
    assert lines[0] == "FileType=text/acmi/tacview" and lines[1] == "FileVersion=2.2"
    header, objects, frames, time, events, removed = {}, {}, [], None, [], []
    for line in lines[2:]:
        if line.startswith("#"):
            time = float(line[1:])
            frames.append((time, {}))
            continue
        if line.startswith("-"):
            removed.append((time, line[1:]))
            continue
        if line.startswith("0,Event="):
            events.append((time, line[len("0,Event=") :].replace("\\,", ",")))
            continue
        ident, _, rest = line.partition(",")
        fields = dict(f.split("=", 1) for f in rest.replace("\\,", "\x00").split(","))
        fields = {k: v.replace("\x00", ",") for k, v in fields.items()}
        if ident == "0":
            header.update(fields)
            continue
        objects.setdefault(ident, {}).update({k: v for k, v in fields.items() if k != "T"})
        frames[-1][1][ident] = [float(x) if x else math.nan for x in fields["T"].split("|")]
    return {"header": header, "objects": objects, "frames": frames, "events": events, "removed": removed}


@pytest.mark.parametrize("via", ["run", "export"])
def test_the_acmi_tracks_are_the_game_s(via, tmp_path, capsys):
    scenario = duel.load_scenario("pursued")
    game = play_game("pursuit", "scripted", scenario, seed=7, record=True)
    state = game.trace.arrays()["state"]
    acmi = tmp_path / "game.acmi"
    if via == "run":
        assert (
            main(
                [
                    "run",
                    "--red",
                    "pursuit",
                    "--blue",
                    "scripted",
                    "--scenario",
                    "pursued",
                    "--seed",
                    "7",
                    "--out",
                    str(acmi),
                ]
            )
            == 0
        )
    else:
        rrd = tmp_path / "game.rrd"
        assert (
            main(
                [
                    "run",
                    "--red",
                    "pursuit",
                    "--blue",
                    "scripted",
                    "--scenario",
                    "pursued",
                    "--seed",
                    "7",
                    "--out",
                    str(rrd),
                ]
            )
            == 0
        )
        assert main(["export", str(rrd), str(acmi)]) == 0
    parsed = parse_acmi(acmi.read_text())
    assert parsed["header"]["ReferenceLongitude"] == f"{REFERENCE[0]:g}" and "ReferenceTime" in parsed["header"]
    assert parsed["header"]["Title"] == game.title
    assert parsed["objects"]["1"]["Name"] == "pursuit" and parsed["objects"]["1"]["Color"] == "Red"
    assert parsed["objects"]["2"]["Name"] == "scripted" and parsed["objects"]["2"]["Color"] == "Blue"
    assert len(parsed["frames"]) == len(state) and parsed["frames"][-1][0] == pytest.approx((len(state) - 1) * 0.1)
    for ident, side in (("1", 0), ("2", 1)):
        t = np.array([frame[ident] for _, frame in parsed["frames"]])
        north, east = to_metres(t[:, 0], t[:, 1])
        assert np.abs(north - state[:, side, 0]).max() < 1.0 and np.abs(east - state[:, side, 2]).max() < 1.0
        assert np.abs(t[:, 2] - state[:, side, 1]).max() < 0.1
        assert np.abs(t[:, 4] - np.degrees(state[:, side, 4])).max() < 0.01
        heading = np.radians(t[:, 5]) - state[:, side, 5]
        assert np.abs(np.angle(np.exp(1j * heading))).max() < 1e-3
    # The end, as Tacview shows it: the summary, and the captured aircraft lost and gone at the last frame.
    end = parsed["frames"][-1][0]
    assert game.outcome == "red_capture"
    assert parsed["events"] == [
        (end, f"Message|1|2|{game.summary} (pursuit vs scripted, pursued, seed 7)"),
        (end, "Destroyed|2|red capture"),
    ]
    assert parsed["removed"] == [(end, "2")]


@pytest.mark.parametrize(
    "outcome, lost",
    [("collision", ["1", "2"]), ("timeout", []), ("blue_ground", ["2"]), ("mutual_capture", ["1", "2"])],
)
def test_each_ending_removes_the_aircraft_it_ends_for(outcome, lost, tmp_path):
    state = np.zeros((3, 2, 6))
    state[:, :, 1], state[:, :, 3] = 3000.0, 100.0
    path = write_acmi(tmp_path / "g.acmi", state, {"red": "a", "blue": "b"}, "a vs b", outcome, "how it ended")
    parsed = parse_acmi(path.read_text())
    assert [ident for _, ident in parsed["removed"]] == lost
    assert parsed["events"][0] == (pytest.approx(0.2), "Message|1|2|how it ended")
    assert [e.split("|")[1] for _, e in parsed["events"][1:]] == lost


def test_export_refuses_what_is_not_a_duel_game(tmp_path, capsys):
    (tmp_path / "x.rrd").write_bytes(b"RRF2 garbage")
    assert main(["export", str(tmp_path / "x.rrd"), str(tmp_path / "x.acmi")]) == 2
    assert "damaged or truncated" in capsys.readouterr().err and not (tmp_path / "x.acmi").exists()
    assert main(["export", str(tmp_path / "x.rrd"), str(tmp_path / "x.txt")]) == 2
    assert "name the ACMI file with .acmi" in capsys.readouterr().err


def write_rrd(path, log):
    """An .rrd written with rerun-sdk directly, as another application would: ``log(rec)`` fills it."""
    rec = rr.RecordingStream("someone_else", recording_id=str(uuid.uuid4()))
    rec.save(str(path))
    log(rec)
    rec.disconnect()  # writes the footer
    return path


def duel_layout(positions=None, steps=None, cones=SIDES, timeline="step", points=1):
    """The entities duel writes for a game, each part replaceable to make a recording that is not one."""
    positions = {side: np.zeros((3, 3)) for side in SIDES} if positions is None else positions

    def log(rec):
        for side in SIDES:
            rows = steps[side] if steps else np.arange(len(positions[side]))
            times = [rr.TimeColumn(timeline, sequence=rows)]
            column = rr.Points3D.columns(positions=np.repeat(positions[side], points, axis=0))
            rec.send_columns(f"world/{side}", times, column.partition([points] * len(rows)))
            if side in cones:
                rec.send_columns(
                    f"world/{side}/cone",
                    times,
                    rr.Transform3D.columns(
                        translation=positions[side], quaternion=np.tile([0.0, 0.0, 0.0, 1.0], (len(rows), 1))
                    ),
                )

    return log


def with_nan(side, step):
    positions = {s: np.zeros((3, 3)) for s in SIDES}
    positions[side][step, 1] = np.nan
    return positions


@pytest.mark.parametrize(
    "log, message",
    [
        (duel_layout(timeline="frame"), "not a duel game: /world/red has no Points3D:positions on a step timeline"),
        (
            duel_layout(cones=("red",)),
            "not a duel game: /world/blue/cone has no Transform3D:quaternion on a step timeline",
        ),
        (
            duel_layout(steps={"red": [0, 1, 3], "blue": [0, 1, 2]}),
            "not a duel game: /world/red has no Points3D:positions at step 2",
        ),
        (
            duel_layout(points=2),
            "not a duel game: /world/red Points3D:positions at step 0 is not one point of 3 numbers",
        ),
        (
            duel_layout(positions={"red": np.zeros((3, 3)), "blue": np.zeros((2, 3))}),
            "not a duel game: its tracks have different lengths ([2, 3] steps)",
        ),
        (duel_layout(positions=with_nan("blue", 1)), "/world/blue Points3D:positions at step 1 is not finite"),
    ],
)
def test_export_refuses_recordings_that_are_not_duel_games_in_one_line(log, message, tmp_path, capsys):
    rrd = write_rrd(tmp_path / "other.rrd", log)
    before = rrd.read_bytes()
    assert main(["export", str(rrd), str(tmp_path / "other.acmi")]) == 2
    err = capsys.readouterr().err
    assert err == f"duel: error: {rrd}: {message}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.rrd"] and rrd.read_bytes() == before


@pytest.fixture
def recorded(tmp_path):
    rrd = tmp_path / "g.rrd"
    assert (
        main(
            ["run", "--red", "pursuit", "--blue", "scripted", "--scenario", "pursued", "--seed", "7", "--out", str(rrd)]
        )
        == 0
    )
    return rrd


def test_export_never_writes_over_its_input_or_into_a_folder(recorded, tmp_path, capsys):
    capsys.readouterr()
    as_acmi = recorded.rename(tmp_path / "g.acmi")  # a recording under the output's name
    before = as_acmi.read_bytes()
    (tmp_path / "link.acmi").symlink_to(as_acmi)
    (tmp_path / "folder.acmi").mkdir()
    (tmp_path / "folder").mkdir()
    for out, message in (
        (as_acmi, "is the recording being exported; name another file for the ACMI text"),
        (tmp_path / "link.acmi", "is the recording being exported"),
        (
            tmp_path / "folder.acmi",
            f"is a folder; name the ACMI file to write, e.g. {tmp_path / 'folder.acmi' / 'game.acmi'}",
        ),
        (tmp_path / "folder", "is a folder; name the ACMI file to write"),
    ):
        assert main(["export", str(as_acmi), str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"duel: error: {out}: {message}") and err.count("\n") == 1
    assert as_acmi.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "folder.acmi", "g.acmi", "link.acmi"]
    assert not any((tmp_path / "folder.acmi").iterdir()) and not any((tmp_path / "folder").iterdir())
    assert main(["export", str(as_acmi), str(tmp_path / "g2.acmi")]) == 0  # the same recording, elsewhere


def test_write_acmi_refuses_states_that_are_not_finite(tmp_path):
    state = np.zeros((3, 2, 6))
    state[2, 1, 0] = np.inf
    with pytest.raises(RecordingError, match="blue's state at step 2 is not finite; nothing written"):
        write_acmi(tmp_path / "g.acmi", state, {"red": "a", "blue": "b"}, "t")
    assert not any(tmp_path.iterdir())
