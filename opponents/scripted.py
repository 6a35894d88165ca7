"""scripted: the paper's opponent (rules §11). It flies a timed programme of
manoeuvres with noise on its controls, and turns onto its enemy whenever the
enemy comes near its nose: within ``engage_deg`` of it and ``engage_range``
metres, by default the reach of its threat zone (the game's D_max, rules §4).

Why a range: an opponent that engages at any distance starts the training
scene (Table 4) with its nose on red, and then no red can ever hold it in its
zone without being held in return (``benchmarks/training_scene.py``), whereas
the paper's red wins 82% of these games. ``engage_range=inf`` gives that
opponent back.

Each game keeps its own programme clock and noise generator, so game g of a
batch flies exactly what a single game with g's seed flies.
"""

import math

import numpy as np

from duel.sim.physics import DPHI, DT, clip, jit
from duel.sim.rules import DEFAULT_RULES
from duel.steer import Q_M, THETA, X_T, Y_T, Z_T, D, V, aim, pitch_to, speed_to

# (seconds, speed m/s, pitch deg, turn rate deg/s); the programme repeats.
PROGRAMME = [[20, 80, 0, 0], [15, 90, 5, 8], [20, 90, 0, 0], [15, 80, -5, -8], [10, 100, 0, 12]]
NOISE_BLOCK = 256  # a game's noise is drawn this many steps at a time: one generator call per 25 s of flight


@jit
def fly(obs, clock, noise, programme, engage, engage_range, out):
    """Every game's action: engage an enemy near the nose, else fly the programme's leg; add the noise."""
    period = programme[:, 0].sum()
    for g in range(obs.shape[0]):
        o, t, leg = obs[g], clock[g] % period, 0
        while leg < programme.shape[0] - 1 and t >= programme[leg, 0]:
            t -= programme[leg, 0]
            leg += 1
        _, speed, pitch_deg, turn_deg_s = programme[leg]
        if o[Q_M] < engage and o[D] < engage_range:
            a_theta, a_phi = aim(o, float(o[X_T]), float(o[Y_T]), float(o[Z_T]))
        else:
            a_theta, a_phi = pitch_to(float(o[THETA]), math.radians(pitch_deg)), math.radians(turn_deg_s) * DT / DPHI
        out[g, 0] = clip(speed_to(float(o[V]), speed) + noise[g, 0], -1.0, 1.0)
        out[g, 1] = clip(a_theta + noise[g, 1], -1.0, 1.0)
        out[g, 2] = clip(a_phi + noise[g, 2], -1.0, 1.0)
    return out


class Scripted:
    """Timed manoeuvre programme plus control noise; engages an enemy near its nose."""

    def __init__(
        self,
        programme=PROGRAMME,
        noise: float = 0.1,
        engage_deg: float = 30.0,
        engage_range: float | None = None,
        seed=None,
    ):
        self.programme = np.array([tuple(map(float, leg)) for leg in programme]).reshape(-1, 4)
        if not len(self.programme) or (self.programme[:, 0] <= 0).any():
            raise ValueError("programme: legs of [seconds > 0, speed, pitch_deg, turn_deg_s]")
        self.noise = noise  # std of the Gaussian added to each control
        self.engage = math.radians(engage_deg)  # enemy this close to the nose: go for it
        self.engage_range = engage_range  # None: the zone's reach in the game's rules
        self.reset(None, seed)

    def reset(self, side, seed):
        self._games(1, seed)
        self.reset_games([0], [seed])

    def reset_games(self, games, seeds):
        if len(games) and max(games) >= len(self.clock):  # more games than so far: new rows, the others kept
            self._grow(max(games) + 1)
        for g, seed in zip(games, seeds):
            self.rngs[g], self.clock[g], self.drawn[g] = np.random.default_rng(seed), 0.0, NOISE_BLOCK

    def act(self, obs, info):
        return self.act_batch(np.asarray(obs)[None], info)[0]

    def act_batch(self, obs, info):
        if len(obs) != len(self.clock):  # a batch nobody reset: seeded from the last seed given
            self._games(len(obs), self.seed)
        self.clock += DT
        for g in np.flatnonzero(self.drawn == NOISE_BLOCK):
            self.noise_block[g], self.drawn[g] = self.rngs[g].normal(0.0, self.noise, (NOISE_BLOCK, 3)), 0
        noise = self.noise_block[np.arange(len(obs)), self.drawn]
        self.drawn += 1
        out = np.empty((len(obs), 3))
        reach = self.engage_range if self.engage_range is not None else (info.get("rules") or DEFAULT_RULES).d_max
        return fly(np.asarray(obs), self.clock, noise, self.programme, self.engage, float(reach), out)

    def _grow(self, k):
        extra = k - len(self.clock)
        self.rngs += [np.random.default_rng() for _ in range(extra)]  # reset_games seeds them next
        self.clock, self.drawn = np.append(self.clock, np.zeros(extra)), np.append(self.drawn, [NOISE_BLOCK] * extra)
        self.noise_block = np.concatenate([self.noise_block, np.empty((extra, NOISE_BLOCK, 3))])

    def _games(self, k, seed):
        self.seed = seed
        seeds = np.random.SeedSequence(seed).spawn(k) if seed is not None else [None] * k
        self.rngs = [np.random.default_rng(s) for s in seeds]
        self.clock, self.drawn = np.zeros(k), np.full(k, NOISE_BLOCK)
        self.noise_block = np.empty((k, NOISE_BLOCK, 3))
