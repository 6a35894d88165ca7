"""Render modes of the envs: ``"rgb_array"`` (a frame of both tracks) and ``"rerun"`` (the game, live).

``rgb_array``: a 540×960×3 ``uint8`` picture of the game so far (:func:`game_frame`):
the view from above with both tracks, cones, a scale bar and a north arrow, the
altitude profile, the distance and the capture timers; what Gymnasium's
``RecordVideo`` takes.

``rerun``: every step is logged as it is played to a Rerun viewer (one already
running: ``rerun`` or ``duel replay --web``) or, with ``rerun_path``, to a
``.rrd`` file, under the entities of ``duel run --out`` (:mod:`duel.io.record`):
``world/red``, ``world/blue`` and their cones, ``metrics/*``, ``log/outcome``.
"""

from __future__ import annotations

import math
import socket
import uuid
import warnings

import numpy as np

from duel.errors import DuelError
from duel.sim.core import SIDES
from duel.sim.physics import DT
from duel.sim.rules import Rules

RENDER_MODES = ("rgb_array", "rerun")
TRACK_EVERY = 10
"""Live logging redraws each flown path every this many steps (and at the end)."""


def check_render_mode(render_mode: str | None) -> None:

    if render_mode is not None and render_mode not in RENDER_MODES:
        raise DuelError(f"render_mode {render_mode!r}: choose None, {', '.join(map(repr, RENDER_MODES))}")


def game_frame(
    states: np.ndarray,
    timers: np.ndarray,
    rules: Rules,
    title: str = "",
    outcome: str | None = None,
    size: tuple[int, int] = (960, 540),
) -> np.ndarray:
    """The game so far as a (height, width, 3) uint8 picture a person can read.

    ``states`` (T, 2, 6) and ``timers`` (T, 2) are every step's state and capture timers. Left, the view from
    above (north up, east right) with both tracks, each aircraft's threat cone (its nose ± q_max, out to
    D_max, as seen from above), a scale bar and a north arrow; right, the altitude of both over time; above,
    the time, the distance and each capture timer against the 21 steps that capture.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    states = np.asarray(states, dtype=np.float64)
    width, height = size
    figure = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(figure)
    _from_above(figure.add_axes((0.05, 0.08, 0.5, 0.78)), states, rules)
    side = figure.add_axes((0.64, 0.14, 0.33, 0.66))
    seconds = np.arange(len(states)) * DT
    for i, who in enumerate(SIDES):
        side.plot(seconds, states[:, i, 1] / 1000, color=_COLOURS[who], lw=1.5, label=who)
    side.set_xlabel("time (s)")
    side.set_ylabel("altitude (km)")
    side.set_title("altitude", fontsize=10)
    side.grid(alpha=0.3)
    distance = float(np.linalg.norm(states[-1, 0, :3] - states[-1, 1, :3]))
    need = rules.capture_steps
    head = (
        f"t = {(len(states) - 1) * DT:.1f} s    distance {distance / 1000:.2f} km    "
        f"red holds blue {int(timers[-1, 0])}/{need} steps    blue holds red {int(timers[-1, 1])}/{need} steps"
    )
    figure.text(0.5, 0.955, title, ha="center", va="center", fontsize=11, weight="bold")
    figure.text(0.5, 0.905, head + (f"    ended: {outcome}" if outcome else ""), ha="center", va="center", fontsize=10)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


_COLOURS = {"red": "#d43c32", "blue": "#326ee6"}


def _from_above(top, states: np.ndarray, rules: Rules) -> None:
    """The view from above: both tracks and threat cones, a square view around them, a scale bar, north."""
    from matplotlib.patches import Wedge

    north_km, east_km = states[:, :, 0] / 1000, states[:, :, 2] / 1000
    reach = rules.d_max / 1000
    ring, half = reach - rules.d_min / 1000, rules.q_max_deg
    for i, who in enumerate(SIDES):
        colour, last = _COLOURS[who], (east_km[-1, i], north_km[-1, i])
        top.plot(east_km[:, i], north_km[:, i], color=colour, lw=1.5, label=who)
        top.plot(*last, "o", color=colour, ms=6)
        # The heading counts from north towards east; matplotlib's angles from east anticlockwise.
        centre = 90.0 - math.degrees(states[-1, i, 5])
        top.add_patch(Wedge(last, reach, centre - half, centre + half, width=ring, color=colour, alpha=0.18, lw=0))
    low_e, high_e = east_km.min() - reach, east_km.max() + reach
    low_n, high_n = north_km.min() - reach, north_km.max() + reach
    span = max(high_e - low_e, high_n - low_n)
    mid_e, mid_n = (low_e + high_e) / 2, (low_n + high_n) / 2
    top.set_xlim(mid_e - span / 2, mid_e + span / 2)
    top.set_ylim(mid_n - span / 2, mid_n + span / 2)
    top.set_aspect("equal")
    top.set_xlabel("east (km)")
    top.set_ylabel("north (km)")
    top.grid(alpha=0.3)
    bar = _scale_km(span)
    x0, y0 = mid_e - span / 2 + 0.05 * span, mid_n - span / 2 + 0.05 * span
    top.plot([x0, x0 + bar], [y0, y0], color="black", lw=3)
    top.text(x0 + bar / 2, y0 + 0.02 * span, f"{bar:g} km", ha="center", va="bottom", fontsize=9)
    ax, ay = mid_e + span / 2 - 0.07 * span, mid_n + span / 2 - 0.16 * span
    arrow = {"arrowstyle": "-|>", "color": "black", "lw": 1.5}
    top.annotate(
        "N", (ax, ay + 0.1 * span), (ax, ay), ha="center", va="top", fontsize=11, weight="bold", arrowprops=arrow
    )
    zone = f"shaded: threat zone\n±{half:g}°, {rules.d_min / 1000:g}–{rules.d_max / 1000:g} km"
    top.legend(loc="upper left", fontsize=9, title=zone, title_fontsize=8)


def _scale_km(span_km: float) -> float:
    """A round length near a fifth of the view for the scale bar: 1, 2 or 5 times a power of ten km."""
    target = span_km / 5
    power = 10 ** math.floor(math.log10(target))
    return max(m * power for m in (1, 2, 5) if m * power <= target)


VIEWER = ("127.0.0.1", 9876)
"""Where the Rerun SDK looks for a viewer by default (``rerun+http://127.0.0.1:9876/proxy``)."""


def _viewer_listening(timeout_s: float = 0.2) -> bool:
    try:
        with socket.create_connection(VIEWER, timeout=timeout_s):
            return True
    except OSError:
        return False


class LiveRecording:
    """One game logged step by step to a Rerun viewer (``path`` None) or to the ``.rrd`` file at ``path``."""

    def __init__(self, rules: Rules, title: str, path: str | None = None):
        # Rerun loads only for the rerun mode: an env made for rgb_array or training never pays for it.
        import rerun as rr

        from duel.io.record import APP, blueprint, log_scene

        self.rr = rr
        self.rec = None
        self.track: list[np.ndarray] = []
        self.options: dict[str, str] = {}
        if path is None and not _viewer_listening():
            # Connecting anyway would stall every close for the SDK's 5 s retry, then print gRPC errors.
            warnings.warn(
                f"render_mode='rerun': no Rerun viewer at {VIEWER[0]}:{VIEWER[1]}, so nothing is shown; "
                "start one (rerun, or duel replay --web) or give rerun_path= to write the game to a file",
                stacklevel=2,
            )
            return
        self.rec = rr.RecordingStream(APP, recording_id=str(uuid.uuid4()))
        if path is None:
            self.rec.connect_grpc(default_blueprint=blueprint())
        else:
            self.rec.save(path, default_blueprint=blueprint())
        log_scene(self.rec, rules, title)

    def log(
        self,
        step: int,
        state: np.ndarray,
        distance: float,
        q: np.ndarray,
        timers: np.ndarray,
        outcome: str | None = None,
        options: dict[str, str | None] | None = None,
    ) -> None:
        """Step ``step``: both aircraft's ``state`` (2, 6), d, each side's q_m (2,) and capture timer (2,), and
        the option each side that shows one is running (``options``)."""
        from duel.io.record import attitude_quaternions, log_track  # Rerun's module, as above

        rr, rec = self.rr, self.rec
        if rec is None:  # no viewer to show it to
            return
        rec.set_time("step", sequence=step)
        rec.set_time("sim_time", duration=step * DT)
        self.track.append(state[:, :3].copy())
        for i, side in enumerate(SIDES):
            rec.log(f"world/{side}", rr.Points3D.from_fields(positions=[state[i, :3]]))
            rec.log(
                f"world/{side}/cone",
                rr.Transform3D(translation=state[i, :3], quaternion=attitude_quaternions(state[i, 4], state[i, 5])),
            )
        rec.log("metrics/distance", rr.Scalars([distance]))
        rec.log("metrics/q_m", rr.Scalars(np.degrees(q)))
        rec.log("metrics/capture_timer", rr.Scalars(timers.astype(np.float64)))
        for side, option in (options or {}).items():
            label = "-" if option is None else str(option)
            if self.options.get(side) != label:  # a state change where the running option changes, as on file
                self.options[side] = label
                rec.log(f"option/{side}", rr.StateChange(state=label))
        if outcome is not None or step % TRACK_EVERY == 0:  # the whole path so far: a line, not a point a step
            for i, side in enumerate(SIDES):
                log_track(rec, side, np.array(self.track)[:, i])
        if outcome is not None:
            rec.log("log/outcome", rr.TextLog(f"{outcome} at step {step}", level=rr.TextLogLevel.INFO))

    def close(self) -> None:
        if self.rec is not None:
            self.rec.disconnect()


__all__ = ["RENDER_MODES", "LiveRecording", "check_render_mode", "game_frame"]
