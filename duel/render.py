"""Render modes of the envs: ``"rgb_array"`` (a frame of both tracks) and ``"rerun"`` (the game, live).

``rgb_array``: an H×W×3 ``uint8`` picture of the game so far seen from above
(north up, east right), both tracks and each aircraft's position now, fitted
to the frame; what Gymnasium's ``RecordVideo`` takes.

``rerun``: every step is logged as it is played to a Rerun viewer (one already
running: ``rerun`` or ``duel replay --web``) or, with ``rerun_path``, to a
``.rrd`` file, under the entities of ``duel run --out`` (:mod:`duel.record`):
``world/red``, ``world/blue`` and their cones, ``metrics/*``, ``log/outcome``.
"""

from __future__ import annotations

import math
import socket
import uuid
import warnings

import numpy as np

from duel.core import SIDES
from duel.physics import DT
from duel.rules import Rules

RENDER_MODES = ("rgb_array", "rerun")
_PAINT = {"red": np.array([230, 60, 50], np.uint8), "blue": np.array([50, 110, 230], np.uint8)}


def check_render_mode(render_mode: str | None) -> None:
    from duel.errors import DuelError

    if render_mode is not None and render_mode not in RENDER_MODES:
        raise DuelError(f"render_mode {render_mode!r}: choose None, {', '.join(map(repr, RENDER_MODES))}")


def track_frame(tracks: np.ndarray, size: int = 480) -> np.ndarray:
    """Both tracks ``tracks`` (T, 2, 3: steps, red/blue, x y z) from above as a (size, size, 3) uint8 frame."""
    frame = np.full((size, size, 3), 245, np.uint8)
    north, east = tracks[:, :, 0], tracks[:, :, 2]
    low_e, high_e, low_n, high_n = east.min(), east.max(), north.min(), north.max()
    span = max(high_e - low_e, high_n - low_n, 1000.0) * 1.1
    mid_e, mid_n = (low_e + high_e) / 2.0, (low_n + high_n) / 2.0
    margin = 0.05 * size

    def pixels(e, n):
        col = margin + (e - mid_e + span / 2.0) / span * (size - 2 * margin)
        row = margin + (mid_n + span / 2.0 - n) / span * (size - 2 * margin)  # north up
        return np.clip(row.astype(int), 0, size - 1), np.clip(col.astype(int), 0, size - 1)

    for i, side in enumerate(SIDES):
        e, n = east[:, i], north[:, i]
        if len(e) > 1:  # each segment filled with enough points to look continuous
            steps = max(2, int(math.ceil(size / max(len(e), 1))) + 1)
            t = np.linspace(0.0, 1.0, steps)[None, :]
            e = (e[:-1, None] * (1 - t) + e[1:, None] * t).ravel()
            n = (n[:-1, None] * (1 - t) + n[1:, None] * t).ravel()
        rows, cols = pixels(e, n)
        frame[rows, cols] = _PAINT[side]
        row, col = pixels(east[-1:, i], north[-1:, i])
        frame[max(row[0] - 4, 0):row[0] + 5, max(col[0] - 4, 0):col[0] + 5] = _PAINT[side]
    return frame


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
        import rerun as rr

        from duel.record import COLORS, blueprint, cone_strips

        self.rr = rr
        self.rec = None
        if path is None and not _viewer_listening():
            # Connecting anyway would stall every close for the SDK's 5 s retry, then print gRPC errors.
            warnings.warn(f"render_mode='rerun': no Rerun viewer at {VIEWER[0]}:{VIEWER[1]}, so nothing is shown; "
                          "start one (rerun, or duel replay --web) or give rerun_path= to write the game to a file",
                          stacklevel=2)
            return
        self.rec = rr.RecordingStream("duel", recording_id=str(uuid.uuid4()))
        if path is None:
            self.rec.connect_grpc(default_blueprint=blueprint())
        else:
            self.rec.save(path, default_blueprint=blueprint())
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        self.rec.log("description", rr.TextDocument(title), static=True)
        for side in SIDES:
            self.rec.log(f"world/{side}/cone", rr.LineStrips3D(cone_strips(rules), colors=[COLORS[side]], radii=[8.0]),
                         static=True)
        self.colors = COLORS

    def log(self, step: int, state: np.ndarray, distance: float, q: np.ndarray, timers: np.ndarray,
            outcome: str | None = None) -> None:
        """Step ``step``: both aircraft's ``state`` (2, 6), d, each side's q_m (2,) and capture timer (2,)."""
        from duel.record import attitude_quaternions

        rr, rec = self.rr, self.rec
        if rec is None:  # no viewer to show it to
            return
        rec.set_time("step", sequence=step)
        rec.set_time("sim_time", duration=step * DT)
        for i, side in enumerate(SIDES):
            rec.log(f"world/{side}", rr.Points3D([state[i, :3]], colors=[self.colors[side]], radii=[60.0],
                                                 labels=[side]))
            rec.log(f"world/{side}/cone", rr.Transform3D(
                translation=state[i, :3], quaternion=attitude_quaternions(state[i, 4], state[i, 5])))
        rec.log("metrics/distance", rr.Scalars([distance]))
        rec.log("metrics/q_m", rr.Scalars(np.degrees(q)))
        rec.log("metrics/capture_timer", rr.Scalars(timers.astype(np.float64)))
        if outcome is not None:
            rec.log("log/outcome", rr.TextLog(f"{outcome} at step {step}", level=rr.TextLogLevel.INFO))

    def close(self) -> None:
        if self.rec is not None:
            self.rec.disconnect()


__all__ = ["RENDER_MODES", "LiveRecording", "check_render_mode", "track_frame"]
