"""Red-vs-blue tournaments: a colour-swapped round robin over plug-ins, played in worker processes.

Every unordered pair of agents plays, on every scenario, the same ``games`` seeded starts, each twice with the
colours swapped (the scenarios are not symmetric, so this is what makes a pair fair). Game seeds derive from the
tournament's seed alone, so the results are the same whatever the number of workers or backend.

Each finished game is appended at once to ``DIR/results.jsonl`` (one JSON line: ``red``, ``blue``, ``scenario``,
``seed``, ``outcome``, ``winner``, ``steps``, ``error``). Running the same tournament into the same folder plays
only the games still missing; another tournament's folder is refused.

Faults are the game's, not the tournament's: a side whose ``act`` raises, returns a wrong shape or a non-finite
action, or takes longer than the decision time limit forfeits that game (``outcome: "forfeit"``, the other side
wins, the error kept). A worker that dies or hangs forfeits its game for the side that was deciding, and is
replaced.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import stat
import sys
import time
from collections.abc import Callable, Iterable
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from itertools import combinations
from pathlib import Path

from duel import bounds
from duel.arena.fingerprint import changes, scenario_fingerprint
from duel.arena.play import game_name
from duel.arena.pool import Game, loaded_fingerprint, play_local, play_ray
from duel.arena.standings import (
    CONFIG,
    RESULTS,
    game_key,
    marks_of,
    parse_results_file,
    rateable,
    read_config,
    read_results,
    save_standings,
)
from duel.errors import DuelError
from duel.io.files import write_json
from duel.io.read import printable
from duel.plugins import parse_spec, split_name
from duel.sim.seeds import game_seeds

LOCK = ".lock"


@dataclass(frozen=True)
class Tournament:
    agents: tuple[str, ...]
    scenarios: tuple[str, ...]
    games: int
    """Seeded starts per pair and scenario; each is played twice, colours swapped."""
    seed: int = 0
    time_limit_s: float = 1.0
    gauntlet: str | None = None
    """If set, one of ``agents``: it plays each of the others, and they do not play each other."""
    sprt: dict | None = None
    """A match's sequential test (:class:`duel.arena.paired.SPRT` as a dict): a rerun with another one would
    re-decide the same games."""
    specs: dict | None = None
    """The plug-in spec of each agent given a short name (``ppo=sb3[path=...]`` in ``agents``); ``agents``
    then holds the names, which the schedule, the results and the tables use."""

    def __post_init__(self):
        # One spelling per agent: the schedule, the results lines and the recordings all key on it.
        specs = dict(self.specs or {})
        names = []
        for entry in self.agents:
            name, spec = split_name(entry)
            spec = str(parse_spec(spec))
            if name is not None:
                if specs.get(name, spec) != spec:
                    raise DuelError(f"--agents: the short name {name} is given to {specs[name]} and to {spec}")
                specs[name] = spec
            names.append(name or spec)
        object.__setattr__(self, "agents", tuple(names))
        object.__setattr__(self, "specs", {name: specs[name] for name in names if name in specs} or None)
        if self.gauntlet is not None:
            name, spec = split_name(self.gauntlet, "--gauntlet")
            object.__setattr__(self, "gauntlet", name or str(parse_spec(spec)))
            if self.gauntlet not in self.agents:
                raise DuelError(f"--gauntlet {self.gauntlet}: not among the agents")
        object.__setattr__(self, "scenarios", tuple(str(scenario) for scenario in self.scenarios))
        if len(self.agents) < 2:
            raise DuelError("--agents: a tournament needs at least two agents")
        rateable(len(self.agents), "--agents:")
        if len(set(self.agents)) != len(self.agents):
            raise DuelError(f"--agents: {', '.join(a for a in self.agents if self.agents.count(a) > 1)} listed twice")
        if not self.scenarios:
            raise DuelError("--scenarios: name at least one scenario")
        bounds.games(self.games, "--games")
        bounds.time_limit(self.time_limit_s)
        pairs = len(self.agents) - 1 if self.gauntlet else len(self.agents) * (len(self.agents) - 1) // 2
        bounds.scheduled(2 * pairs * len(self.scenarios) * self.games, f"--games {self.games}")

    def schedule(self) -> list[Game]:
        seeds = game_seeds(self.seed, self.games)
        pairs = [(a, b) for a, b in combinations(self.agents, 2) if self.gauntlet in (None, a, b)]
        return [
            Game(red, blue, scenario, seed, self.spec(red), self.spec(blue))
            for scenario in self.scenarios
            for a, b in pairs
            for seed in seeds
            for red, blue in ((a, b), (b, a))
        ]

    def check(self) -> dict:
        """Every agent loads and every scenario exists, before any game starts; returns their fingerprints
        (:mod:`duel.arena.fingerprint`): ``{"agents": {agent: ...}, "scenarios": {scenario: ...}}``."""
        scenarios = {scenario: scenario_fingerprint(scenario) for scenario in self.scenarios}
        agents = {agent: loaded_fingerprint(str(parse_spec(self.spec(agent)))) for agent in self.agents}
        return {"agents": agents, "scenarios": scenarios}

    def spec(self, agent: str) -> str:
        """The plug-in spec an agent of the schedule is loaded from (its short name's, or itself)."""
        return (self.specs or {}).get(agent, agent)

    def identity(self) -> dict:
        """What a results folder must match to be resumed (the number of games may grow); a tournament
        without short names has the identity it had before they existed."""
        return {
            key: value
            for key, value in asdict(self).items()
            if key != "games" and not (key == "specs" and value is None)
        }


_SHOWN = {"time_limit_s": "time limit (s)", "sprt": "SPRT", "specs": "short names"}
"""How a refusal names a key of ``tournament.json`` that is not its own name."""


def _as_recorded(value):
    """``value`` as ``tournament.json`` holds it once read back: its tuples lists."""
    if isinstance(value, dict):
        return {key: _as_recorded(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_as_recorded(item) for item in value]
    return value


def _differences(recorded: dict, tournament: Tournament, fingerprints: dict | None) -> list[str]:
    """What this run would change in the folder's tournament (:func:`read_config`'s), one phrase each, its
    control characters escaped; empty if nothing."""
    said = []
    for key, value in _as_recorded(tournament.identity()).items():
        if key in NEWER_KEYS and key not in recorded:
            continue  # a folder from before it was kept: resumed on trust (open_results warns)
        if recorded.get(key) != value:
            said.append(f"{_SHOWN.get(key, key)} {_brief(recorded.get(key))} there, {_brief(value)} now")
    if said or fingerprints is None or "fingerprints" not in recorded:
        return list(map(printable, said))
    before = recorded["fingerprints"]
    for scenario, now in fingerprints["scenarios"].items():
        if before["scenarios"].get(scenario) != now:
            said.append(f"scenario {scenario} changed")
    for agent, now in fingerprints["agents"].items():
        found = changes(before["agents"].get(agent, {}), now)
        if found:
            shown = "; ".join(found[:3]) + (f"; and {len(found) - 3} more" if len(found) > 3 else "")
            said.append(f"{agent} changed ({shown})")
    return list(map(printable, said))


NEWER_KEYS = ("sprt", "fingerprints", "specs")
"""Keys of ``tournament.json`` that older folders lack: such a folder resumes on trust, with one warning line."""


def _brief(value) -> str:
    if isinstance(value, list):
        return ",".join(map(str, value))
    if isinstance(value, dict):
        return ",".join(f"{k}={v}" for k, v in value.items())
    return str(value)


def open_results(
    out: Path, tournament: Tournament, fingerprints: dict | None = None, restart: bool = False
) -> set[tuple]:
    """Prepare ``out`` for ``tournament``; returns the keys of the games already played.

    A folder whose tournament differs (its agents, scenarios, seed, time limit, test, or what an agent or
    scenario loads, by ``fingerprints``) is refused in one line naming what changed, unless ``restart``:
    then the old results move to ``out/replaced-<time>/`` and every game is played again. A line torn by a
    kill mid-write is cut off, so that appending goes on cleanly.
    """
    _make_folder(out)
    config, results = out / CONFIG, out / RESULTS
    if restart:
        _set_aside(out)  # a link is moved aside as the link, never followed
    elif _own_file(config):
        recorded = read_config(out)
        changed = _differences(recorded, tournament, fingerprints)
        if changed:
            raise DuelError(
                f"{out}: its games were played by another tournament ({'; '.join(changed)}); "
                "--restart plays them again into this folder (the old ones set aside), "
                "or use another --out"
            )
        missing = [key for key in NEWER_KEYS if key not in recorded and (key != "sprt" or tournament.sprt)]
        if fingerprints is not None and missing:
            print(
                f"duel: {out}: written before tournaments kept {' and '.join(missing)}; resuming on trust that "
                "nothing changed (--restart to play everything again)",
                file=sys.stderr,
            )
    elif _own_file(results):
        raise DuelError(f"{out}: has {RESULTS} but no {CONFIG}; not a tournament folder this command wrote")
    write_json(config, {**asdict(tournament), **({"fingerprints": fingerprints} if fingerprints else {})})
    if not _own_file(results):
        return set()
    records, whole = parse_results_file(results, marks=marks_of(fingerprints) if fingerprints else None)
    if whole != results.stat().st_size:
        fd = _open_own(results, os.O_WRONLY)
        try:
            os.ftruncate(fd, whole)
        finally:
            os.close(fd)
    return {game_key(r) for r in records}


def _make_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise DuelError(f"--out {out}: is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)


def _own_file(path: Path) -> bool:
    """Whether ``path`` is there, as a regular file; a link or anything else there is one line, since a resume
    writes to it (a link planted there would have its target truncated and appended to)."""
    try:
        found = os.lstat(path)
    except FileNotFoundError:
        return False
    _refuse_odd(path, found.st_mode)
    return True


def _refuse_odd(path: Path, mode: int) -> None:
    if stat.S_ISLNK(mode):
        raise DuelError(f"{path}: a symbolic link, not a file of this folder's; remove it, or use another --out")
    if not stat.S_ISREG(mode):
        raise DuelError(f"{path}: not a regular file; remove it, or use another --out")


def _open_own(path: Path, flags: int) -> int:
    """A descriptor on ``path`` opened with ``flags``, never through a link (``O_NOFOLLOW``) nor blocking on a
    FIFO (``O_NONBLOCK``), and only if what it opened is a regular file; else one line."""
    extra = os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        fd = os.open(path, flags | extra, 0o666)
    except OSError as err:
        if os.path.islink(path):
            _refuse_odd(path, stat.S_IFLNK)
        if err.errno == errno.ENXIO:  # a FIFO nobody reads, opened to write without blocking
            _refuse_odd(path, stat.S_IFIFO)
        raise DuelError(f"{path}: cannot open: {err.strerror}") from None
    try:
        _refuse_odd(path, os.fstat(fd).st_mode)
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


REPLACED = "replaced-"
_SET_ASIDE = (RESULTS, CONFIG, "standings.json", "highlight.rrd", "games")


def _set_aside(out: Path) -> None:
    """Move a folder's results, description, standings and recordings into ``out/replaced-<time>/``."""
    present = [name for name in _SET_ASIDE if os.path.lexists(out / name)]  # a dangling link too
    if not present:
        return
    stamp = time.strftime("%Y%m%d-%H%M%S")
    aside = out / f"{REPLACED}{stamp}"
    n = 1
    while aside.exists():
        n += 1
        aside = out / f"{REPLACED}{stamp}-{n}"
    aside.mkdir()
    for name in present:
        os.replace(out / name, aside / name)
    print(f"duel: {out}: the earlier games are set aside in {aside}", file=sys.stderr)


def run(
    tournament: Tournament,
    out: str | Path,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    record: bool = False,
    progress: Callable[[dict, int, int], None] | None = None,
    starting: Callable[[int, int], None] | None = None,
    restart: bool = False,
) -> list[dict]:
    """Play the games of ``tournament`` still missing from ``out``; returns every results line, and writes
    their standings to ``out/standings.json``.

    ``starting(already_played, total)`` is called once before the first game, ``progress(line, done,
    total)`` after each game is written. ``restart``: set the folder's earlier games aside and play them
    all (see :func:`open_results`).
    """
    out = Path(out)
    if backend not in ("local", "ray"):
        raise DuelError(f"--backend {backend!r}: known backends are local and ray")
    if backend == "local":
        bounds.workers(workers)
    fingerprints = tournament.check()
    with results_lock(out):
        results = _run(tournament, out, workers, backend, address, record, progress, starting, fingerprints, restart)
        if results:
            save_standings(out, list(tournament.agents), results)
        return results


@contextmanager
def results_lock(out: Path):
    """Hold ``out`` for one run: a second run into the same folder is refused, naming the first.

    The lock is the operating system's (``flock``), so a run that is killed lets go of it at once.
    """
    _make_folder(out)
    path = out / LOCK
    # Opened, not created anew, so that a lock a killed run left is reused; never through a link planted
    # there, whose target the truncation below would empty.
    fd = _open_own(path, os.O_RDWR | os.O_CREAT)
    with os.fdopen(fd, "r+", encoding="utf-8") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            holder = lock.read().strip() or "another process"
            raise DuelError(
                f"{out}: another run is playing into this folder ({holder}); wait for it to finish or use another --out"
            ) from None
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()}, started {time.strftime('%Y-%m-%d %H:%M:%S')}\n")
        lock.flush()
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def _run(tournament, out, workers, backend, address, record, progress, starting, fingerprints, restart) -> list[dict]:
    done = open_results(out, tournament, fingerprints, restart)
    marks = marks_of(fingerprints)
    schedule = tournament.schedule()
    missing = [game for game in schedule if game.key not in done]
    if starting is not None:
        starting(len(schedule) - len(missing), len(schedule))
    record_dir = out / "games" if record else None
    if record_dir is not None:
        record_dir.mkdir(exist_ok=True)
    lines: Iterable[dict] = (
        play_ray(missing, tournament.time_limit_s, address, record_dir)
        if backend == "ray"
        else play_local(missing, tournament.time_limit_s, workers, record_dir)
    )
    finished = len(schedule) - len(missing)
    pending = {game.key for game in missing}
    # O_NOFOLLOW: a link planted since open_results looked is refused, not appended through.
    fd = _open_own(out / RESULTS, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
    with os.fdopen(fd, "a", encoding="utf-8") as results:
        for line in lines:
            if game_key(line) not in pending:  # written here, once per scheduled game, whatever a backend sends
                continue
            if "fatal" in line:
                raise DuelError(f"{game_name(line)}: {line['fatal']}; the games played so far are kept")
            expected = {
                "red": marks["agents"][line["red"]],
                "blue": marks["agents"][line["blue"]],
                "scenario": marks["scenarios"][line["scenario"]],
            }
            played_by = line.setdefault("fingerprints", expected)  # a line the pool wrote for a lost worker: ours
            if played_by != expected:
                changed = [
                    line[k] if k != "scenario" else f"scenario {line[k]}"
                    for k in expected
                    if played_by.get(k) != expected[k]
                ]
                raise DuelError(
                    f"{', '.join(changed)} changed during the run ({game_name(line)} played what is there "
                    "now); that game is not counted and the folder's earlier games are of the old one: "
                    "run again with --restart"
                )
            results.write(json.dumps(line) + "\n")
            results.flush()
            os.fsync(results.fileno())
            pending.discard(game_key(line))
            finished += 1
            if progress is not None:
                progress(line, finished, len(schedule))
    keys = {game.key for game in schedule}
    kept = [r for r in read_results(out, report=False) if game_key(r) in keys]  # open_results reported
    unplayed = len(keys - {game_key(r) for r in kept})
    if unplayed:
        raise DuelError(
            f"{out}: {unplayed} of the {len(keys)} scheduled games have no result; the games played so far "
            "are kept: run again to play the rest"
        )
    return kept


def highlight(results: list[dict], elo: dict[str, float]) -> dict | None:
    """The game most worth watching: the longest capture by the lower-rated side (an upset),
    else the longest capture, else the longest game that did not end in a forfeit."""

    def capture(r):
        return r["outcome"] in ("red_capture", "blue_capture")

    def upset(r):
        loser = "blue" if r["winner"] == "red" else "red"
        return capture(r) and elo[r[r["winner"]]] < elo[r[loser]]

    for worth in (upset, capture, lambda r: r["outcome"] != "forfeit"):
        pool = [r for r in results if worth(r)]
        if pool:
            return max(pool, key=lambda r: r["steps"] or 0)  # a line may keep null steps (is_result admits it)
    return None


def record_game(line: dict, path: Path, spec: Callable[[str], str] = str, time_limit_s: float = 1.0) -> Path:
    """Play a results line's game again, recorded (the same seed gives the same game), refereed in a worker
    as it was played; ``spec``: what an agent named in the line is loaded from (:meth:`Tournament.spec`, for
    short names)."""
    game = Game(line["red"], line["blue"], line["scenario"], line["seed"], spec(line["red"]), spec(line["blue"]))
    (replayed,) = play_local([replace(game, recording=str(path))], time_limit_s, 1)
    if "recording" not in replayed:  # the same seed forfeits the same way, unless a plug-in changed meanwhile
        ended = f"ended {replayed.get('outcome')}" + (f" ({replayed['error']})" if replayed.get("error") else "")
        raise DuelError(f"{game_name(line)}: played again to record it, it {ended}; nothing recorded")
    return Path(replayed["recording"])


__all__ = ["Tournament", "highlight", "open_results", "record_game", "run"]
