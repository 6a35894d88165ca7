"""Aircraft kinematics: paper eq. 4 with the Table 2 limits (rules §2).

State of one aircraft: position (x, y, z) in metres (X north, Y up, Z east),
speed v in m/s, pitch theta and heading phi in radians. An action
(a_v, a_theta, a_phi) in [-1, 1]^3 changes v, theta and phi by at most
:data:`DV`, :data:`DTHETA`, :data:`DPHI` per step of :data:`DT` seconds.

The functions work on plain floats and are compiled with numba, so that the
batch core can loop over thousands of games at machine speed while calling
exactly these lines; called from Python they behave as ordinary functions.
"""

from __future__ import annotations

import math
import sys

DT = 0.1
"""Seconds per step (paper §4, Table 2)."""
DV = 10.0
"""Largest speed change per step, m/s (Table 2)."""
DTHETA = math.radians(4.0)
"""Largest pitch change per step (Table 2)."""
DPHI = math.radians(10.0)
"""Largest heading change per step (Table 2)."""
V_MIN = 40.0
"""Stall floor, m/s (testbed choice, rules §2; the paper gives none)."""
V_MAX = 200.0
"""Speed cap, m/s (Table 2)."""
THETA_MAX_DEG = 60.0
"""Pitch limit, both ways, in degrees (testbed choice, rules §2)."""
THETA_MAX = math.radians(THETA_MAX_DEG)


class Kernel:
    """A function compiled by numba on its first call, from Python or from another kernel.

    Importing numba takes most of a second; deferring it to the first call lets the commands that play no
    game (``duel --help``, ``duel standings``) start at once while every rule keeps one home. The compiled
    code is numba's own ``njit``: IEEE arithmetic (no fastmath), so results are bit-stable.
    """

    def __init__(self, function, parallel: bool = False):
        self.py_func, self.parallel, self._compiled = function, parallel, None
        self.__name__, self.__qualname__, self.__doc__ = function.__name__, function.__qualname__, function.__doc__
        self.__module__, self.__wrapped__ = function.__module__, function
        if "numba" in sys.modules:  # a numba function of someone else's, compiled first, may name this one
            _let_numba_see_kernels()

    @property
    def compiled(self):
        """numba's dispatcher for this function."""
        if self._compiled is None:
            from numba import njit

            _let_numba_see_kernels()
            self._compiled = njit(cache=True, nogil=True, parallel=self.parallel)(self.py_func)
        return self._compiled

    def __call__(self, *args):
        compiled = self._compiled
        return (compiled if compiled is not None else self.compiled)(*args)

    def __repr__(self) -> str:
        return f"<duel kernel {self.__module__}.{self.__qualname__}>"


def _let_numba_see_kernels() -> None:
    """A kernel named inside another compiled function is typed as its dispatcher (numba's extension API),
    so kernels call kernels as numba functions do, wherever they were defined."""
    from numba.core import types
    from numba.extending import typeof_impl

    if Kernel not in typeof_impl.registry:
        typeof_impl.register(Kernel)(lambda kernel, _context: types.Dispatcher(kernel.compiled))


def jit(function=None, *, parallel: bool = False):
    """``@jit`` or ``@jit(parallel=True)``: compile ``function`` with numba when first called (:class:`Kernel`).
    The shipped opponents' loops are written so; a plug-in may do the same and call :mod:`duel.steer` in them."""
    if function is None:
        return lambda f: Kernel(f, parallel)
    return Kernel(function, parallel)


@jit
def clip(a, lo, hi):
    return lo if a < lo else hi if a > hi else a


@jit
def wrap_angle(phi):
    """Wrap any angle to (-pi, pi]; pi itself stays pi."""
    return math.pi - (math.pi - phi) % (2.0 * math.pi)


@jit
def direction(theta, phi):
    """Unit velocity vector (ux, uy, uz) for pitch theta and heading phi: the factors of eq. 4."""
    sin_theta = math.sin(theta)
    # |theta| <= THETA_MAX < 90 deg keeps cos(theta) > 0, and a sqrt is far cheaper than a cos.
    cos_theta = math.sqrt(1.0 - sin_theta * sin_theta)
    return cos_theta * math.cos(phi), sin_theta, cos_theta * math.sin(phi)


@jit
def advance(x, y, z, v, theta, phi, a_v, a_theta, a_phi):
    """One step of eq. 4: the new (x, y, z, v, theta, phi) followed by the unit velocity (ux, uy, uz).

    Semi-implicit, as eq. 4 writes it: the controls change v, theta, phi first
    (clipped to Table 2's limits, heading wrapped to (-pi, pi]), and the
    position moves with the new values. Actions are clipped to [-1, 1]; they
    must be finite (the faces check).
    """
    v = clip(v + DV * clip(a_v, -1.0, 1.0), V_MIN, V_MAX)
    theta = clip(theta + DTHETA * clip(a_theta, -1.0, 1.0), -THETA_MAX, THETA_MAX)
    phi += DPHI * clip(a_phi, -1.0, 1.0)
    # One step turns at most 10 degrees, so one correction wraps; a modulo costs more.
    if phi > math.pi:
        phi -= 2.0 * math.pi
    elif phi <= -math.pi:
        phi += 2.0 * math.pi
    ux, uy, uz = direction(theta, phi)
    step = v * DT
    return x + step * ux, y + step * uy, z + step * uz, v, theta, phi, ux, uy, uz
