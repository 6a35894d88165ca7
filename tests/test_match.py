"""Paired statistics, the SPRT match and gauntlets."""

import itertools
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from duel.arena.paired import SPRT, elo_text, pentanomial, summary
from duel.arena.standings import standings
from duel.arena.tournament import Tournament, run
from duel.cli import main
from duel.errors import DuelError

ROOT = Path(__file__).resolve().parent.parent


def line(red, blue, seed, winner, scenario="s"):
    return {"red": red, "blue": blue, "scenario": scenario, "seed": seed, "winner": winner}


def test_pentanomial_counts_each_colour_swapped_pair_once():
    results = [
        line("A", "B", 1, "red"),
        line("B", "A", 1, "blue"),  # A wins both: WW
        line("A", "B", 2, "red"),
        line("B", "A", 2, "red"),  # one each: WL
        line("A", "B", 3, None),
        line("B", "A", 3, None),  # DD
        line("A", "B", 4, None),
        line("B", "A", 4, "red"),  # a draw and a loss: LD
        line("A", "B", 5, "blue"),
    ]  # half a pair: not counted
    counts = pentanomial(results, "A", "B")
    assert counts == {"LL": 0, "LD": 1, "DD": 1, "WL": 1, "WD": 0, "WW": 1}
    stats = summary(counts)
    assert stats["pairs"] == 4 and stats["score"] == pytest.approx((0.25 + 0.5 + 0.5 + 1.0) / 4)
    assert pentanomial(results, "B", "A") == {"LL": 1, "LD": 0, "DD": 1, "WL": 1, "WD": 1, "WW": 0}


def fastchess_llr(counts, elo0, elo1):
    """fastchess's normalized pentanomial LLR, written out from its formulas, for comparison."""
    n = sum(counts.values())
    p = {k: v / n for k, v in counts.items()}
    x = {"LL": 0, "LD": 0.25, "DD": 0.5, "WL": 0.5, "WD": 0.75, "WW": 1}
    score = sum(p[k] * x[k] for k in p)
    var = sum(p[k] * (x[k] - score) ** 2 for k in p)
    s0, s1 = (e * math.sqrt(2 * var) / (800 / math.log(10)) + 0.5 for e in (elo0, elo1))
    v0, v1 = (sum(p[k] * (x[k] - s) ** 2 for k in p) for s in (s0, s1))
    return 0.5 * n * math.log(v0 / v1)


def logistic_llr(counts, elo0, elo1):
    """The same approximation with the hypotheses as logistic Elo: pair scores 1 / (1 + 10^(-elo / 400))."""
    n = sum(counts.values())
    p = {k: v / n for k, v in counts.items()}
    x = {"LL": 0, "LD": 0.25, "DD": 0.5, "WL": 0.5, "WD": 0.75, "WW": 1}
    v0, v1 = (sum(p[k] * (x[k] - 1 / (1 + 10 ** (-e / 400))) ** 2 for k in p) for e in (elo0, elo1))
    return 0.5 * n * math.log(v0 / v1)


def record(LL=0, LD=0, DD=0, WL=0, WD=0, WW=0):
    return {"LL": LL, "LD": LD, "DD": DD, "WL": WL, "WD": WD, "WW": WW}


# The exact generalised LLR, computed once offline by a generic optimiser and not by duel's method: scipy's
# SLSQP maximising Σ f ln p over the five pair-score probabilities (as log-probabilities, ten starts, the
# best kept), under Σ p = 1 and the hypothesis (logistic: Σ p x = 1 / (1 + 10^(-elo/400)); normalized:
# Σ p x - 1/2 = √2 elo ln 10 / 800 · σ(p)), the counts regularised as fishtest does (0 -> 10⁻³);
# LLR = (regularised pairs) · (max under H1 - max under H0). The optimiser agreed with duel to 10⁻¹⁰.
EXACT = [  # LL, LD, DD+WL, WD, WW; elo0, elo1; normalized LLR, logistic LLR
    ("balanced", (10, 20, 40, 20, 10), (0, 20), -0.331093517, -0.549569409),
    ("just below elo0", (9, 21, 42, 20, 8), (0, 20), -0.564913757, -0.917526692),
    ("near elo1", (8, 18, 40, 23, 11), (0, 20), 0.496960294, 0.517315489),
    ("lopsided", (1, 4, 20, 40, 35), (0, 20), 5.454897924, 5.370602714),
    ("one-sided", (0, 0, 0, 0, 20), (0, 20), 1.560355853, 1.118282447),
    ("one-sided, lost", (20, 0, 0, 0, 0), (0, 20), -1.692486671, -1.184532854),
    ("all draws", (0, 0, 30, 0, 0), (0, 20), -0.192718394, -1.768746786),
    ("199 won, 1 won and drawn", (0, 0, 0, 1, 199), (0, 20), 15.583130809, 11.181792071),
    # far from the hypotheses the t-value constraint has several stationary points: the scan finds the best
    ("far: stationary points", (0, 1, 2, 1, 0), (-400, -300), 1.044948027, None),
    ("far: stationary points", (0, 1, 0, 0, 2), (-400, -300), 0.893739685, None),
]


@pytest.mark.parametrize("name, counts, hypotheses, normalized, logistic", EXACT)
def test_the_llr_is_the_exact_generalised_likelihood_ratio(name, counts, hypotheses, normalized, logistic):
    LL, LD, DD, WD, WW = counts
    for model, expected in (("normalized", normalized), ("logistic", logistic)):
        if expected is not None:
            sprt = SPRT(*hypotheses, model=model)
            assert sprt.llr(record(LL, LD, DD, 0, WD, WW)) == pytest.approx(expected, rel=1e-7, abs=1e-9), model
            assert sprt.llr(record(LL, LD, DD - DD // 2, DD // 2, WD, WW)) == pytest.approx(expected, rel=1e-7)


def test_the_llr_and_the_decisions():
    sprt = SPRT.parse("elo0=0,elo1=20,alpha=0.05,beta=0.05")
    assert sprt.bounds == pytest.approx((math.log(0.05 / 0.95), math.log(0.95 / 0.05)))
    ahead = record(5, 10, 40, 10, 25, 10)
    assert sprt.llr(ahead) == pytest.approx(fastchess_llr(ahead, 0, 20), rel=0.02)  # near the hypotheses
    assert sprt.decision(sprt.llr({k: 10 * v for k, v in ahead.items()})) == "H1"
    even = record(50, 100, 400, 100, 100, 50)
    assert sprt.decision(sprt.llr({k: 5 * v for k, v in even.items()})) == "H0"
    assert sprt.llr(record()) == 0.0
    logistic = SPRT.parse("elo0=0,elo1=20,model=logistic")
    # The logistic model's LLR is the same pentanomial test with its hypotheses in logistic Elo (fastchess'
    # own formula agrees near them), and a logistic 20 is a smaller step than a normalized 20 here.
    assert logistic.llr(ahead) == pytest.approx(logistic_llr(ahead, 0, 20), rel=0.05)
    assert logistic.llr(ahead) != pytest.approx(sprt.llr(ahead), rel=0.05)


@pytest.mark.parametrize("model, pairs", [("normalized", 17), ("logistic", 23)])
def test_won_pairs_decide_h1_at_once(model, pairs):
    """Pursuit against random wins every game: at elo0=0, elo1=50 the normalized test decides within 40 games.
    The logistic one cannot before 23 pairs: with every pair won its LLR is N ln(s1 / s0) (each hypothesis
    puts the rest of its mass on the pair score 0), the regularisation aside, and ln(19) / ln(0.5715 / 0.5) is
    22.04."""
    sprt = SPRT(0, 50, model=model)
    decided = next(n for n in range(1, 100) if sprt.decision(sprt.llr(record(WW=n))) == "H1")
    assert decided == pairs and (model == "logistic" or 2 * decided <= 40)
    s1 = 1 / (1 + 10 ** (-50 / 400))
    if model == "logistic":
        assert sprt.llr(record(WW=22)) == pytest.approx(22 * math.log(s1 / 0.5), rel=1e-3)
        assert sprt.llr(record(WW=22)) < sprt.bounds[1] < sprt.llr(record(WW=23))
    # what fastchess's approximation left undecided: 199 won pairs and one won and drawn; a hundred thousand
    assert sprt.llr(record(WD=1, WW=199)) > 25 and sprt.llr(record(WW=100_000)) > 10_000


@pytest.mark.parametrize("model", ["normalized", "logistic"])
@pytest.mark.parametrize("elo0, elo1", [(0, 20), (0, 50), (-10, 10)])
def test_a_won_pair_never_lowers_the_llr_and_a_lost_one_never_raises_it(model, elo0, elo1):
    sprt = SPRT(elo0, elo1, model=model)
    for total in range(6):
        for LL, LD, DD, WD in itertools.product(range(total + 1), repeat=4):
            if LL + LD + DD + WD > total:
                continue
            counts = record(LL, LD, DD, 0, WD, total - LL - LD - DD - WD)
            llr = sprt.llr(counts)
            assert sprt.llr({**counts, "WW": counts["WW"] + 1}) >= llr - 1e-9, counts
            assert sprt.llr({**counts, "LL": counts["LL"] + 1}) <= llr + 1e-9, counts


def test_the_pair_models_interval_at_the_edges():
    swept = summary(record(WW=6))
    low, high = swept["elo_ci95"]
    assert swept["sweep"] == "won" and 100 < low < swept["elo"] < high < 2000  # finite, of some width
    assert elo_text(swept) == f"≥ +{low:.0f}" and elo_text(summary(record(LL=6))) == f"≤ -{low:.0f}"
    same = summary(record(WD=6))  # every pair scored the same: some width all the same
    assert same["sweep"] is None and same["elo_ci95"][0] < 191 < same["elo_ci95"][1]
    assert same["elo_ci95"][1] - same["elo_ci95"][0] > 100
    draws = summary(record(DD=30))
    assert draws["elo"] == pytest.approx(0, abs=1e-9) and draws["elo_ci95"][0] == pytest.approx(-draws["elo_ci95"][1])
    assert elo_text(draws) == f"+0 [-{draws['elo_ci95'][1]:.0f}, +{draws['elo_ci95'][1]:.0f}]"
    assert summary(record())["elo"] is None and elo_text(summary(record())) == "n/a"
    # a hundred thousand won pairs: still a finite bound, from the prior alone above it
    big = summary(record(WW=100_000))
    assert big["elo_ci95"][0] > 1000 and big["elo"] is not None


def test_the_pair_models_interval_covers_the_true_difference():
    """300 simulated matches of 20 pairs at 0 and 400 Elo, independent games: the 95% interval holds the true
    logistic Elo in 90–99% of them (benchmarks/interval_coverage.py: 10,000 each, 6 to 100 pairs)."""
    rng = np.random.default_rng(2)
    keys = ["LL", "LD", "DD", "WL", "WD", "WW"]
    for elo, draws in ((0.0, 0.2), (400.0, 0.1)):
        score = 1 / (1 + 10 ** (-elo / 400))
        p = [1 - score - draws / 2, draws, score - draws / 2]
        games = rng.choice(3, size=(300, 2, 20), p=p)
        code = np.array([[0, 1, 3], [1, 2, 4], [3, 4, 5]])[games[:, 0], games[:, 1]]
        covered = 0
        for match in code:
            low, high = summary({k: int((match == i).sum()) for i, k in enumerate(keys)})["elo_ci95"]
            covered += low <= elo <= high
        assert 0.90 <= covered / 300 <= 0.99, (elo, covered)


@pytest.mark.parametrize(
    "text, message",
    [
        ("elo0=20,elo1=0", "elo0 (20) must be below elo1 (0)"),
        ("elo0=5,elo1=5", "must be below"),
        ("alpha=0", "alpha = 0 must lie strictly between 0 and 1"),
        ("beta=1.5", "beta = 1.5 must lie"),
        ("gamma=1", "'gamma=1' is not one of"),
        ("elo1=lots", "elo1='lots' is not a number"),
        ("model=bayes", "model 'bayes'"),
        ("elo1=inf", "elo1='inf' is not a finite number"),
        ("elo0=-5000,model=logistic", "logistic elo0 and elo1 must lie within ±4000"),
    ],
)
def test_bad_sprt_bounds_are_one_line(text, message):
    with pytest.raises(DuelError, match=re.escape(message)):
        SPRT.parse(text)


class Ran:
    """What ``duel`` said and returned, run in this process (a fresh interpreter costs seconds of imports)."""

    def __init__(self, returncode: int, stdout: str, stderr: str):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.fixture
def duel_cli(capsys):
    def cli(*args) -> Ran:
        capsys.readouterr()
        code = main(list(args))
        return Ran(code, *capsys.readouterr())

    return cli


def test_a_match_stops_when_decided_resumes_and_reports_json(tmp_path, duel_cli):
    proc = duel_cli(
        "match",
        "pursuit",
        "hold",
        "--scenario",
        "pursued",
        "--sprt",
        "elo0=0,elo1=50,model=logistic",
        "--max-games",
        "200",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.splitlines()[-1])
    assert result["sprt"] == "H1" and result["games"] < 200 and result["llr"] >= result["bounds"][1]
    assert result["hypotheses"] == {"elo0": 0, "elo1": 50, "unit": "logistic Elo"} and result["elo_unit"] == "logistic"
    assert "match: " in proc.stderr and "LLR" in proc.stderr and "(logistic)" in proc.stderr
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == result["games"]
    again = duel_cli(
        "match",
        "pursuit",
        "hold",
        "--scenario",
        "pursued",
        "--sprt",
        "elo0=0,elo1=50,model=logistic",
        "--max-games",
        "200",
        "--out",
        str(tmp_path),
        "--json",
    )
    assert json.loads(again.stdout.splitlines()[-1]) == result  # decided: nothing more is played
    text = duel_cli(
        "match",
        "pursuit",
        "hold",
        "--scenario",
        "pursued",
        "--sprt",
        "elo0=0,elo1=50,model=logistic",
        "--max-games",
        "200",
        "--out",
        str(tmp_path),
    ).stdout
    assert "H1 accepted: pursuit is ahead by elo1 = 50 logistic Elo or more" in text and "(logistic)" in text
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == len(lines)


def test_an_undecided_match_stops_at_max_games(tmp_path, duel_cli):
    proc = duel_cli(
        "match", "hold", "hold[]", "--scenario", "training", "--max-games", "4", "--out", str(tmp_path), "--json"
    )
    assert proc.returncode == 2 and "listed twice" in proc.stderr  # the same agent, spelt twice
    proc = duel_cli(
        "match", "hold", "random", "--scenario", "pursued", "--max-games", "4", "--out", str(tmp_path), "--json"
    )
    result = json.loads(proc.stdout.splitlines()[-1])
    assert result["sprt"] == "inconclusive" and result["games"] == 4 and result["pairs"] == 2
    text = duel_cli("match", "hold", "random", "--scenario", "pursued", "--max-games", "4", "--out", str(tmp_path))
    assert "(SPRT elo0 = 0, elo1 = 20 normalized Elo, alpha = 0.05, beta = 0.05): inconclusive" in text.stdout
    assert "(logistic)" in text.stdout
    assert duel_cli("match", "hold", "random", "--max-games", "3", "--out", str(tmp_path)).returncode == 2


def test_a_gauntlet_plays_one_agent_against_the_others_only(tmp_path, duel_cli):
    tournament = Tournament(("pursuit", "hold", "random"), ("pursued",), games=1, gauntlet="pursuit")
    results = run(tournament, tmp_path)
    assert len(results) == 4 and all("pursuit" in (r["red"], r["blue"]) for r in results)
    table = {s.agent: s for s in standings(results, list(tournament.agents))}
    assert set(table["pursuit"].against) == {"hold", "random"} and set(table["hold"].against) == {"pursuit"}
    assert table["pursuit"].against["hold"]["pairs"] == 1 and "per_scenario" in table["pursuit"].against["hold"]
    proc = duel_cli("tournament", "--gauntlet", "pursuit", "--agents", "hold,pursuit", "--out", str(tmp_path / "g"))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "also in --agents" in proc.stderr
