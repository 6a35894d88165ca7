"""The two array backends every rule is written against.

Each rule in `physics`, `geometry` and `rules` is written once, against a small
namespace ``xp``. With :data:`ARRAY` the arguments are numpy arrays (n games at
once, the batch env); with :data:`SCALAR` they are Python floats (one game, the
PettingZoo env, where numpy's per-call overhead would cost more than the maths).
Both backends therefore run the very same lines of every rule.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np


def _clip_scalar(a: float, lo: float, hi: float) -> float:
    return lo if a < lo else hi if a > hi else a


def _where_scalar(cond, a, b):
    return a if cond else b


def _clip_array(a, lo, hi):
    # np.minimum(np.maximum(...)) is several times faster than np.clip on small arrays.
    return np.minimum(np.maximum(a, lo), hi)


SCALAR = SimpleNamespace(
    cos=math.cos,
    sin=math.sin,
    sqrt=math.sqrt,
    acos=math.acos,
    clip=_clip_scalar,
    maximum=max,
    where=_where_scalar,
)

ARRAY = SimpleNamespace(
    cos=np.cos,
    sin=np.sin,
    sqrt=np.sqrt,
    acos=np.arccos,
    clip=_clip_array,
    maximum=np.maximum,
    where=np.where,
)
