"""Tacview ACMI 2.2 text: how a game travels to someone else's replay tool.

``duel export GAME.rrd GAME.acmi`` (or ``duel run ... --out GAME.acmi``) writes

    FileType=text/acmi/tacview
    FileVersion=2.2
    0,ReferenceTime=2026-01-01T00:00:00Z
    0,ReferenceLongitude=30
    0,ReferenceLatitude=45
    0,Title=pursuit (red) vs scripted (blue) on pursued, seed 7
    #0.00
    1,T=0.0012|0.0201|3500.0|0|2.0|50.0,Name=pursuit,Color=Red,Coalition=Red,Type=Air+FixedWing
    2,T=...
    #0.10
    ...

one frame (``#seconds``) per step of 0.1 s, and at the last one the outcome: a ``Message`` event with the game's
one-line summary, and for each aircraft the game ends for (captured, on the ground, collided) a ``Destroyed`` event and
its removal (``-1``), so Tacview shows who was lost and when. Positions go from the testbed's metres (X north, Y up, Z
east, about the scenario centre) to degrees of longitude and latitude about the fixed reference point :data:`REFERENCE`
(a local flat-earth map, exact to well under a metre over the tens of kilometres a game spans) and metres of altitude; T
holds longitude|latitude|altitude|roll|pitch|yaw, the two coordinates as offsets from the reference. The kinematic model
has no roll, so roll is 0; pitch is θ and yaw the heading φ (from north towards east), in degrees.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np

from duel.errors import RecordingError
from duel.io.files import write_text
from duel.sim.core import SIDES
from duel.sim.physics import DT

REFERENCE = (30.0, 45.0)
"""(longitude, latitude) in degrees of the scenario centre on the map."""
EARTH_RADIUS_M = 6_371_000.0
REFERENCE_TIME = "2026-01-01T00:00:00Z"
_IDS = {"red": 1, "blue": 2}


def to_degrees(north_m: np.ndarray, east_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets in metres from the reference -> (longitude, latitude) offsets in degrees."""
    latitude = np.degrees(north_m / EARTH_RADIUS_M)
    longitude = np.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(REFERENCE[1]))))
    return longitude, latitude


def to_metres(longitude: np.ndarray, latitude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The inverse of :func:`to_degrees`: (north, east) in metres."""
    north = np.radians(latitude) * EARTH_RADIUS_M
    east = np.radians(longitude) * EARTH_RADIUS_M * math.cos(math.radians(REFERENCE[1]))
    return north, east


LOST = {
    "red_capture": ("blue",),
    "blue_capture": ("red",),
    "mutual_capture": ("red", "blue"),
    "collision": ("red", "blue"),
    "red_ground": ("red",),
    "blue_ground": ("blue",),
    "double_ground": ("red", "blue"),
    "timeout": (),
    "forfeit": (),
}
"""The aircraft each ending takes out of the sky (a timeout or a forfeit: none)."""


def write_acmi(
    path: str | Path,
    state: np.ndarray,
    names: dict[str, str],
    title: str,
    outcome: str | None = None,
    summary: str = "",
) -> Path:
    """Write a game's states (T, 2, 6: steps, red/blue, x y z v theta phi) as ACMI text, atomically; with
    its ``outcome`` label, the events of its end (see the module docstring)."""
    path = Path(path)
    check_output(path)
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 3 or state.shape[1:] != (2, 6):
        raise RecordingError(f"{path}: states of shape {state.shape}, expected (steps, 2, 6)")
    if not np.isfinite(state).all():  # Tacview would read "nan" as a missing value and the track as broken
        step, side = np.argwhere(~np.isfinite(state))[0][:2]
        raise RecordingError(f"{path}: {SIDES[side]}'s state at step {step} is not finite; nothing written")
    lines = [
        "FileType=text/acmi/tacview",
        "FileVersion=2.2",
        f"0,ReferenceTime={REFERENCE_TIME}",
        f"0,ReferenceLongitude={REFERENCE[0]:g}",
        f"0,ReferenceLatitude={REFERENCE[1]:g}",
        f"0,Title={_escape(title)}",
        "0,DataSource=duel",
    ]
    longitude, latitude = to_degrees(state[:, :, 0], state[:, :, 2])
    introduced = {
        s: f",Name={_escape(names[s])},Color={s.title()},Coalition={s.title()},Type=Air+FixedWing" for s in SIDES
    }
    for step in range(len(state)):
        lines.append(f"#{step * DT:.2f}")
        for i, side in enumerate(SIDES):
            _north, y, _east, v, theta, phi = state[step, i]
            t = (
                f"{longitude[step, i]:.7f}|{latitude[step, i]:.7f}|{y:.1f}|0|{math.degrees(theta):.2f}|"
                f"{math.degrees(phi) % 360.0:.2f}"
            )
            lines.append(f"{_IDS[side]:x},T={t}{introduced[side] if step == 0 else ''},IAS={v:.1f}")
    if outcome is not None:
        lines.append(f"0,Event=Message|{'|'.join(f'{_IDS[s]:x}' for s in SIDES)}|{_escape(summary or outcome)}")
        for side in LOST.get(outcome, ()):
            lines.append(f"0,Event=Destroyed|{_IDS[side]:x}|{_escape(outcome.replace('_', ' '))}")
        lines += [f"-{_IDS[side]:x}" for side in LOST.get(outcome, ())]
    try:
        return write_text(path, "\n".join(lines) + "\n")
    except PermissionError as err:
        raise RecordingError(f"{path}: cannot write in {path.parent} ({err.strerror})") from None


def check_output(path: str | Path, recording: str | Path | None = None) -> Path:
    """``path`` if an ACMI file can be put there (and it is not ``recording``), else :class:`RecordingError`."""
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path}: is a folder; name the ACMI file to write, e.g. {path / 'game.acmi'}")
    if not path.parent.is_dir():
        raise RecordingError(f"{path}: folder {path.parent} does not exist")
    if recording is not None and _same_file(path, Path(recording)):
        raise RecordingError(f"{path}: is the recording being exported; name another file for the ACMI text")
    return path


def _same_file(a: Path, b: Path) -> bool:
    """One file under two names (the same path, a link, a hard link) or, if neither exists yet, one path."""
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist: only the same spelled-out path can be the same file
        return a.resolve() == b.resolve()


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace(",", "\\,").replace("\n", " ")


def read_recording(path: str | Path) -> tuple[np.ndarray, dict[str, str], str, str]:
    """A duel recording's states (T, 2, 6), the two agents' names, its title and its outcome line
    (``"red wins: red_capture after 212 steps"``; empty if it has none), from its ``.rrd``.

    A recording of anything else, even one with ``/world/red`` and ``/world/blue`` entities, raises
    :class:`RecordingError` naming the entity and what it lacks; so do positions or attitudes that are not finite."""
    # Reading a recording needs Rerun (and its pyarrow); writing ACMI from a game does not.
    import pyarrow as pa

    from duel.io.record import read_chunks

    rows: dict[tuple[str, str], dict[int, list]] = {}
    title = summary = ""
    for chunk in read_chunks(path):  # the blueprint's chunks name no /world or /description entity
        entity = str(chunk.entity_path)
        batch = chunk.to_record_batch()
        table = {name: column for name, column in zip(batch.schema.names, batch.columns)}
        if entity == "/description" and "TextDocument:text" in table:
            texts = table["TextDocument:text"].to_pylist()
            title = str(texts[0][0]) if texts and texts[0] else ""
        if entity == "/log/outcome" and "TextLog:text" in table:
            texts = table["TextLog:text"].to_pylist()
            summary = str(texts[-1][0]) if texts and texts[-1] else ""
        if chunk.is_static or "step" not in table:
            continue
        try:
            steps = table["step"].cast(pa.int64()).to_pylist()
        except pa.ArrowException:
            raise RecordingError(
                f"{path}: not a duel game: the step timeline of {entity} is not a count of steps"
            ) from None
        for column in ("Points3D:positions", "Transform3D:quaternion"):
            if column in table:
                rows.setdefault((entity, column), {}).update(zip(steps, table[column].to_pylist()))
    tracks = {}
    for side in SIDES:
        tracks[side] = (
            _track(path, rows, f"/world/{side}", "Points3D:positions", 3),
            _track(path, rows, f"/world/{side}/cone", "Transform3D:quaternion", 4),
        )
    counts = {len(track) for pair in tracks.values() for track in pair}
    if len(counts) > 1:
        raise RecordingError(f"{path}: not a duel game: its tracks have different lengths ({sorted(counts)} steps)")
    match = re.match(r"(.*) \(red\) vs (.*) \(blue\) on ", title)
    names = {"red": match[1], "blue": match[2]} if match else {"red": "red", "blue": "blue"}
    return _states(tracks, counts.pop()), names, title, summary


def _states(tracks: dict[str, tuple[np.ndarray, np.ndarray]], count: int) -> np.ndarray:
    """The states (count, 2, 6) of each side's positions and cone attitudes: what a recording keeps of them."""
    state = np.zeros((count, 2, 6))
    for i, side in enumerate(SIDES):
        positions, turns = tracks[side]
        state[:, i, :3] = positions
        qx, qy, qz, qw = turns.T
        # The cone's +X turned by the quaternion is the velocity direction of eq. 4.
        fx, fy, fz = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 2 * (qx * qz - qw * qy)
        state[:, i, 4] = np.arcsin(np.clip(fy, -1.0, 1.0))
        state[:, i, 5] = np.arctan2(fz, fx)
        if count > 1:  # speed from the track: the recording keeps positions, not speeds
            speeds = np.linalg.norm(np.diff(state[:, i, :3], axis=0), axis=1) / DT
            state[:, i, 3] = np.r_[speeds[0], speeds]
    return state


def outcome_of(summary: str) -> str | None:
    """The outcome label in a game's one-line summary (:attr:`duel.arena.play.GameResult.summary`), or None."""
    match = re.match(r"\S+ wins: (\w+) after \d+ steps", summary)
    return match[1] if match and match[1] in LOST else None


def _track(path, rows: dict, entity: str, column: str, width: int) -> np.ndarray:
    """One entity's values on the step timeline as (steps, width): one finite point per step from 0 on."""
    values = rows.get((entity, column))
    if not values:
        raise RecordingError(f"{path}: not a duel game: {entity} has no {column} on a step timeline")
    missing = next((step for step in range(len(values)) if step not in values), None)
    if missing is not None:
        raise RecordingError(f"{path}: not a duel game: {entity} has no {column} at step {missing}")
    out = np.empty((len(values), width))
    for step, value in values.items():
        if not value or len(value) != 1 or value[0] is None or len(value[0]) != width:
            raise RecordingError(
                f"{path}: not a duel game: {entity} {column} at step {step} is not one point of {width} numbers"
            )
        out[step] = value[0]
    if not np.isfinite(out).all():
        step = int(np.argwhere(~np.isfinite(out))[0][0])
        raise RecordingError(f"{path}: {entity} {column} at step {step} is not finite")
    return out


def export(rrd: str | Path, acmi: str | Path) -> Path:
    """``duel export``: a recorded game as ACMI text; the output is checked before the recording is read."""
    check_output(acmi, rrd)
    state, names, title, summary = read_recording(rrd)
    return write_acmi(acmi, state, names, title, outcome_of(summary), summary)
