"""Standings of a tournament from its results lines: score, Bradley–Terry Elo with a bootstrap
interval, the outcome breakdown and the head-to-head matrix.

The games are held as integer arrays (:class:`Games`: agent, scenario, seed and outcome codes, red's points), made
once from the lines, and every count is taken from them with numpy.

The Elo is a Bradley–Terry fit over every game (a draw counts half a win to each side) plus a prior, by the
algorithm of ``choix.ilsr_pairwise_dense`` (its regularisation ``ALPHA`` too; :func:`bradley_terry_batch`), scaled
to Elo points (400 / ln 10 per unit of log-strength) and centred on the field's mean. The prior
(:data:`PRIOR_GAMES`) is a sixth of a game in each of the three results (red wins, draw, blue wins) of each colour
of every pairing that was played: one game a pairing, half a point each way. Its 95% interval is the 2.5–97.5%
percentile range of 1,000 refits under the Bayesian bootstrap of the games (Rubin 1981: each game weighed by an
Exp(1) draw), drawn per cell: the games of one (red, blue, red's result) cell weigh Gamma(count + prior) together,
the same draw as their Exp(1) weights summed, with the prior's. Without the prior every resample of a sweep is the
sweep, and the interval collapses onto the estimate. Each refit works on a k × k matrix, as many at once as
:data:`REFIT_ENTRIES` holds (:func:`bradley_terry_batch`, choix's iteration in numpy), so that memory stays bounded
however many agents there are (at most :data:`MAX_AGENTS`). Its coverage, simulated: docs/results.md, "Coverage".
"""

from __future__ import annotations

import math
import os
import re
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    WrapValidator,
    create_model,
    model_validator,
)

from duel import bounds
from duel.arena.fingerprint import short
from duel.arena.paired import elo_text, five, summary
from duel.errors import DuelError
from duel.io.files import write_json
from duel.io.read import (
    RESULTS_FILE,
    RESULTS_LINE,
    STANDINGS,
    TOURNAMENT,
    FileFault,
    open_stream,
    parse_json,
    printable,
    read_model,
)
from duel.sim.rules import OUTCOME_LABELS

WIN, DRAW, LOSS = 1.0, 0.5, 0.0
"""A game's points for a side: a win, a draw (nobody won: a timeout, a mutual capture, a collision), a loss."""


def points(winner: str | None, side: str) -> float:
    """What one game earns ``side``, from a results line's ``winner`` (a side, or None for a draw)."""
    return WIN if winner == side else DRAW if winner is None else LOSS


RESULTS = "results.jsonl"
CONFIG = "tournament.json"
"""A results folder: the games one JSON line each, and the tournament that played them."""
ALPHA = 0.01
ELO_PER_NAT = 400.0 / math.log(10.0)
BOOTSTRAP = 1000
PRIOR_GAMES = 1.0 / 6.0
"""Pseudo-games the bootstrap adds to each (red, blue, red's result) cell of a pairing that was played."""
MAX_AGENTS = 128
"""The most agents one table rates: each of its 1,001 Elo fits solves k × k systems, and 128 take a minute."""
REFIT_ENTRIES = 1 << 20
"""Win-matrix entries (resamples × k × k) the bootstrap refits at once: its memory, whatever the field."""
OUTCOME_COLUMNS = {
    "captures": ("red_capture", "blue_capture"),
    "mutual": ("mutual_capture",),
    "collisions": ("collision",),
    "ground": ("red_ground", "blue_ground", "double_ground"),
    "timeouts": ("timeout",),
    "forfeits": ("forfeit",),
}
"""Outcome breakdown columns: how each agent's games ended, whoever won them."""
PENTANOMIAL = ("LL", "LD", "DD", "WL", "WD", "WW")
_PAIR_CODE = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5]])
"""The pentanomial key of a pair from one side's half-points in its two games (0 a loss, 1 a draw, 2 a win)."""


@dataclass
class Standing:
    agent: str
    games: int
    wins: int
    draws: int
    losses: int
    score: float
    """(wins + draws / 2) / games."""
    elo: float
    elo_ci95: tuple[float, float]
    outcomes: dict[str, int]
    """Its games by :data:`OUTCOME_COLUMNS`; ``forfeits_lost`` counts the forfeits it caused."""
    against: dict[str, dict] = None
    """Per opponent, the paired statistics (:func:`paired_against`)."""

    def as_dict(self) -> dict:
        return {**asdict(self), "elo_ci95": list(self.elo_ci95)}


class _Codes:
    """Small integers for the distinct values of a column, in the order they are first met."""

    def __init__(self):
        self.values: list = []
        self.code: dict = {}

    def __call__(self, column, convert=lambda v: v) -> np.ndarray:
        """The codes of ``column``; ``convert`` turns a new raw value into the value it stands for."""
        for raw in set(column) - self.code.keys():
            value = convert(raw)
            if value not in self.code:
                self.code[value] = len(self.values)
                self.values.append(value)
            self.code[raw] = self.code[value]
        return np.fromiter(map(self.code.__getitem__, column), dtype=np.int64, count=len(column))


@dataclass
class Games:
    """Every game of a tournament as arrays, one entry a game, and the values their codes stand for."""

    agents: list[str]
    scenarios: list
    """A scenario code's name (None for lines without one)."""
    outcomes: list[str]
    seeds: int
    """How many distinct seeds there are (codes 0 to seeds − 1)."""
    red: np.ndarray
    blue: np.ndarray
    points: np.ndarray
    """Red's points in halves: 2 a win, 1 a draw, 0 a loss."""
    outcome: np.ndarray
    scenario: np.ndarray
    seed: np.ndarray

    def __len__(self) -> int:
        return len(self.red)

    @classmethod
    def from_results(cls, results: list[dict]) -> Games:
        codes = (_Codes(), _Codes(), _Codes(), _Codes())
        return cls._of(*codes, *_coded(results, *codes))

    @classmethod
    def _of(cls, agents, scenarios, outcomes, seeds, red, blue, points, outcome, scenario, seed) -> Games:
        values = (agents.values, scenarios.values, outcomes.values, len(seeds.values))
        return cls(*values, red, blue, np.asarray(points, dtype=np.int8), outcome, scenario, seed)

    def in_order(self, agents: list[str]) -> Games:
        """The same games with agent codes the positions in ``agents`` (which lists every agent that played)."""
        position = {a: i for i, a in enumerate(agents)}
        recode = np.array([position[a] for a in self.agents], dtype=np.int64)
        red, blue = (recode[self.red], recode[self.blue]) if len(self) else (self.red, self.blue)
        return replace(self, agents=list(agents), red=red, blue=blue)


_HALF = {"red": 2, "blue": 0, None: 1}
"""Red's points in halves by a results line's ``winner``."""


def _coded(results: list[dict], agents: _Codes, scenarios: _Codes, outcomes: _Codes, seeds: _Codes) -> list:
    """The columns of :meth:`Games._of` of results lines, coded by ``agents``, ``scenarios``, ... ."""
    return [
        agents([r["red"] for r in results]),
        agents([r["blue"] for r in results]),
        np.array([_HALF[r["winner"]] for r in results], dtype=np.int8),
        outcomes([r.get("outcome") for r in results]),
        scenarios([r.get("scenario") for r in results]),
        seeds([r.get("seed") for r in results]),
    ]


def _games(results) -> Games:
    return results if isinstance(results, Games) else Games.from_results(results)


def field(results, agents: list[str] | None = None) -> list[str]:
    """Every agent that played, those of ``agents`` (the tournament's order) first."""
    games = _games(results)
    playing = np.union1d(games.red, games.blue)
    return list(dict.fromkeys([*(agents or []), *(games.agents[i] for i in playing)]))


# A results line as duel writes it: json.dumps of red, blue, scenario, seed, outcome, winner, steps, then any
# other members. Its strings without escapes, its integers plain; any other line is read by json.loads. The
# groups: the names (few distinct texts), the seed, the ending (few), the rest of the line (few).
_STRING = rb'"[^"\\\x00-\x1f]*"'
_LINE = re.compile(
    rb'^(\{"red": '
    + _STRING
    + rb', "blue": '
    + _STRING
    + rb', "scenario": '
    + _STRING
    + rb'), "seed": (-?(?:0|[1-9][0-9]{0,17})), ("outcome": '
    + _STRING
    + rb', "winner": (?:"red"|"blue"|null)), "steps": (?:-?(?:0|[1-9][0-9]{0,17})|null)'
    + rb"((?:, [^\n]*)?)\}$",
    re.MULTILINE,
)
_NAMES = re.compile(rb'\{"red": "(.*)", "blue": "(.*)", "scenario": "(.*)"')
_ENDING = re.compile(rb'"outcome": "(.*)", "winner": (?:"(red|blue)"|null)')
_CHUNK = 1 << 23
_KNOWN = {"red", "blue", "scenario", "seed", "outcome", "winner", "steps"}


def read_results(out: Path, report: bool = True) -> list[dict]:
    """Every valid results line of ``out`` that its tournament's fingerprints own, each game once (its first
    line); ``report``: say on stderr what was skipped."""
    path = results_path(out)
    first: dict[tuple, dict] = {}
    for record in parse_results_file(path, report, recorded_marks(out))[0]:
        first.setdefault(game_key(record), record)
    return list(first.values())


def results_path(out: Path | str) -> Path:
    """``out/results.jsonl``, if there is something at that name; what it is, the reader checks."""
    path = Path(out) / RESULTS
    if not os.path.lexists(path):
        raise DuelError(f"{path}: no such results file (run duel tournament --out {out} first)")
    return path


def game_key(record: dict) -> tuple:
    """What names a game in a results file: (red, blue, scenario, seed)."""
    return (record["red"], record["blue"], record["scenario"], record["seed"])


_OUTCOMES = {*OUTCOME_LABELS, "forfeit"}


def is_result(record) -> bool:
    return (
        isinstance(record, dict)
        and all(isinstance(record.get(k), str) for k in ("red", "blue", "scenario", "outcome"))
        and type(record.get("seed")) is int
        and record["outcome"] in _OUTCOMES
        and record.get("winner") in ("red", "blue", None)
        and (record.get("outcome") != "forfeit" or record.get("winner") is not None)  # a forfeit is a loss
        and (record.get("steps") is None or type(record.get("steps")) is int)
        and _played_by_ok(record.get("fingerprints"))
    )


def _played_by_ok(played_by) -> bool:
    """A line's own fingerprints (what its worker loaded): absent, or texts by side and scenario."""
    return played_by is None or (isinstance(played_by, dict) and all(isinstance(v, str) for v in played_by.values()))


def parse_result(line: bytes) -> dict | None:
    """One results line as its record, or None if it is not a result (longer than any result, damaged, nested
    too deeply, not UTF-8, not JSON, JSON of another shape)."""
    if len(line) > RESULTS_LINE.max_bytes:
        return None
    try:
        record = parse_json(line, "a results line", RESULTS_LINE)
    except FileFault:
        return None
    # No tournament plays an agent against itself (duel run may): such a line in a results file was edited.
    return record if is_result(record) and record["red"] != record["blue"] else None


def marks_of(fingerprints: dict) -> dict[str, dict[str, str]]:
    """The sixteen-digit mark of each agent and scenario of a tournament's fingerprints, as a results line
    keeps them (:func:`duel.arena.fingerprint.short`)."""
    return {
        "agents": {agent: short(fp) for agent, fp in fingerprints["agents"].items()},
        "scenarios": {scenario: short(fp) for scenario, fp in fingerprints["scenarios"].items()},
    }


def recorded_marks(out: Path | str) -> dict | None:
    """The marks of the fingerprints ``out/tournament.json`` keeps; None where it keeps none."""
    if not os.path.lexists(Path(out) / CONFIG):  # a FIFO or a link there is read_config's one line, not None
        return None
    fingerprints = read_config(out).get("fingerprints")
    return marks_of(fingerprints) if fingerprints else None


def _stale(names: tuple[str, str, str], played_by: dict | None, marks: dict | None) -> bool:
    """Whether a line's own fingerprints say that another version of its agents or scenario played it
    than the tournament's ``marks`` (red, blue and scenario by ``names``); a line without them is trusted."""
    if marks is None or played_by is None:
        return False
    expected = (marks["agents"].get(names[0]), marks["agents"].get(names[1]), marks["scenarios"].get(names[2]))
    return any(e is not None and played_by.get(k) != e for k, e in zip(("red", "blue", "scenario"), expected))


def _whole_lines(path: Path, skipped: list[int]) -> Iterator[tuple[bytes, int, int]]:
    """A results file's whole lines a few megabytes at a time: (lines, the number of the line before them, the
    bytes to keep: up to their end). A line longer than any result is dropped unread as it is read, its number
    put in ``skipped``; a torn last line (a kill mid-write) is left out, so that appending goes on cleanly."""
    number, total, rest, dropping = 0, 0, b"", False
    with open_stream(path, RESULTS_FILE) as file:
        while block := file.read(_CHUNK):
            total += len(block)
            if dropping:
                cut = block.find(b"\n")
                if cut < 0:
                    continue
                number += 1
                skipped.append(number)
                block, dropping = block[cut + 1 :], False
            data = rest + block
            end = data.rfind(b"\n") + 1
            whole, rest = data[:end], data[end:]
            yield whole, number, total - len(rest)
            number += whole.count(b"\n")
            if len(rest) > RESULTS_LINE.max_bytes:
                rest, dropping = b"", True


def _parse_lines(whole: bytes, number: int, marks: dict | None, records: list[dict], skipped: list[int]) -> int:
    """Add to ``records`` the results among the lines of ``whole`` (the first one after line ``number``) that
    are not stale by ``marks``, and to ``skipped`` the numbers of those that are not results; returns how many
    were stale."""
    stale = 0
    for offset, line in enumerate(whole.split(b"\n")[:-1], number + 1):
        record = parse_result(line + b"\n")
        if record is None:
            if line.strip() or len(line) >= RESULTS_LINE.max_bytes:
                skipped.append(offset)
        elif _stale(game_key(record)[:3], record.get("fingerprints"), marks):
            stale += 1
        else:
            records.append(record)
    return stale


def parse_results_file(path: Path, report: bool = True, marks: dict | None = None) -> tuple[list[dict], int]:
    """The valid records of a results file, and the bytes to keep (all but a torn last line).

    A line that is not a result (longer than any result, damaged, not UTF-8, not JSON, JSON of another shape)
    is skipped, and a line whose own fingerprints differ from ``marks`` (:func:`marks_of`) is not counted; each
    is reported in one line on stderr; the lines after them still count.
    """
    records, skipped, stale, kept = [], [], 0, 0
    for whole, number, kept in _whole_lines(path, skipped):
        stale += _parse_lines(whole, number, marks, records, skipped)
    if report:
        _report(path, skipped, stale)
    return records, kept


def _report(path: Path, skipped: list[int], stale: int) -> None:
    if skipped:
        shown = ", ".join(map(str, skipped[:5])) + (", ..." if len(skipped) > 5 else "")
        print(f"duel: {path}: skipped {len(skipped)} line(s) that are not results (line {shown})", file=sys.stderr)
    if stale:
        print(
            f"duel: {path}: {stale} line(s) not counted: played by another version of their agents or scenario "
            f"than {CONFIG} records",
            file=sys.stderr,
        )


def save_standings(out: Path | str, agents: list[str] | None, results) -> list[Standing]:
    """The standings of ``results`` (every agent that played, in ``agents``' order first), written to
    ``out/standings.json`` through a temporary file; returns them, best first."""

    table = standings(results, field(results, agents))
    write_json(Path(out) / "standings.json", [s.as_dict() for s in table])
    return table


MAX_NAME = 4096
"""The longest name (an agent's spec, a scenario, a path) a description may hold."""
Name = Annotated[str, Field(max_length=MAX_NAME)]
Count = Annotated[int, Field(ge=0)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


class _Record(BaseModel):
    """A description duel wrote: every field typed (strictly: no number read from text) and none unknown."""

    model_config = ConfigDict(extra="forbid", strict=True)


class _Fingerprints(_Record):
    agents: dict[Name, dict[Name, Name]]
    scenarios: dict[Name, Name]


def _damaged_reads_as_changed(value, handler):
    # A fingerprint record that is not one stands for nothing known: every agent and scenario then reads as
    # changed, and the run is refused naming them, as a real change is.
    try:
        return handler(value)
    except ValidationError:
        return _Fingerprints(agents={}, scenarios={})


class _SprtRecord(_Record):
    elo0: float = Field(allow_inf_nan=False)
    elo1: float = Field(allow_inf_nan=False)
    alpha: float = Field(gt=0.0, lt=1.0)
    beta: float = Field(gt=0.0, lt=1.0)
    model: Literal["normalized", "logistic"]


class TournamentRecord(_Record):
    """``tournament.json``: :class:`duel.arena.tournament.Tournament` and the fingerprints of what it loads."""

    agents: list[Name] = Field(min_length=2, max_length=MAX_AGENTS)
    scenarios: list[Name] = Field(min_length=1, max_length=bounds.MAX_GAMES)
    games: int = Field(ge=1, le=bounds.MAX_GAMES)
    seed: int = Field(ge=0)
    time_limit_s: float = Field(gt=0.0, le=bounds.MAX_TIME_LIMIT_S)
    gauntlet: Name | None = None
    sprt: _SprtRecord | None = None
    specs: dict[Name, Name] | None = None
    fingerprints: Annotated[_Fingerprints | None, WrapValidator(_damaged_reads_as_changed)] = None


def _counts(name: str, columns) -> type[_Record]:
    """A record of a count per column."""
    return create_model(name, __base__=_Record, **{column: (Count, ...) for column in columns})


_Pentanomial = _counts("_Pentanomial", PENTANOMIAL)


class _Paired(_Record):
    pentanomial: _Pentanomial
    pairs: Count
    score: Finite | None
    elo: Finite | None
    elo_ci95: Annotated[list[Finite | None], Field(min_length=2, max_length=2)] | None
    nelo: Finite | None
    los: Finite | None
    sweep: Literal["won", "lost"] | None
    elo_unit: Literal["logistic"]

    @model_validator(mode="after")
    def _estimated_where_paired(self):
        # The tables print these for every pairing that has pairs (:func:`summary` gives them all then).
        if self.pairs and None in (self.score, self.elo_ci95, self.nelo, self.los):
            raise ValueError("pairs without their score, Elo interval, normalized Elo and LOS")
        return self


class _Against(_Paired):
    per_scenario: dict[Name, _Paired]


_Outcomes = _counts("_Outcomes", (*OUTCOME_COLUMNS, "forfeits_lost"))


class _StandingRecord(_Record):
    agent: Name
    games: Count
    wins: Count
    draws: Count
    losses: Count
    score: float
    """NaN for an agent listed without games."""
    elo: Finite
    elo_ci95: Annotated[list[Finite], Field(min_length=2, max_length=2)]
    outcomes: _Outcomes
    against: dict[Name, _Against] | None = None


def _each_agent_once(rows: list[_StandingRecord]) -> list[_StandingRecord]:
    named = [row.agent for row in rows]
    if len(set(named)) != len(named):
        raise ValueError("two rows name the same agent")
    return rows


_STANDINGS = TypeAdapter(
    Annotated[list[_StandingRecord], Field(max_length=MAX_AGENTS), AfterValidator(_each_agent_once)]
)
"""``standings.json``: a :class:`Standing` a row."""


def read_standings(out: Path | str) -> list[Standing]:
    """The standings :func:`save_standings` wrote to ``out/standings.json``, or one line saying what is wrong."""
    rows = read_model(Path(out) / "standings.json", _STANDINGS, STANDINGS, constants=True)  # NaN: no games
    return [Standing(**{**row.model_dump(), "elo_ci95": tuple(row.elo_ci95)}) for row in rows]


def read_config(out: Path) -> dict:
    """A results folder's ``tournament.json`` (the fields it holds), or one line saying why it cannot be read."""
    path = Path(out) / CONFIG
    if not os.path.lexists(path):
        raise DuelError(f"{path}: no such file (run duel tournament --out {out} first)")
    return read_model(path, TournamentRecord, TOURNAMENT).model_dump(exclude_unset=True)


def read_games(out: Path | str, report: bool = True) -> Games:
    """The games of ``out/results.jsonl`` as :class:`Games`: those of :func:`read_results` (the same lines kept,
    skipped and said on stderr), without a dict per line.

    Lines as duel writes them are read by one regular expression a few megabytes at a time, each distinct
    text of their names, ending and rest of the line checked once (the rest as JSON that names none of the
    fields read; the ending by ``is_result``; the fingerprints in the rest against the tournament's, per
    distinct names); a block holding any other line is read line by line, as ``read_results`` does.
    """
    path = results_path(out)
    reader = _GamesReader(recorded_marks(out))
    for whole, number, _ in _whole_lines(path, reader.skipped):
        if whole:
            reader.add(whole, number)
    if report:
        _report(path, reader.skipped, reader.stale)
    return reader.games(path)


class _GamesReader:
    """What :func:`read_games` has read so far: the codes and columns of the games kept, the lines skipped and
    stale, and what each distinct text of a line's names, ending and rest stands for."""

    def __init__(self, owned: dict | None):
        self.owned = owned
        self.codes = (_Codes(), _Codes(), _Codes(), _Codes())  # agents, scenarios, outcomes, seeds
        self.columns: list[list[np.ndarray]] = [[] for _ in range(6)]  # as Games._of takes them
        self.skipped: list[int] = []
        self.stale = 0
        self.named: dict[bytes, tuple[str, str, str]] = {}
        self.names: dict[bytes, tuple[int, int, int]] = {}
        self.endings: dict[bytes, tuple[int, int] | None] = {}
        self.tails: dict[bytes, tuple[bool, dict | None]] = {}

    def add(self, whole: bytes, number: int) -> None:
        """Read the lines of ``whole`` (whole lines, the first one after line ``number``)."""
        try:
            whole.decode("utf-8")
            found = _LINE.findall(whole) if _longest_line(whole) <= RESULTS_LINE.max_bytes else []
        except UnicodeDecodeError:
            found = []
        if len(found) != whole.count(b"\n") or not self.fast(found):
            self.slow(whole, number)

    def rest_of(self, tail: bytes) -> tuple[bool, dict | None]:
        """Whether the rest of a line is a result's (JSON naming none of the fields read), and its fingerprints."""
        if tail not in self.tails:
            try:
                rest = parse_json(b'{"": 0' + tail + b"}", "a results line", RESULTS_LINE)
                played_by = rest.get("fingerprints")
                self.tails[tail] = (not _KNOWN.intersection(rest) and _played_by_ok(played_by), played_by)
            except FileFault:
                self.tails[tail] = (False, None)
        return self.tails[tail]

    def ending(self, text: bytes) -> tuple[int, int] | None:
        """(outcome code, red's half-points) of an ending, None where ``is_result`` refuses it."""
        if text not in self.endings:
            outcome, winner = (v.decode() if v else None for v in _ENDING.fullmatch(text).groups())
            probe = {"red": "a", "blue": "b", "scenario": "s", "seed": 0, "steps": None}
            result = is_result({**probe, "outcome": outcome, "winner": winner})
            self.endings[text] = (int(self.codes[2]([outcome])[0]), _HALF[winner]) if result else None
        return self.endings[text]

    def decoded(self, text: bytes) -> tuple[str, str, str]:
        if text not in self.named:
            self.named[text] = tuple(v.decode() for v in _NAMES.fullmatch(text).groups())
        return self.named[text]

    def fast(self, found: list[tuple]) -> bool:
        """Keep the lines the regular expression ``found``, unless one of them needs reading line by line."""
        segment, seed, end, tail = ([m[i] for m in found] for i in range(4))  # zip(*found) is ten times slower
        if not all(self.rest_of(t)[0] for t in set(tail)) or any(self.ending(e) is None for e in set(end)):
            return False
        if any(red == blue for red, blue, _ in map(self.decoded, set(segment))):
            return False  # a line parse_result refuses: the block is read line by line, which skips and counts it
        if self.owned is not None and any(
            _stale(self.decoded(s), played_by, self.owned)
            for s, t in set(zip(segment, tail))
            if (played_by := self.rest_of(t)[1]) is not None
        ):
            return False  # a line some other version played: the block is read line by line, which counts it
        agents, scenarios, _, seeds = self.codes
        for text in set(segment) - self.names.keys():
            red, blue, scenario = self.decoded(text)
            self.names[text] = (int(agents([red])[0]), int(agents([blue])[0]), int(scenarios([scenario])[0]))
        red, blue, scenario = _looked_up(segment, self.names, 3)
        outcome, points = _looked_up(end, self.endings, 2)
        self._keep(red, blue, points.astype(np.int8), outcome, scenario, seeds(seed, int))
        return True

    def slow(self, whole: bytes, number: int) -> None:
        """Keep the results among the lines of ``whole`` one by one, as :func:`parse_results_file` does."""
        records: list[dict] = []
        self.stale += _parse_lines(whole, number, self.owned, records, self.skipped)
        if records:
            self._keep(*_coded(records, *self.codes))

    def _keep(self, *columns: np.ndarray) -> None:
        for kept, column in zip(self.columns, columns):
            kept.append(column)

    def games(self, path: Path) -> Games:
        """The games kept, each once (its first line)."""
        red, blue, points, outcome, scenario, seed = (
            np.concatenate(c) if c else np.zeros(0, dtype=np.int64) for c in self.columns
        )
        rateable(len(np.union1d(red, blue)), f"{path}: its games name")
        first = np.sort(_unique(red, blue, scenario, seed)[0])  # each game's first line
        return Games._of(*self.codes, *(c[first] for c in (red, blue, points, outcome, scenario, seed)))


def _looked_up(texts: list[bytes], values: dict[bytes, tuple], width: int) -> list[np.ndarray]:
    """The columns of what each of ``texts`` stands for in ``values``, each distinct text looked up once."""
    pick = _Codes()
    code = pick(texts)
    table = np.array([values[v] for v in pick.values], dtype=np.int64).reshape(-1, width)
    return [table[code, i] for i in range(width)]


def _longest_line(whole: bytes) -> int:
    """The length of the longest line of ``whole`` (which ends with a newline), the newline counted."""
    if len(whole) <= RESULTS_LINE.max_bytes:
        return len(whole)
    ends = np.flatnonzero(np.frombuffer(whole, dtype=np.uint8) == ord("\n"))
    return int(np.diff(ends, prepend=-1).max())


def _combined(*codes: np.ndarray) -> np.ndarray | None:
    """One int64 per entry that orders and tells apart the tuples of codes; None where they do not fit."""
    key = np.zeros(len(codes[0]), dtype=np.int64)
    span = 1
    for column in codes:
        size = int(column.max()) + 1 if len(column) else 1
        if span * size >= 2**62:
            return None
        key = key * size + column
        span *= size
    return key


def _unique(*codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The index of the first entry of each distinct tuple of codes, the tuples in order, and how often each
    occurs."""
    key = _combined(*codes)
    if key is None:
        _, first, number = np.unique(np.stack(codes, axis=1), axis=0, return_index=True, return_counts=True)
    else:
        _, first, number = np.unique(key, return_index=True, return_counts=True)
    return first, number


def win_matrix(results, agents: list[str]) -> np.ndarray:
    """wins[i, j]: games agent i won against agent j, a draw counting half to each."""
    games = _games(results).in_order(agents)
    k = len(agents)
    cell = games.red * k + games.blue
    half = games.points / 2.0
    wins = np.bincount(cell, weights=half, minlength=k * k) + np.bincount(
        games.blue * k + games.red, weights=1.0 - half, minlength=k * k
    )
    return wins.reshape(k, k)


def bradley_terry_elo(wins: np.ndarray) -> np.ndarray:
    """Elo ratings (field mean 0) from a win matrix: choix's Bradley–Terry fit (:func:`bradley_terry_batch`)."""
    return bradley_terry_batch(np.asarray(wins, dtype=float)[None])[0]


def bradley_terry_batch(wins: np.ndarray, max_iter: int = 200, tol: float = 1e-8) -> np.ndarray:
    """Elo ratings (field mean 0) of each of a stack of win matrices (B × k × k), all at once: the iterative
    Luce spectral ranking of ``choix.ilsr_pairwise_dense`` (its regularisation ``ALPHA``, weights rescaled to
    mean 1, its convergence test), each step's stationary distributions by one batched linear solve. It gives
    choix's ratings to 10⁻⁶ Elo (tested) without importing it, which takes most of a second."""
    batch, k, _ = wins.shape
    params = np.zeros((batch, k))
    rhs = np.zeros((batch, k, 1))
    rhs[:, -1] = k
    diagonal = np.arange(k)
    beaten = np.swapaxes(wins, 1, 2)
    for _ in range(max_iter):
        weights = np.exp(params)
        weights *= k / weights.sum(axis=1, keepdims=True)
        rates = ALPHA + beaten / (weights[:, :, None] + weights[:, None, :])
        rates[:, diagonal, diagonal] = 0.0
        rates[:, diagonal, diagonal] = -rates.sum(axis=2)
        system = np.swapaxes(rates, 1, 2).copy()
        system[:, -1, :] = 1.0  # the stationary distribution, scaled to sum k
        following = np.log(np.linalg.solve(system, rhs)[..., 0])
        following -= following.mean(axis=1, keepdims=True)
        converged = np.abs(following - params).sum(axis=1) <= tol * k
        params = following
        if converged.all():
            break
    return ELO_PER_NAT * params


def _cells(games: Games) -> np.ndarray:
    """counts[red · k + blue, red's half-points]: the games of each colour of each pairing by red's result."""
    k = len(games.agents)
    return np.bincount((games.red * k + games.blue) * 3 + games.points, minlength=k * k * 3).reshape(k * k, 3)


def _weighed_wins(k: int, played: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Win matrices (… × k × k) from the weights (… × cells × 3) of the ``played`` (red · k + blue) cells."""
    red, blue = np.divmod(played, k)
    batch = weights.shape[:-2]
    wins = np.zeros((int(np.prod(batch)), k * k))
    flat = weights.reshape(len(wins), len(played), 3)
    np.add.at(wins.T, red * k + blue, (flat @ np.array([LOSS, DRAW, WIN])).T)  # red's share of each cell's games
    np.add.at(wins.T, blue * k + red, (flat @ np.array([WIN, DRAW, LOSS])).T)
    return wins.reshape(*batch, k, k)


def prior_elo(games: Games) -> np.ndarray:
    """The Bradley–Terry Elo of the games plus the prior :data:`PRIOR_GAMES` in each cell of a pairing played:
    the fit at the bootstrap's mean weights, so that the estimate lies inside its interval (a sweep's too)."""
    cells = _cells(games)
    played = np.flatnonzero(cells.sum(axis=1))
    return bradley_terry_elo(_weighed_wins(len(games.agents), played, cells[played] + PRIOR_GAMES))


def bootstrap_elo(games: Games, rng: np.random.Generator, resamples: int = BOOTSTRAP) -> np.ndarray:
    """Elo refits (resamples × k) under the Bayesian bootstrap of the games, drawn per (red, blue, red's
    result) cell with the prior :data:`PRIOR_GAMES` (module docstring), :data:`REFIT_ENTRIES` at a time: the
    same draws in the same order as all at once."""
    cells = _cells(games)
    played = np.flatnonzero(cells.sum(axis=1))
    k = len(games.agents)
    step = max(1, REFIT_ENTRIES // max(k * k, 3 * len(played)))
    return np.concatenate(
        [
            bradley_terry_batch(
                _weighed_wins(k, played, rng.gamma(cells[played] + PRIOR_GAMES, size=(n, len(played), 3)))
            )
            for n in np.diff(np.r_[0:resamples:step, resamples])
        ]
    )


def rateable(count: int, what: str) -> None:
    """Refuse, in one line beginning ``what``, a field of more agents than :data:`MAX_AGENTS`."""
    if count > MAX_AGENTS:
        raise DuelError(f"{what} {count:,} agents; standings rate at most {MAX_AGENTS} at once")


def standings(results, agents: list[str] | None = None, seed: int = 0) -> list[Standing]:
    """Every agent's standing, best Elo first; ``results``: the lines (dicts) or :class:`Games`."""
    games = _games(results)
    if agents is None:
        agents = sorted(games.agents[i] for i in np.union1d(games.red, games.blue))
    rateable(len(agents), "standings of")
    games = games.in_order(agents)
    k = len(agents)
    elo = prior_elo(games)
    low, high = np.percentile(bootstrap_elo(games, np.random.default_rng(seed)), [2.5, 97.5], axis=0)
    sides = np.concatenate([games.red, games.blue])
    mine = np.concatenate([games.points, 2 - games.points])  # each side's half-points
    played, won, drawn = (np.bincount(of, minlength=k).tolist() for of in (sides, sides[mine == 2], sides[mine == 1]))
    ends, kinds = np.concatenate([games.outcome, games.outcome]), len(games.outcomes)
    ended = np.bincount(sides * kinds + ends, minlength=k * kinds).reshape(k, kinds)
    column = {label: i for i, label in enumerate(games.outcomes)}
    forfeits_lost = np.bincount(sides[(mine == 0) & (ends == column.get("forfeit", -1))], minlength=k)
    against = _paired(games)
    table = []
    for i, agent in enumerate(agents):
        outcomes = {
            name: int(sum(ended[i, column[o]] for o in labels if o in column))
            for name, labels in OUTCOME_COLUMNS.items()
        }
        outcomes["forfeits_lost"] = int(forfeits_lost[i])
        n, w, d = played[i], won[i], drawn[i]
        score = (w + d / 2) / n if n else math.nan
        interval = (float(low[i]), float(high[i]))
        table.append(Standing(agent, n, w, d, n - w - d, score, float(elo[i]), interval, outcomes, against[i]))
    return sorted(table, key=lambda s: -s.elo)


def pentanomials(games: Games) -> dict[tuple[int, int, int], list[int]]:
    """counts[(i, j, s)]: agent i's colour-swapped pairs against agent j on scenario code s, by
    :data:`PENTANOMIAL` key, from i's side (a pair: the two games of a start, one with each colour); only
    the (i, j, s) with pairs, so that their size is the games', not k × k × scenarios."""
    keep = games.red != games.blue
    red, blue, points = games.red[keep], games.blue[keep], games.points[keep].astype(np.int64)
    scenario, seed = games.scenario[keep], games.seed[keep]
    low, high = np.minimum(red, blue), np.maximum(red, blue)
    key = _combined(low, high, scenario, seed)
    order = np.lexsort((seed, scenario, high, low)) if key is None else np.argsort(key, kind="stable")
    low, high, red, scenario, seed = low[order], high[order], red[order], scenario[order], seed[order]
    mine = np.where(red == low, points[order], 2 - points[order])  # the lower code's half-points
    starts = np.flatnonzero(
        np.r_[True, (np.diff(low) != 0) | (np.diff(high) != 0) | (np.diff(scenario) != 0) | (np.diff(seed) != 0)]
    )
    sizes = np.diff(np.r_[starts, len(low)])
    pairs = starts[sizes == 2]
    pairs = pairs[red[pairs] != red[pairs + 1]]  # both colours, not the same side twice
    a, b, s = low[pairs], high[pairs], scenario[pairs]
    rows, number = _distinct(
        np.r_[a, b],
        np.r_[b, a],
        np.r_[s, s],
        np.r_[_PAIR_CODE[mine[pairs], mine[pairs + 1]], _PAIR_CODE[2 - mine[pairs], 2 - mine[pairs + 1]]],
    )
    counts: dict[tuple[int, int, int], list[int]] = {}
    for (i, j, code, pentanomial_key), n in zip(rows.tolist(), number.tolist()):
        counts.setdefault((i, j, code), [0] * len(PENTANOMIAL))[pentanomial_key] = n
    return counts


def _distinct(*codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct tuples of codes (rows, in order) and how often each occurs."""
    first, number = _unique(*codes)
    return np.stack([column[first] for column in codes], axis=1).reshape(-1, len(codes)), number


def _paired(games: Games) -> list[dict[str, dict]]:
    """Per agent (by code), per opponent it met: :func:`paired_against`'s entries."""

    counts = pentanomials(games)
    met, _ = _distinct(
        np.r_[games.red, games.blue], np.r_[games.blue, games.red], np.r_[games.scenario, games.scenario]
    )
    scenarios: dict[tuple[int, int], list[int]] = {}
    for i, j, code in met.tolist():
        if i != j:
            scenarios.setdefault((i, j), []).append(code)
    named = {code: name for code, name in enumerate(games.scenarios) if name is not None}
    none = [0] * len(PENTANOMIAL)
    out: list[dict[str, dict]] = [{} for _ in games.agents]
    for (i, j), codes in scenarios.items():
        per = {code: counts.get((i, j, code), none) for code in codes}
        total = [sum(column) for column in zip(*per.values())]
        out[i][games.agents[j]] = {
            **summary(dict(zip(PENTANOMIAL, total))),
            "per_scenario": {
                name: summary(dict(zip(PENTANOMIAL, per[code])))
                for name, code in sorted((named[code], code) for code in codes if code in named)
            },
        }
    return out


def paired_against(results, agent: str, others: list[str]) -> dict[str, dict]:
    """Per opponent that ``agent`` met: the pentanomial over colour-swapped pairs (``pentanomial``), the Elo
    difference with its 95% interval from the pair model, the likelihood of superiority, and the same per
    scenario (:mod:`duel.arena.paired`)."""
    games = _games(results)
    agents = field(games, [agent, *others])
    entries = _paired(games.in_order(agents))[0]
    return {other: entries[other] for other in others if other in entries}


def format_pairs(table: list[Standing], markdown: bool = False) -> str:
    """Each pair of agents once: the pentanomial (LL LD DD+WL WD WW), the pair model's Elo (logistic; a sweep
    as its one-sided bound) and LOS."""

    head = ["pair", "pairs", "LL", "LD", "DD+WL", "WD", "WW", "elo (logistic)", "elo 95%", "LOS"]
    rows, seen = [], set()
    for standing in table:
        for other, stats in (standing.against or {}).items():
            if (other, standing.agent) in seen or not stats["pairs"]:
                continue
            seen.add((standing.agent, other))
            low, high = stats["elo_ci95"]
            # A sweep's far end is the prior's, not the games': they bound the difference on one side only.
            low = None if stats["sweep"] == "lost" else low
            high = None if stats["sweep"] == "won" else high
            counts = [str(stats["pairs"]), *map(str, five(stats["pentanomial"]))]
            elo = [elo_text(stats, interval=False), _interval(low, high), f"{stats['los']:.1%}"]
            rows.append([printable(f"{standing.agent} vs {other}"), *counts, *elo])
    return _grid(head, rows, markdown)


def _interval(low: float | None, high: float | None) -> str:
    """``[low, high]`` in whole Elo, an end that is None unbounded."""
    return f"[{'-inf' if low is None else f'{low:+.0f}'}, {'+inf' if high is None else f'{high:+.0f}'}]"


def head_to_head(results, agents: list[str]) -> np.ndarray:
    """score[i, j]: agent i's score (wins + draws / 2) per game against agent j; NaN on the diagonal."""
    wins = win_matrix(results, agents)
    games = wins + wins.T
    with np.errstate(invalid="ignore", divide="ignore"):
        score = wins / games
    np.fill_diagonal(score, np.nan)
    return score


def format_table(table: list[Standing], results, markdown: bool = False) -> str:
    """The standings and the head-to-head matrix, as aligned text or as Markdown; the agents' names (from
    results files and plug-ins) with their control characters escaped."""
    agents = [s.agent for s in table]
    head = ["#", "agent", "games", "score", "elo (logistic)", "elo 95%", "W", "D", "L", *OUTCOME_COLUMNS]
    rows = [
        [str(rank), printable(s.agent), str(s.games), f"{s.score:.1%}", f"{s.elo:+.0f}", _interval(*s.elo_ci95)]
        + [str(n) for n in (s.wins, s.draws, s.losses, *(s.outcomes[c] for c in OUTCOME_COLUMNS))]
        for rank, s in enumerate(table, 1)
    ]
    # Over every agent that played, then the table's: a standings.json edited since may lack some of them.
    score = head_to_head(results, field(results, agents))[: len(agents), : len(agents)]
    h2h_head = ["score of row vs column", *map(printable, agents)]
    h2h = [[printable(a), *("-" if math.isnan(v) else f"{v:.0%}" for v in score[i])] for i, a in enumerate(agents)]
    return (
        _grid(head, rows, markdown)
        + "\n\n"
        + _grid(h2h_head, h2h, markdown)
        + "\n\ncolour-swapped pairs (row agent's results)\n"
        + format_pairs(table, markdown)
    )


def _grid(head: list[str], rows: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])
    widths = [max(len(cell) for cell in column) for column in zip(head, *rows)]
    left = {0, head.index("agent")} if "agent" in head else {0}  # names read from the left, numbers from the right
    return "\n".join(
        "  ".join(
            cell.ljust(w) if j in left else cell.rjust(w) for j, (cell, w) in enumerate(zip(row, widths))
        ).rstrip()
        for row in [head, *rows]
    )
