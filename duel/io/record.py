"""Rerun recordings of games: per-step arrays sent as columns, with a ready blueprint.

A game's :class:`duel.arena.play.Trace` becomes one ``.rrd`` holding

| entity | what | timelines |
|---|---|---|
| ``world/red``, ``world/blue`` | the aircraft position (Points3D) | ``step``, ``sim_time`` |
| ``world/red/cone``, ``world/blue/cone`` | the threat cone (eq. 5) along the velocity | ``step``, ``sim_time`` |
| ``world/tracks/red``, ``world/tracks/blue`` | the whole flown path | static |
| ``metrics/distance`` | d, m | ``step``, ``sim_time`` |
| ``metrics/q_m`` | each side's off-nose angle q_m, degrees: two series, red then blue | ``step``, ``sim_time`` |
| ``metrics/capture_timer`` | each side's consecutive in-zone steps: two series, red then blue | ``step``, ``sim_time`` |
| ``option/red``, ``option/blue`` | the running option of an agent that exposes one | ``step``, ``sim_time`` |
| ``log/outcome`` | the outcome, winner and step, as a text log line | ``step``, ``sim_time`` |

Everything per step is kept in arrays during the game and sent with one ``send_columns`` per entity (tens of thousands
of ``log`` calls would cost seconds). The file is written beside its destination and moved into place only once
complete.
"""

from __future__ import annotations

import functools
import math
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from duel.errors import RecordingError
from duel.io.files import replacing_path
from duel.io.read import RECORDING, FileFault, check_size
from duel.sim.core import SIDES
from duel.sim.physics import DT
from duel.sim.rules import Rules

COLORS = {"red": 0xE63C32FF, "blue": 0x326EE6FF}  # packed RGBA: rerun converts these fastest
RRD_MAGIC = b"RRF2"
APP = "duel"
"""The Rerun application id of every duel recording: the viewer keeps one default layout per id."""


def blueprint() -> rrb.Blueprint:
    """3D view beside distance, q_m, capture timers and the option timeline."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="3D tracks"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="metrics/distance", name="distance (m)"),
                rrb.TimeSeriesView(origin="metrics/q_m", name="q_m (deg)"),
                rrb.TimeSeriesView(origin="metrics/capture_timer", name="capture timers (steps)"),
                rrb.StateTimelineView(origin="option", name="option"),
                rrb.TextLogView(origin="log", name="outcome"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def save_with_blueprint(rec: rr.RecordingStream, path: str | Path) -> None:
    """``rec.save(path, default_blueprint=blueprint())``, the blueprint from chunks built once per process.

    Logging a blueprint builds its Arrow columns in Python, view by view: 3 ms, a quarter of what a file costs. The
    chunks it makes are the same every time, so they are made once (written with the public ``Blueprint.save`` and read
    back with ``RrdReader``) and sent to each file's blueprint store. The file sink must be given the blueprint as it
    opens: a blueprint sent later, or into a memory sink, is in the file but the viewer does not take it as the default.
    Making that store takes two of rerun's internal calls (``rerun_bindings``, pinned with rerun in requirements.lock);
    should they change, the public ``save`` is used."""
    try:
        _save_with_cached_blueprint(rec, path)
    except (AttributeError, TypeError, ImportError):
        rec.save(str(path), default_blueprint=blueprint())


def _save_with_cached_blueprint(rec: rr.RecordingStream, path: str | Path) -> None:
    import rerun_bindings as bindings

    store = rr.RecordingStream._from_native(
        bindings.new_blueprint(application_id=APP, make_default=False, make_thread_default=False, default_enabled=True)
    )
    memory = store.memory_recording()
    store.send_chunks(_blueprint_chunks())
    bindings.save(path=str(path), default_blueprint=memory.storage, recording=rec.to_native(), write_footer=True)


@functools.cache
def _blueprint_chunks() -> tuple:
    from rerun.chunk import RrdReader

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "duel.rbl"
        blueprint().save(APP, path)
        reader = RrdReader(path)
        return tuple(reader.stream(store=reader.blueprints()[0]))


def cone_strips(rules: Rules, segments: int = 24) -> list[np.ndarray]:
    """A wireframe threat cone along +X: rims at d_min and d_max, and its edges."""
    angles = np.linspace(0.0, 2.0 * math.pi, segments + 1)
    strips = []
    for distance in (rules.d_min, rules.d_max):
        x, r = distance * math.cos(rules.q_max), distance * math.sin(rules.q_max)
        strips.append(np.stack([np.full_like(angles, x), r * np.cos(angles), r * np.sin(angles)], axis=1))
    rim = strips[-1]
    for i in range(0, segments, segments // 6):
        strips.append(np.stack([np.zeros(3), rim[i]]))
    return strips


def attitude_quaternions(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(x, y, z, w) quaternions turning +X onto the velocity direction of eq. 4.

    The rotation is a yaw of -phi about +Y (X north towards Z east) after a pitch of theta about +Z.
    """
    s1, c1 = np.sin(-phi / 2.0), np.cos(-phi / 2.0)
    s2, c2 = np.sin(theta / 2.0), np.cos(theta / 2.0)
    return np.stack([s1 * s2, s1 * c2, c1 * s2, c1 * c2], axis=-1)


def log_scene(rec: rr.RecordingStream, rules: Rules, title: str) -> None:
    """What every duel recording holds before its first step, written (:func:`write_recording`) or live
    (:class:`duel.envs.render.LiveRecording`): the axes, the title, each aircraft's marker and threat cone, and
    the per-side series' names and colours."""
    rec.log("description", rr.TextDocument(title), static=True)
    for entity, archetype in _scene(rules):
        rec.log(entity, archetype, static=True)


@functools.lru_cache(maxsize=8)
def _scene(rules: Rules) -> tuple:
    """The static entities of :func:`log_scene` but the title, built once per rule set: building them takes
    longer than logging them, and a tournament records hundreds of games under the same rules."""
    strips = cone_strips(rules)
    scene = [("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP)]
    for side in SIDES:
        color = COLORS[side]
        scene.append((f"world/{side}", rr.Points3D.from_fields(colors=[color], radii=[60.0], labels=[side])))
        scene.append((f"world/{side}/cone", rr.LineStrips3D(strips, colors=[color], radii=[8.0])))
    series = rr.SeriesLines(colors=[COLORS[side] for side in SIDES], names=list(SIDES))
    scene += [("metrics/q_m", series), ("metrics/capture_timer", series)]
    return tuple(scene)


def log_track(rec: rr.RecordingStream, side: str, positions: np.ndarray) -> None:
    """The path ``side`` has flown, as one line."""
    rec.log(
        f"world/tracks/{side}",
        rr.LineStrips3D([np.asarray(positions, dtype=np.float32)], colors=[COLORS[side]], radii=[10.0]),
        static=True,
    )


def write_recording(path: str | Path, trace, rules: Rules, title: str, outcome_line: str) -> Path:
    """Write one game's trace as an ``.rrd`` at ``path`` (atomically)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise RecordingError(f"{path}: folder {path.parent} does not exist")
    arrays = trace.arrays()
    state = arrays["state"]
    steps = np.arange(len(state))
    times = [rr.TimeColumn("step", sequence=steps), rr.TimeColumn("sim_time", duration=steps * DT)]
    with replacing_path(path) as tmp, rr.RecordingStream(APP, recording_id=str(uuid.uuid4())) as rec:
        save_with_blueprint(rec, tmp)
        log_scene(rec, rules, title)
        for i, side in enumerate(SIDES):
            positions = state[:, i, :3]
            rec.send_columns(f"world/{side}", times, rr.Points3D.columns(positions=positions))
            rec.send_columns(
                f"world/{side}/cone",
                times,
                rr.Transform3D.columns(
                    translation=positions, quaternion=attitude_quaternions(state[:, i, 4], state[:, i, 5])
                ),
            )
            log_track(rec, side, positions)
            if side in trace.options:
                _send_options(rec, side, trace.options[side], steps)
        # One entity per metric, one series per side (red first), as one column each.
        for entity, values in (
            ("metrics/distance", arrays["d"][:, None]),
            ("metrics/q_m", np.degrees(arrays["q"])),
            ("metrics/capture_timer", arrays["timers"].astype(np.float64)),
        ):
            rec.send_columns(
                entity, times, rr.Scalars.columns(scalars=values).partition([values.shape[1]] * len(values))
            )
        last = int(steps[-1])
        rec.set_time("step", sequence=last)
        rec.set_time("sim_time", duration=last * DT)
        rec.log("log/outcome", rr.TextLog(outcome_line, level=rr.TextLogLevel.INFO))
    return path


def _send_options(rec: rr.RecordingStream, side: str, options: list, steps: np.ndarray) -> None:
    """The option timeline: one state change wherever the running option changes."""
    labels = ["-" if o is None else o for o in options]
    changes = [0] + [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    values = sorted(set(labels))
    rec.log(f"option/{side}", rr.StateConfiguration(values=values, labels=values), static=True)
    idx = np.asarray(changes)
    rec.send_columns(
        f"option/{side}",
        [rr.TimeColumn("step", sequence=steps[idx]), rr.TimeColumn("sim_time", duration=steps[idx] * DT)],
        rr.StateChange.columns(state=[labels[i] for i in changes]),
    )


def check_recording(path: str | Path) -> Path:
    """``path`` if it is a readable duel recording, else :class:`RecordingError`."""
    read_chunks(path)
    return Path(path)


def read_chunks(path: str | Path) -> list:
    """Every chunk of a duel recording, read to its end once, or :class:`RecordingError` saying what it is not."""
    path = Path(path)
    try:
        check_size(path, RECORDING)
    except FileFault as err:
        raise RecordingError(str(err)) from None
    with path.open("rb") as f:
        head = f.read(len(RRD_MAGIC))
    if head != RRD_MAGIC:
        raise RecordingError(f"{path}: not a Rerun recording (.rrd)")
    damaged = f"{path}: a damaged or truncated Rerun recording (it cannot be read to its end)"
    _read_apart(path, damaged)
    import warnings

    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a file without its footer: the error below says it better
            chunks = list(RrdReader(str(path)).stream())
    except Exception:  # noqa: BLE001 - rerun's reader raises RuntimeError for any damage
        raise RecordingError(damaged) from None
    if not {"/world/red", "/world/blue"} <= {str(chunk.entity_path) for chunk in chunks}:
        raise RecordingError(f"{path}: a Rerun recording, but not of a duel game (no /world/red and /world/blue)")
    return chunks


_READ_TO_THE_END = (
    "import sys, warnings\n"
    "warnings.simplefilter('ignore')\n"
    "from rerun.chunk import RrdReader\n"
    "for _ in RrdReader(sys.argv[1]).stream():\n"
    "    pass\n"
)
READ_APART_LIMIT_S = 600.0


def _read_apart(path: Path, damaged: str) -> None:
    """Read ``path`` to its end once in a process of its own: on some damaged files Rerun's reader aborts the
    process that reads (a panic in its compiled code), which must not be duel's."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", _READ_TO_THE_END, str(path)],
            capture_output=True,
            timeout=READ_APART_LIMIT_S,
            check=False,
        )
    except subprocess.TimeoutExpired:
        raise RecordingError(
            f"{path}: reading it took over {READ_APART_LIMIT_S:g} s; not a recording duel wrote"
        ) from None
    if done.returncode != 0:
        raise RecordingError(damaged)
