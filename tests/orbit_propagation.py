"""The independent propagation the orbit tests compare against: inertial two-body + J2 motion of
k satellites by scipy's DOP853 (no satform dynamics involved)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from satform.frames import MU_EARTH, j2_acceleration


def j2_propagate(states: np.ndarray, t_eval: np.ndarray, *, j2: bool = True, extra: np.ndarray | None = None,
                 rtol: float = 1e-12, atol: float = 1e-7) -> np.ndarray:
    """States (T, k, 6) at ``t_eval`` (s, from 0) of states (k, 6) = [r (m), v (m/s)] inertial;
    ``extra`` (k, 3): a constant acceleration added to each (m/s²)."""
    y0 = np.asarray(states, dtype=float)
    k = y0.shape[0]

    def rhs(_, y):
        y = y.reshape(k, 6)
        r = y[:, :3]
        a = -MU_EARTH * r / np.linalg.norm(r, axis=1, keepdims=True) ** 3
        if j2:
            a = a + j2_acceleration(r)
        if extra is not None:
            a = a + extra
        return np.concatenate([y[:, 3:], a], axis=1).ravel()
    t = np.asarray(t_eval, dtype=float)
    sol = solve_ivp(rhs, (0.0, float(t[-1])), y0.ravel(), method="DOP853", rtol=rtol, atol=atol, t_eval=t)
    if sol.status != 0:
        raise RuntimeError(sol.message)
    return sol.y.T.reshape(len(t), k, 6)


def mean_roe_of_pair(y: np.ndarray) -> tuple:
    """The chief's mean elements and the deputy's mean ROE (6,) of inertial states (2, 6) =
    [chief, deputy] (satform's Brouwer–Lyddane map: what the propagations are compared in)."""
    from satform.orbits import Elements, cartesian_to_elements, osculating_to_mean, roe_from_elements
    mean = osculating_to_mean(cartesian_to_elements(y[:, :3], y[:, 3:]))
    chief, deputy = Elements(*(x[0] for x in mean)), Elements(*(x[1] for x in mean))
    return chief, np.array(roe_from_elements(chief, deputy))
