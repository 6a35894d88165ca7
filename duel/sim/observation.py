"""What each side sees and is: the eq. 8 observation and the rules §2 state, laid out once.

Light on purpose (no numba): the helpers of :mod:`duel.steer` and the agents index
observations with these names, ``obs[..., D]``, wherever they run.
"""

SIDES = ("red", "blue")
STATE_FIELDS = ("x", "y", "z", "v", "theta", "phi")
OBS_FIELDS = ("x_m", "y_m", "z_m", "x_t", "y_t", "z_t", "v", "v_t", "theta", "phi", "d", "q_m", "q_t")
"""The eq. 8 observation, rules §5 order; SI units (m, m/s, rad)."""
OBS_SIZE = len(OBS_FIELDS)
X_M, Y_M, Z_M, X_T, Y_T, Z_T, V, V_T, THETA, PHI, D, Q_M, Q_T = range(OBS_SIZE)
"""Where each of :data:`OBS_FIELDS` sits: ``obs[..., D]`` is the distance, ``obs[..., Q_M]`` our off-nose angle."""
META_STATE_INDEX = (X_M, Y_M, Z_M, V, THETA, PHI, D, Q_M, Q_T)
"""Where the eq. 6 meta-policy 9-vector sits inside the 13-vector."""
