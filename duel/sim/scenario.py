"""Scenarios: TOML files that fix the starts and the rules (paper Tables 4–6, rules §10).

A scenario file looks like this (``duel/sim/scenarios/training.toml``)::

    name = "training"
    description = "Paper Table 4: the selector's training scene."
    max_steps = 2000            # optional, default 2000

    [red]
    position_km = [2.0, 3.5, -3.0]   # X north, Y up, Z east
    pitch_deg = 2.0
    yaw_deg = 50.0
    speed = 70.0                     # m/s

    [blue]
    position_km = [-3.5, 3.0, 2.0]
    pitch_deg = 1.0
    yaw_deg = -40.0
    speed = 75.0

    [randomize]                 # optional
    position_m = 1000.0         # uniform +-offset on every coordinate, every reset
    # speed = [60.0, 200.0]     # optional draws of whole quantities, [min, max]: range_km, bearing_deg,
                                # height_km, yaw_deg, pitch_deg, speed (see Randomize; the `open` scenario)

    [rules]                     # optional; any field of duel.sim.rules.Rules
    ground = true

A scenario is named by its file stem (looked up in ``duel/sim/scenarios/``) or by a path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from duel.errors import ScenarioError
from duel.io.read import SCENARIO, FileFault, read_toml
from duel.sim import physics
from duel.sim import scenarios as shipped
from duel.sim.rules import Rules

# Physical bounds on every number, so that a typo is one line and not NaNs, a numba error or hours of play.
WORLD_KM = 1000.0
"""Every start coordinate lies within +-1,000 km of the origin."""
SPREAD_MAX_M = 100_000.0
"""The start randomisation moves a coordinate by at most 100 km."""
RANGE_MAX_M = 1_000_000.0
"""The threat zone's distances stay under 1,000 km."""
T_MAX_S = 3600.0
"""Holding the opponent for an hour is the longest capture time."""
MAX_STEPS = 1_000_000
"""A game lasts at most a million steps (about 28 hours of flight)."""

_STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)
Number = float  # strict: 2 and 2.0 pass, "2", true and nan do not
Unsigned = AfterValidator(lambda value: value + 0.0)
"""-0.0 as 0.0: ge=0.0 and min <= max admit it, but rng.uniform(0.0, -0.0) refuses (high - low < 0) at play."""


class AircraftStart(BaseModel):
    """One aircraft's start: a row of Tables 4–6."""

    model_config = _STRICT
    position_km: Annotated[list[Annotated[Number, Field(ge=-WORLD_KM, le=WORLD_KM)]], Field(min_length=3, max_length=3)]
    pitch_deg: Annotated[Number, Field(ge=-physics.THETA_MAX_DEG, le=physics.THETA_MAX_DEG)]
    yaw_deg: Annotated[Number, Field(gt=-180.0, le=180.0)]
    speed: Annotated[Number, Field(ge=physics.V_MIN, le=physics.V_MAX)]

    def state(self) -> np.ndarray:
        """(x, y, z, v, theta, phi) in SI units."""
        x, y, z = (1000.0 * c for c in self.position_km)
        return np.array([x, y, z, self.speed, math.radians(self.pitch_deg), math.radians(self.yaw_deg)])


def _span(low: float, high: float):
    """A [min, max] range of a quantity, both ends within [low, high]."""
    return (
        Annotated[list[Annotated[Number, Field(ge=low, le=high), Unsigned]], Field(min_length=2, max_length=2)] | None
    )


class Randomize(BaseModel):
    """How each reset moves the table's start: a jitter on every coordinate, and optionally a uniform draw
    of whole quantities (each given as [min, max]; red's horizontal position stays the table's)."""

    model_config = _STRICT
    position_m: Annotated[Number, Field(ge=0.0, le=SPREAD_MAX_M), Unsigned] = 0.0
    range_km: _span(0.0, WORLD_KM) = None
    """Horizontal distance from red to blue."""
    bearing_deg: _span(-180.0, 180.0) = None
    """Horizontal direction from red to blue, as a heading (0 north, 90 east)."""
    height_km: _span(0.0, WORLD_KM) = None
    """Each aircraft's height, drawn on its own."""
    yaw_deg: _span(-180.0, 180.0) = None
    pitch_deg: _span(-physics.THETA_MAX_DEG, physics.THETA_MAX_DEG) = None
    speed: _span(physics.V_MIN, physics.V_MAX) = None

    @model_validator(mode="after")
    def _ranges_are_ordered(self):
        for name in DRAWN:
            span = getattr(self, name)
            if span is not None and span[0] > span[1]:
                raise ValueError(f"randomize.{name}: min {span[0]:g} is above max {span[1]:g}")
        return self

    def drawn(self) -> dict[str, tuple[float, float]]:
        """The quantities drawn at each reset, in SI units (m, rad, m/s)."""
        scale = {
            "range_km": 1000.0,
            "height_km": 1000.0,
            "bearing_deg": math.pi / 180,
            "yaw_deg": math.pi / 180,
            "pitch_deg": math.pi / 180,
            "speed": 1.0,
        }
        return {
            name: (span[0] * scale[name], span[1] * scale[name])
            for name in DRAWN
            if (span := getattr(self, name)) is not None
        }


DRAWN = ("range_km", "bearing_deg", "height_km", "yaw_deg", "pitch_deg", "speed")


class RulesTable(BaseModel):
    model_config = _STRICT
    d_min: Annotated[Number, Field(gt=0.0, le=RANGE_MAX_M)] = Rules.d_min
    d_max: Annotated[Number, Field(gt=0.0, le=RANGE_MAX_M)] = Rules.d_max
    q_max_deg: Annotated[Number, Field(gt=0.0, le=180.0)] = Rules.q_max_deg
    t_max: Annotated[Number, Field(ge=0.0, le=T_MAX_S)] = Rules.t_max
    ground: bool = Rules.ground

    @model_validator(mode="after")
    def _zone_not_empty(self):
        if self.d_max <= self.d_min:
            raise ValueError(f"d_max ({self.d_max}) must exceed d_min ({self.d_min})")
        return self


class Scenario(BaseModel):
    """A validated scenario. Build one with :func:`load_scenario`."""

    model_config = _STRICT
    name: str
    description: str
    max_steps: Annotated[int, Field(gt=0, le=MAX_STEPS)] = 2000
    red: AircraftStart
    blue: AircraftStart
    randomize: Randomize = Randomize()
    rules: RulesTable = RulesTable()

    @model_validator(mode="after")
    def _starts_are_playable(self):
        # Worst case of the randomisation: both aircraft pushed together on every axis.
        spread, drawn = self.randomize.position_m, self.randomize.drawn()
        offset = self.blue.state()[:3] - self.red.state()[:3]
        horizontal = drawn["range_km"][0] if "range_km" in drawn else float(np.hypot(offset[0], offset[2]))
        vertical = 0.0 if "height_km" in drawn else abs(float(offset[1]))
        gap = math.hypot(horizontal, vertical) - 2.0 * math.sqrt(3.0) * spread
        if gap <= self.rules.d_min:
            raise ValueError(
                f"the aircraft can start {max(gap, 0.0):.0f} m apart, closer than d_min = {self.rules.d_min:.0f} m "
                f"(position_m = {spread:.0f} moves each coordinate of both)"
            )
        if self.rules.ground:
            for side in ("red", "blue"):
                height = drawn["height_km"][0] if "height_km" in drawn else getattr(self, side).position_km[1] * 1000.0
                if height - spread <= 0.0:
                    raise ValueError(f"{side} can start at height {height - spread:.0f} m, on or below the ground")
        return self

    def game_rules(self) -> Rules:
        return Rules(**self.rules.model_dump())

    def nominal_start(self) -> np.ndarray:
        """The table's exact start, (2, 6)."""
        return np.stack([self.red.state(), self.blue.state()])

    def starts(self) -> Starts:
        """The start distribution, as a plain object the per-step loops can call cheaply."""
        return Starts(self.nominal_start(), self.randomize.position_m, self.randomize.drawn())

    def sample_starts(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """k randomised starts (k, 2, 6); see :class:`Starts`."""
        return self.starts().sample(rng, k)


class Starts:
    """The table's start with the ``drawn`` quantities (SI ranges, see :meth:`Randomize.drawn`) drawn
    uniformly, then every coordinate of both aircraft moved by a uniform offset in [-spread, spread]
    (rules §10)."""

    def __init__(self, nominal: np.ndarray, spread: float, drawn: dict[str, tuple[float, float]] | None = None):
        self.nominal = nominal
        self.spread = spread
        self.drawn = drawn or {}

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """k starts (k, 2, 6), drawn from ``rng`` in game order."""
        starts = np.empty((k, 2, 6))
        starts[:] = self.nominal
        jitter = rng.uniform(-self.spread, self.spread, size=(k, 2, 3))
        if self.drawn:
            self._draw(rng, starts)
        starts[:, :, :3] += jitter
        return starts

    def _draw(self, rng: np.random.Generator, starts: np.ndarray) -> None:
        k, drawn = len(starts), self.drawn

        def uniform(name, *shape):
            return rng.uniform(*drawn[name], size=(k, *shape))

        if "height_km" in drawn:
            starts[:, :, 1] = uniform("height_km", 2)
        if "range_km" in drawn or "bearing_deg" in drawn:
            offset = self.nominal[1, [0, 2]] - self.nominal[0, [0, 2]]
            distance = uniform("range_km") if "range_km" in drawn else np.full(k, np.hypot(*offset))
            bearing = uniform("bearing_deg") if "bearing_deg" in drawn else np.full(k, np.arctan2(offset[1], offset[0]))
            starts[:, 1, 0] = starts[:, 0, 0] + distance * np.cos(bearing)
            starts[:, 1, 2] = starts[:, 0, 2] + distance * np.sin(bearing)
        for name, column in (("speed", 3), ("pitch_deg", 4), ("yaw_deg", 5)):
            if name in drawn:
                starts[:, :, column] = uniform(name, 2)
        starts[:, :, 5] = np.pi - (np.pi - starts[:, :, 5]) % (2.0 * np.pi)  # headings in (-pi, pi], as rules §2


class MixedStarts:
    """Starts from several scenarios (``training,active_capture,pursued``): each start's scenario drawn at random.

    The scenarios must share their rules and game length: one batch env plays them all.
    """

    def __init__(self, names: list[str]):
        scenarios = [load_scenario(name) for name in names]
        first = scenarios[0]
        for other in scenarios[1:]:
            if other.game_rules() != first.game_rules() or other.max_steps != first.max_steps:
                raise ScenarioError(
                    f"scenarios {first.name} and {other.name} have other rules or game lengths: a mix must share them"
                )
        self.scenario = first
        self.starts = [scenario.starts() for scenario in scenarios]

    def __call__(self, rng: np.random.Generator, k: int) -> np.ndarray:
        if len(self.starts) == 1:
            return self.starts[0].sample(rng, k)
        which = rng.integers(len(self.starts), size=k)
        out = np.empty((k, 2, 6))
        for index, starts in enumerate(self.starts):
            rows = np.flatnonzero(which == index)
            if rows.size:
                out[rows] = starts.sample(rng, rows.size)
        return out


OVERRIDABLE = ("max_steps", "position_m", *RulesTable.model_fields)


def known_scenarios() -> list[str]:
    return shipped.names()


def load_scenario(scenario: str | Path | Scenario = "training", **overrides: Any) -> Scenario:
    """A scenario by name (a stem in ``duel/sim/scenarios/``), by path, or as is, with overrides.

    ``overrides`` may set ``max_steps``, ``position_m`` (the randomisation) and any
    field of :class:`duel.sim.rules.Rules` (``ground=False``...). Raises
    :class:`ScenarioError` with one line naming the file and the fault.
    """
    unknown = sorted(set(overrides) - set(OVERRIDABLE))
    if unknown:
        raise ScenarioError(f"unknown scenario override {unknown[0]!r}; known: {', '.join(OVERRIDABLE)}")
    if isinstance(scenario, Scenario):
        data, where = scenario.model_dump(), scenario.name
    else:
        path = _find(scenario)
        where = str(path)
        try:
            data = read_toml(path, SCENARIO)
        except FileFault as err:
            raise ScenarioError(str(err)) from None
    for key, value in overrides.items():
        if key == "max_steps":
            data["max_steps"] = value
        elif key == "position_m":
            data.setdefault("randomize", {})["position_m"] = value
        else:
            data.setdefault("rules", {})[key] = value
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(f"{where}: {_first_problem(err)}") from None


def _find(scenario: str | Path) -> Path:
    text = str(scenario)
    if text.endswith(".toml") or "/" in text or "\\" in text:
        path = Path(text)
        if path.is_dir():
            raise ScenarioError(f"{text}: is a folder, not a scenario file")
        if not path.is_file():
            raise ScenarioError(f"{text}: no such scenario file")
        return path
    path = shipped.FOLDER / f"{text}.toml"
    if not path.is_file():
        raise ScenarioError(f"unknown scenario {text!r}; known: {', '.join(known_scenarios())}")
    return path


def _first_problem(err: ValidationError) -> str:
    problem = err.errors()[0]
    where = ".".join(str(p) for p in problem["loc"])
    kind = problem["type"]
    if kind == "missing":
        return f"missing key {where!r}"
    if kind == "extra_forbidden":
        return f"unknown key {where!r}"
    message = problem["msg"].removeprefix("Value error, ")
    if where:
        return f"{where}: {message} (got {problem.get('input')!r})"
    return message
