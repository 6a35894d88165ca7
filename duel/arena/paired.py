"""Paired statistics: a colour-swapped pair of games on one start is the unit, as in fastchess and cutechess.

Agent A's points over the two games of a pair (1 a win, 1/2 a draw, 0 a loss) fall into five outcomes, the
pentanomial:

| key | A's two games | pair score |
|---|---|---|
| ``LL`` | two losses | 0 |
| ``LD`` | a loss and a draw | 1/4 |
| ``DD`` / ``WL`` | two draws / a win and a loss | 1/2 |
| ``WD`` | a win and a draw | 3/4 |
| ``WW`` | two wins | 1 |

From their frequencies come the mean score, the Elo difference with a 95% interval, the likelihood of superiority,
and a sequential probability ratio test. Elo here is logistic Elo (a score s is 400 log₁₀(s / (1 − s))) unless it
says normalized Elo, fastchess's and fishtest's unit: the score's distance from 1/2 over the spread of the pair
scores, nElo = (s − 1/2) / √(2 σ²) · 800 / ln 10, where σ² is the variance over pairs.

**The SPRT** is the generalised likelihood ratio test of fishtest (``LLRcalc.py``): the pentanomial is a
multinomial over the five pair scores x_k, and the LLR of H1 against H0 after N pairs with frequencies p̂_k is

    LLR = N · Σ_k p̂_k ln(p₁ₖ / p₀ₖ)

where pᵢ is the maximum-likelihood distribution on the x_k under hypothesis i: in the ``logistic`` model, the one
whose mean is sᵢ = 1 / (1 + 10^(−eloᵢ/400)); in the ``normalized`` model (the default), the one whose t-value
(mean − 1/2) / σ is √2 · eloᵢ · ln 10 / 800. Both are found by vdbergh's method (H. van den Bergh, "Maximum
likelihood estimation of a multinomial distribution with a given expectation", and "Normalized Elo, practical
considerations", §4.1): the mean-constrained maximum is p_k = p̂_k / (1 + λ (x_k − s)) with λ the root of the
secular equation Σ_k p̂_k (x_k − s) / (1 + λ (x_k − s)) = 0, and the t-value-constrained one a fixed point of the
same step with shifted x_k, started from the best point of a scan over the mean (the fixed point need not be
unique far from the record: :func:`mle_t_value`). As in fishtest, a count of 0 is taken as 10⁻³
(:data:`REGULARIZE`), so that a one-sided record decides. The LLR rises with every won pair and falls with every
lost one (checked on every record of up to 7 pairs, both models, hypotheses from 0/5 to 0/300 and 100/150; in
normalized Elo with both far on one side of the record, such as −400/−300, the exact ratio itself is not
monotone). The test accepts H1 when it reaches ln((1 − β)/α), H0 when it falls to ln(β/(1 − α)). fastchess's
N/2 · ln(σ₀²/σ₁²) approximates this ratio for records near the hypotheses and falls far short of it away from them
(199 won pairs and one won-and-drawn, normalized 0/50: 1.46 against 36.3).

**The Elo interval** is the profile-likelihood interval of the mean score: the scores s whose mean-constrained
maximum likelihood is within χ²₁(0.95) / 2 = 1.92 of the maximum, mapped to Elo. It and the estimate are taken on
the counts plus a prior of half a pair, a tenth on each of the five scores (:data:`PRIOR`), so that a sweep or
pairs that all score the same still have a finite estimate and an interval of some width; in the tables a sweep
shows the interval's lower end as a bound (``≥ +NNN``: the upper end is the prior's, not the games'). Its
coverage, simulated (``benchmarks/interval_coverage.py``): docs/results.md, "Coverage".
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from duel.errors import DuelError

PAIR_SCORES = {"LL": 0.0, "LD": 0.25, "DD": 0.5, "WL": 0.5, "WD": 0.75, "WW": 1.0}
SCORES = (0.0, 0.25, 0.5, 0.75, 1.0)
"""The five pair scores of the pentanomial, DD and WL merged."""
MODELS = ("normalized", "logistic")
REGULARIZE = 1e-3
"""The count the LLR takes for an outcome never seen (fishtest's)."""
PRIOR = 0.1
"""Pseudo-pairs added to each of the five pair scores for the estimate and its interval."""
CHI2_95 = 3.841458820694124
"""The 95% quantile of χ² with one degree of freedom."""
NELO_PER_T = 800.0 / math.log(10.0)


def game_points(line: dict, agent: str) -> float:
    """``agent``'s points in one results line: 1 a win, 1/2 a draw, 0 a loss."""
    if line["winner"] is None:
        return 0.5
    return 1.0 if line[line["winner"]] == agent else 0.0


_PAIR_KEY = {(0.0, 0.0): "LL", (0.0, 0.5): "LD", (0.5, 0.5): "DD", (0.0, 1.0): "WL", (0.5, 1.0): "WD", (1.0, 1.0): "WW"}
"""The pentanomial key of one side's points in the two games of a pair, lower first."""


def pentanomial(results: list[dict], a: str, b: str, scenario: str | None = None) -> dict[str, int]:
    """The pentanomial counts of ``a`` against ``b`` over their complete colour-swapped pairs (a start whose
    two games are both played), optionally on one scenario."""
    pairs: dict[tuple, list[dict]] = {}
    for line in results:
        if {line["red"], line["blue"]} == {a, b} and (scenario is None or line.get("scenario") == scenario):
            pairs.setdefault((line.get("scenario"), line.get("seed")), []).append(line)
    counts = dict.fromkeys(PAIR_SCORES, 0)
    for games in pairs.values():
        if len(games) != 2 or {g["red"] for g in games} != {a, b}:
            continue
        counts[_PAIR_KEY[tuple(sorted(game_points(g, a) for g in games))]] += 1
    return counts


def five(counts: dict[str, float]) -> list[float]:
    """The counts of the five pair scores (:data:`SCORES`), DD and WL together."""
    return [counts["LL"], counts["LD"], counts["DD"] + counts["WL"], counts["WD"], counts["WW"]]


def moments(counts: dict[str, float]) -> tuple[float, float, float]:
    """(pairs, mean pair score, its variance over pairs) of pentanomial counts."""
    pairs = sum(counts.values())
    if not pairs:
        return 0, math.nan, math.nan
    mean = sum(PAIR_SCORES[k] * n for k, n in counts.items()) / pairs
    variance = sum(n * (PAIR_SCORES[k] - mean) ** 2 for k, n in counts.items()) / pairs
    return pairs, mean, variance


def elo_of_score(score: float) -> float:
    """Logistic Elo of a score."""
    if score <= 0.0:
        return -math.inf
    if score >= 1.0:
        return math.inf
    return -400.0 * math.log10(1.0 / score - 1.0) + 0.0  # + 0.0: an even score is +0, not -0


def secular(values: list[float], weights: list[float]) -> float:
    """The root λ of Σ wᵢ vᵢ / (1 + λ vᵢ) = 0 between the poles −1/max v and −1/min v (the values have both
    signs, the weights are positive), by Newton's method kept inside a bracket.

    The sum falls strictly from +∞ to −∞ between the poles, so the root is unique and bisection always
    makes progress where a Newton step would leave the bracket.
    """
    low, high = -1.0 / max(values), -1.0 / min(values)
    x = 0.0
    for _ in range(400):
        f = df = 0.0
        for v, w in zip(values, weights):
            r = 1.0 / (1.0 + x * v)
            f += w * v * r
            df -= w * v * v * r * r
        if f == 0.0:
            return x
        if f > 0.0:
            low = x
        else:
            high = x
        step = x - f / df
        following = step if low < step < high else 0.5 * (low + high)
        if following == x or following in (low, high) and high - low <= 4e-16 * max(1.0, abs(x)):
            return following
        x = following
    return x


def mle_expected(frequencies: list[float], s: float) -> list[float]:
    """The distribution on :data:`SCORES` nearest to ``frequencies`` in likelihood whose mean is ``s``."""
    shifted = [x - s for x in SCORES]
    lam = secular(shifted, frequencies)
    return [p / (1.0 + lam * v) for p, v in zip(frequencies, shifted)]


def _t_gap(p: list[float], ref: float, t: float) -> float:
    """mean − ref − t σ of a distribution on :data:`SCORES`: 0 where its t-value is ``t``."""
    mu = sum(q * x for q, x in zip(p, SCORES))
    return mu - ref - t * math.sqrt(sum(q * (x - mu) ** 2 for q, x in zip(p, SCORES)))


def _onto_t_value(p: list[float], ref: float, t: float) -> list[float]:
    """``p`` mixed with a point mass at score 1 (where its t-value is below ``t``) or 0 (above), just enough
    to give it t-value ``t``, by bisection on the mixing weight (a point mass has t-value ±∞)."""
    gap = _t_gap(p, ref, t)
    if gap == 0.0:
        return p
    end = len(SCORES) - 1 if gap < 0.0 else 0
    mixed = lambda w: [(1.0 - w) * q + (w if i == end else 0.0) for i, q in enumerate(p)]
    low, high = 0.0, 1.0
    for _ in range(100):
        w = 0.5 * (low + high)
        if (_t_gap(mixed(w), ref, t) < 0.0) == (gap < 0.0):
            low = w
        else:
            high = w
    return mixed(high)


def mle_t_value(frequencies: list[float], ref: float, t: float) -> list[float]:
    """The distribution on :data:`SCORES` nearest to ``frequencies`` in likelihood whose t-value
    (mean − ``ref``) / σ is ``t``.

    vdbergh's iteration: each step solves the secular equation of the constraint linearised at the current
    distribution. Its fixed points are the constrained likelihood's stationary points, and where the
    hypothesis is far from the record there are several (near each pair score the mean can sit on with a
    small σ). So it starts from the best point of a scan over the mean (:func:`_scan_t_value`), and from the
    frequencies themselves, and the likelier end wins. A start, or a step, whose linearisation has no root
    (its shifted scores all of one sign) is first moved onto the constraint (:func:`_onto_t_value`): the
    shifted scores of a distribution that meets it average 0.
    """
    if t == 0.0:
        return mle_expected(frequencies, ref)
    best, best_ll = None, -math.inf
    for start in (_scan_t_value(frequencies, ref, t), list(frequencies)):
        if start is None:
            continue
        mle = _vdbergh_t_value(frequencies, ref, t, start)
        total = sum(mle)
        mle = [p / total for p in mle]
        ll = sum(f * math.log(p) for f, p in zip(frequencies, mle)) if min(mle) > 0.0 else -math.inf
        # fishtest's own checks of a solution: the distribution sums to 1 and meets the constraint
        if abs(total - 1.0) < 1e-6 and abs(_t_gap(mle, ref, t)) < 1e-6 and ll > best_ll:
            best, best_ll = mle, ll
    if best is None:
        raise DuelError(f"no distribution of pair scores has t-value {t:g} near these counts")
    return best


def _vdbergh_t_value(frequencies: list[float], ref: float, t: float, start: list[float]) -> list[float]:
    mle = _onto_t_value(start, ref, t)
    for _ in range(200):
        mu = sum(p * x for p, x in zip(mle, SCORES))
        sigma = math.sqrt(sum(p * (x - mu) ** 2 for p, x in zip(mle, SCORES)))
        shifted = [x - ref - t * sigma * (1.0 + ((mu - x) / sigma) ** 2) / 2.0 for x in SCORES]
        if min(shifted) >= 0.0 or max(shifted) <= 0.0:
            mle = _onto_t_value(mle, ref, t)
            continue
        lam = secular(shifted, frequencies)
        following = [p / (1.0 + lam * v) for p, v in zip(frequencies, shifted)]
        change = max(abs(a - b) for a, b in zip(following, mle))
        mle = following
        if change < 1e-14:
            break
    return mle


SCAN = 256
"""Means the t-value scan tries."""


def _scan_t_value(frequencies: list[float], ref: float, t: float) -> list[float] | None:
    """The likeliest of the distributions with t-value ``t`` and a mean on a grid of :data:`SCAN` points.

    A mean μ and the t-value fix the second moment, μ² + ((μ − ref) / t)², and the likeliest distribution
    with two given moments is the convex problem of empirical likelihood: p = f / (1 + λ·g) with
    g = (x − μ, x² − m₂) and λ minimising −Σ f ln(1 + λ·g), by damped Newton steps, every mean at once.
    """
    x = np.array(SCORES)
    f = np.array(frequencies)
    mu = np.linspace(ref, 1.0, SCAN + 2)[1:-1] if t > 0 else np.linspace(0.0, ref, SCAN + 2)[1:-1]
    m2 = mu**2 + ((mu - ref) / t) ** 2
    node = np.clip(np.floor(mu * 4.0).astype(int), 0, 3)
    hull = x[node] ** 2 + (x[node] + x[node + 1]) * (mu - x[node])  # the least m₂ of a mean μ on the scores
    inside = (m2 < mu - 1e-9) & (m2 > hull + 1e-9)
    if not inside.any():
        return None
    mu, m2 = mu[inside], m2[inside]
    g0, g1 = x - mu[:, None], x**2 - m2[:, None]
    l0, l1 = np.zeros(len(mu)), np.zeros(len(mu))
    for _ in range(30):
        d = 1.0 + l0[:, None] * g0 + l1[:, None] * g1
        w, w2 = f / d, f / d**2
        r0, r1 = (w * g0).sum(axis=1), (w * g1).sum(axis=1)  # minus the gradient of −Σ f ln d
        h00, h01, h11 = (w2 * g0 * g0).sum(axis=1), (w2 * g0 * g1).sum(axis=1), (w2 * g1 * g1).sum(axis=1)
        det = h00 * h11 - h01 * h01 + 1e-300
        s0, s1 = (h11 * r0 - h01 * r1) / det, (h00 * r1 - h01 * r0) / det
        # the Newton step, cut to 99% of the way to where some 1 + λ·g would reach 0
        rate = -(s0[:, None] * g0 + s1[:, None] * g1) / d
        size = np.minimum(1.0, 0.99 / np.maximum(rate.max(axis=1), 1e-300))
        l0, l1 = l0 + size * s0, l1 + size * s1
    d = 1.0 + l0[:, None] * g0 + l1[:, None] * g1
    p = f / d
    ll = np.where((d > 0.0).all(axis=1), (f * np.log(np.where(d > 0.0, d, 1.0))).sum(axis=1), np.inf)
    best = int(np.argmin(ll))  # Σ f ln p = Σ f ln f − Σ f ln d
    return [float(v) for v in p[best] / p[best].sum()] if math.isfinite(ll[best]) else None


def _profile_lr(counts: list[float], s: float) -> tuple[float, float]:
    """(2 · the log-likelihood ratio of the counts' own frequencies against the best distribution of mean
    ``s``, its derivative in ``s``)."""
    total = sum(counts)
    shifted = [x - s for x in SCORES]
    lam = secular(shifted, [n / total for n in counts])
    return 2.0 * sum(n * math.log1p(lam * v) for n, v in zip(counts, shifted)), -2.0 * total * lam


def _profile_bound(counts: list[float], mean: float, side: int) -> float:
    """The score on ``side`` (−1 below, +1 above) of ``mean`` where the profile LR reaches χ²₁(0.95):
    Newton's method on the convex LR, kept inside a bracket."""
    near, far = mean, (0.0 if side < 0 else 1.0)
    s = mean + side * 0.5 * abs(far - mean)
    for _ in range(200):
        lr, slope = _profile_lr(counts, s)
        if lr > CHI2_95:
            far = s
        else:
            near = s
        step = s - (lr - CHI2_95) / slope if slope else math.nan
        following = step if min(near, far) < step < max(near, far) else 0.5 * (near + far)
        if abs(following - s) <= 1e-12 * min(following, 1.0 - following) or following in (near, far):
            return following
        s = following
    return s


def summary(counts: dict[str, int]) -> dict:
    """Pairs, mean pair score, the Elo difference (logistic) with its 95% profile-likelihood interval, the
    normalized Elo, the likelihood of superiority, and ``sweep``: ``"won"`` where every pair was won,
    ``"lost"`` where every one was lost, else None. The estimates take :data:`PRIOR` on each pair score."""
    pairs, mean, _ = moments(counts)
    if not pairs:
        unknown = dict.fromkeys(("score", "elo", "elo_ci95", "nelo", "los", "sweep"))
        return {"pentanomial": counts, "pairs": 0, **unknown, "elo_unit": "logistic"}
    smoothed = [n + PRIOR for n in five(counts)]
    total = sum(smoothed)
    centre = sum(n * x for n, x in zip(smoothed, SCORES)) / total
    variance = sum(n * (x - centre) ** 2 for n, x in zip(smoothed, SCORES)) / total
    low, high = (_profile_bound(smoothed, centre, side) for side in (-1, 1))
    se = math.sqrt(variance / total)
    los = 0.5 * (1.0 + math.erf((centre - 0.5) / (se * math.sqrt(2.0))))
    sweep = "won" if counts["WW"] == pairs else "lost" if counts["LL"] == pairs else None
    return {
        "pentanomial": counts,
        "pairs": pairs,
        "score": mean,
        "elo": _finite(elo_of_score(centre)),
        "elo_ci95": [_finite(elo_of_score(low)), _finite(elo_of_score(high))],
        "nelo": (centre - 0.5) / math.sqrt(2.0 * variance) * NELO_PER_T,
        "los": los,
        "sweep": sweep,
        "elo_unit": "logistic",
    }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def elo_text(stats: dict, interval: bool = True) -> str:
    """The estimate as the tables print it: ``+120 [+80, +165]``; a sweep as its one-sided bound,
    ``≥ +170`` (``≤ -170`` lost); ``n/a`` without pairs."""
    if not stats["pairs"]:
        return "n/a"
    low, high = (_signed(v, inf) for v, inf in zip(stats["elo_ci95"], ("-inf", "+inf")))
    if stats.get("sweep") == "won":
        return f"≥ {low}"
    if stats.get("sweep") == "lost":
        return f"≤ {high}"
    return f"{_signed(stats['elo'], '?')} [{low}, {high}]" if interval else _signed(stats["elo"], "?")


def _signed(value: float | None, missing: str) -> str:
    return missing if value is None else f"{round(value):+d}"  # round first: -0.3 reads +0, not -0


@dataclass(frozen=True)
class SPRT:
    """Bounds and hypotheses of a sequential test: ``elo0=0,elo1=20,alpha=0.05,beta=0.05[,model=normalized]``."""

    elo0: float = 0.0
    elo1: float = 20.0
    alpha: float = 0.05
    beta: float = 0.05
    model: str = "normalized"

    def __post_init__(self):
        if not self.elo0 < self.elo1:
            raise DuelError(f"--sprt: elo0 ({self.elo0:g}) must be below elo1 ({self.elo1:g})")
        for name in ("alpha", "beta"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise DuelError(f"--sprt: {name} = {getattr(self, name):g} must lie strictly between 0 and 1")
        if self.model not in MODELS:
            raise DuelError(f"--sprt: model {self.model!r}; choose {' or '.join(MODELS)}")
        if self.model == "logistic" and not -4000.0 < self.elo0 < self.elo1 < 4000.0:
            raise DuelError("--sprt: logistic elo0 and elo1 must lie within ±4000 (scores 10⁻¹⁰ from 0 or 1)")

    @classmethod
    def parse(cls, text: str) -> SPRT:
        fields = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            key, sep, value = item.partition("=")
            if not sep or key not in cls.__dataclass_fields__:
                raise DuelError(f"--sprt: {item!r} is not one of elo0=, elo1=, alpha=, beta=, model=")
            try:
                fields[key] = value if key == "model" else float(value)
            except ValueError:
                raise DuelError(f"--sprt: {key}={value!r} is not a number") from None
            if key != "model" and not math.isfinite(fields[key]):
                raise DuelError(f"--sprt: {key}={value!r} is not a finite number")
        return cls(**fields)

    @property
    def unit(self) -> str:
        """What elo0 and elo1 are measured in."""
        return "normalized Elo" if self.model == "normalized" else "logistic Elo"

    def describe(self) -> str:
        return f"elo0 = {self.elo0:g}, elo1 = {self.elo1:g} {self.unit}, alpha = {self.alpha:g}, beta = {self.beta:g}"

    @property
    def bounds(self) -> tuple[float, float]:
        return math.log(self.beta / (1.0 - self.alpha)), math.log((1.0 - self.beta) / self.alpha)

    def llr(self, counts: dict[str, int]) -> float:
        """The generalised log-likelihood ratio of H1 against H0 after these pairs (0 before any)."""
        return _llr(self, tuple(five(counts)))

    def decision(self, llr: float) -> str:
        lower, upper = self.bounds
        return "H1" if llr >= upper else "H0" if llr <= lower else "inconclusive"


@functools.lru_cache(maxsize=4096)
def _llr(sprt: SPRT, counts: tuple[float, ...]) -> float:
    # Cached: a match asks after every game, and the pairs change every second one.
    if not sum(counts):
        return 0.0
    regularized = [n if n > 0 else REGULARIZE for n in counts]
    total = sum(regularized)
    frequencies = [n / total for n in regularized]
    if sprt.model == "normalized":
        p0, p1 = (mle_t_value(frequencies, 0.5, math.sqrt(2.0) * elo / NELO_PER_T) for elo in (sprt.elo0, sprt.elo1))
    else:
        p0, p1 = (mle_expected(frequencies, 1.0 / (1.0 + 10.0 ** (-elo / 400.0))) for elo in (sprt.elo0, sprt.elo1))
    return total * sum(f * math.log(b / a) for f, a, b in zip(frequencies, p0, p1))


__all__ = [
    "PAIR_SCORES",
    "PRIOR",
    "SCORES",
    "SPRT",
    "elo_of_score",
    "elo_text",
    "five",
    "game_points",
    "mle_expected",
    "mle_t_value",
    "moments",
    "pentanomial",
    "secular",
    "summary",
]
