"""Pictures of results: ``--plot OUT.png`` (or ``.svg``) on ``duel standings``, ``duel match`` and ``duel eval``.

- :func:`standings_plot`: each agent's Elo with its 95% interval, and the head-to-head score matrix (row agent's points
  against the column agent) as a heat map;
- :func:`match_plot`: the SPRT's log-likelihood ratio game by game between its two bounds, and the Elo estimate with its
  interval as the pairs come in;
- :func:`evaluation_plot`: how the games ended, as shares with Wilson 95% intervals, one group per scenario.

Each is drawn with matplotlib (no display needed) and written atomically.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from duel.arena.evaluate import wilson
from duel.errors import DuelError
from duel.io.files import replacing

FORMATS = (".png", ".svg")


def check_plot_path(path: str | Path, flag: str = "--plot") -> Path:
    """``path`` if a picture can be written there, else one line naming it: checked before any game."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise DuelError(f"{flag} {path}: name the picture .png or .svg")
    if path.is_dir():
        raise DuelError(f"{flag} {path}: is a folder; name a .png or .svg file")
    if path.parent.exists() and not path.parent.is_dir():
        raise DuelError(f"{flag} {path}: {path.parent} is a file, not a folder")
    if not path.parent.is_dir():
        raise DuelError(f"{flag} {path}: folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK):
        raise DuelError(f"{flag} {path}: folder {path.parent} cannot be written")
    return path


def _figure(width: float, height: float):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def _save(figure, path: Path, title: str = "") -> Path:
    if title:
        figure.suptitle(title)
    with replacing(path, "wb") as file:
        figure.savefig(file, format=path.suffix.lower().lstrip("."))
    return path


def standings_plot(table: list[dict], wins: np.ndarray, games: np.ndarray, path: str | Path, title: str = "") -> Path:
    """``table``: standings rows (``agent``, ``elo``, ``elo_ci95``), best first; ``wins[i, j]`` the points
    agent i took from agent j and ``games[i, j]`` their games, in the table's order."""
    path = check_plot_path(path)
    agents = [row["agent"] for row in table]
    k = len(agents)
    figure = _figure(11, max(3.5, 0.45 * k + 2))
    elo_axes, grid_axes = figure.subplots(1, 2, width_ratios=(1, 1.2))
    y = np.arange(k)[::-1]
    elo = np.array([row["elo"] for row in table])
    low, high = (np.array([row["elo_ci95"][i] for row in table]) for i in (0, 1))
    elo_axes.errorbar(elo, y, xerr=[elo - low, high - elo], fmt="o", color="#333", ecolor="#888", capsize=3)
    elo_axes.set_yticks(y, agents)
    elo_axes.axvline(0, color="#bbb", lw=1)
    elo_axes.set(xlabel="Elo (Bradley–Terry), 95% interval", title="rating")
    elo_axes.grid(axis="x", alpha=0.3)
    with np.errstate(invalid="ignore", divide="ignore"):
        score = np.where(games > 0, wins / games, np.nan)
    image = grid_axes.imshow(score, cmap="RdYlGn", vmin=0, vmax=1)
    grid_axes.set_xticks(range(k), agents, rotation=45, ha="right")
    grid_axes.set_yticks(range(k), agents)
    for i in range(k):
        for j in range(k):
            if games[i, j]:
                grid_axes.text(j, i, f"{score[i, j]:.0%}", ha="center", va="center", fontsize=8)
    grid_axes.set_title("head to head: row agent's score")
    figure.colorbar(image, ax=grid_axes, shrink=0.8, label="score (wins + draws/2)")
    return _save(figure, path, title)


def match_plot(history: list[dict], path: str | Path, title: str = "") -> Path:
    """``history``: the match after each game, ``{"games", "llr", "lower", "upper", "elo", "elo_ci95"}``."""
    path = check_plot_path(path)
    figure = _figure(10, 4.2)
    llr_axes, elo_axes = figure.subplots(1, 2)
    games = [h["games"] for h in history]
    llr_axes.plot(games, [h["llr"] for h in history], color="#333", lw=1.5, label="LLR")
    for bound, name, colour in ((history[-1]["upper"], "H1 (ahead)", "#2a7"), (history[-1]["lower"], "H0", "#c44")):
        llr_axes.axhline(bound, color=colour, ls="--", lw=1, label=f"{name} bound {bound:+.2f}")
    llr_axes.set(xlabel="games", ylabel="log-likelihood ratio", title="SPRT")
    llr_axes.legend(fontsize=8)
    llr_axes.grid(alpha=0.3)
    rated = [h for h in history if h["elo"] is not None]
    if rated:
        x = [h["games"] for h in rated]
        elo_axes.plot(x, [h["elo"] for h in rated], color="#333", lw=1.5, label="estimate")
        low, high = ([math.nan if h["elo_ci95"][i] is None else h["elo_ci95"][i] for h in rated] for i in (0, 1))
        elo_axes.fill_between(x, low, high, color="#999", alpha=0.3, label="95% interval")
        elo_axes.legend(fontsize=8)
    elo_axes.axhline(0, color="#bbb", lw=1)
    elo_axes.set(xlabel="games", ylabel="Elo difference (logistic)", title="Elo, first agent over second")
    elo_axes.grid(alpha=0.3)
    return _save(figure, path, title)


def evaluation_plot(evaluations: list[dict], path: str | Path, title: str = "") -> Path:
    """``evaluations``: one :meth:`duel.arena.evaluate.Evaluation.as_dict` per scenario; the share of each outcome that
    happened, with its Wilson interval."""
    path = check_plot_path(path)
    outcomes = [o for o in evaluations[0]["outcomes"] if any(e["outcomes"].get(o) for e in evaluations)]
    figure = _figure(max(6.0, 1.2 + 1.1 * len(outcomes) * len(evaluations) ** 0.5), 4.2)
    axes = figure.subplots()
    width = 0.8 / len(evaluations)
    for s, evaluation in enumerate(evaluations):
        total = evaluation["episodes"]
        shares = np.array([evaluation["outcomes"].get(o, 0) / total for o in outcomes])
        low, high = np.array([wilson(evaluation["outcomes"].get(o, 0), total) for o in outcomes]).T
        x = np.arange(len(outcomes)) + (s - (len(evaluations) - 1) / 2) * width
        label = f"{evaluation['scenario']} ({total} games)"
        axes.bar(x, shares, width, yerr=[shares - low, high - shares], capsize=3, label=label)
    axes.set_xticks(range(len(outcomes)), outcomes, rotation=20)
    axes.set(ylim=(0, 1), ylabel="share of games (95% Wilson interval)")
    axes.legend(fontsize=8)
    axes.grid(axis="y", alpha=0.3)
    axes.set_title(title or f"{evaluations[0]['red']} (red) vs {evaluations[0]['blue']} (blue)")
    return _save(figure, path)
