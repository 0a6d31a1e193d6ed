"""Impulsive reconfiguration in mean relative orbit elements: a minimum-fuel multi-impulse plan
from the state-transition matrix, regular at e = 0 (where classical-element planners such as
Basilisk's ``spacecraftReconfig`` are singular); an exactly equatorial chief has no node for δi_y.

Given the deputy's mean ROE δα₀ now, burn slots t_1 … t_K (s from now) and a target δα* to be
reached at t_f, the final ROE are, to first order in the impulses,

    δα(t_f) = F(δα₀, t_f) + Σ_k Φ(t_f, t_k) Γ(t_k) Δv_k

with F the secular J2 map (:func:`satform.orbits.stm.roe_propagate`, nonlinear), Φ its Jacobian
about the coasting ROE and Γ the impulse matrix at the coasting deputy's mean elements
(:mod:`satform.orbits.stm`). The plan minimises Σ_k ‖Δv_k‖₁ (RTN components) subject to
δα(t_f) = δα* and |Δv_k,j| ≤ ``max_dv_m_s`` — a linear programme (scipy's HiGHS). Rows are
scaled by a (metres). When the bounds make the target unreachable by t_f, the plan is the
bounded least-squares one (scipy's ``lsq_linear``) and ``reached`` is False.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, lsq_linear

from ..frames import J2_EARTH, MU_EARTH, R_EARTH
from .elements import Elements, _as_elements
from .relative import ROE
from .stm import roe_impulse_matrix, roe_propagate, roe_stm

__all__ = ["ImpulsePlan", "plan_impulses", "predicted_roe"]


@dataclass(frozen=True)
class ImpulsePlan:
    """Burn times (s from the plan's start, (K,)), Δv (K, 3) m/s in RTN, the final ROE it
    predicts, the target, and whether the target is reached within the bounds."""

    times_s: np.ndarray
    dv_rtn_m_s: np.ndarray
    t_final_s: float
    predicted_final: np.ndarray
    target: np.ndarray
    reached: bool

    @property
    def delta_v_m_s(self) -> float:
        """Σ_k ‖Δv_k‖₂ (m/s)."""
        return float(np.linalg.norm(self.dv_rtn_m_s, axis=-1).sum())


def _columns(chief_mean: Elements, roe0: np.ndarray, t: float, t_final: float, kw) -> np.ndarray:
    """Φ(t_f, t) Γ(t) (6, 3) about the coasting ROE."""
    chief_t, roe_t = roe_propagate(chief_mean, ROE(*roe0), t, **kw)
    return roe_stm(chief_t, t_final - t, roe=roe_t, **kw) @ roe_impulse_matrix(chief_t, roe_t, kw["mu"])


def predicted_roe(chief_mean: Elements, roe0, times_s, dv_rtn_m_s, t_final_s: float, *, j2: float = J2_EARTH,
                  r_e: float = R_EARTH, mu: float = MU_EARTH) -> np.ndarray:
    """δα(t_f) (6,) of the linear model for the given burns (module docstring)."""
    kw = {"j2": j2, "r_e": r_e, "mu": mu}
    roe0 = np.asarray(roe0, dtype=float)
    final = np.array(roe_propagate(chief_mean, ROE(*roe0), t_final_s, **kw)[1])
    for t, dv in zip(times_s, dv_rtn_m_s):
        final = final + _columns(chief_mean, roe0, float(t), t_final_s, kw) @ dv
    return final


def plan_impulses(chief_mean: Elements, roe0, target, times_s, t_final_s: float, *, max_dv_m_s: float = np.inf,
                  j2: float = J2_EARTH, r_e: float = R_EARTH, mu: float = MU_EARTH) -> ImpulsePlan:
    """The minimum-fuel plan from mean ROE ``roe0`` to ``target`` at ``t_final_s`` with burns at
    ``times_s`` (s from now, each ≤ t_final_s), each RTN component within ±``max_dv_m_s``."""
    times = np.asarray(times_s, dtype=float)
    if not (np.isfinite(t_final_s) and t_final_s > 0):
        raise ValueError(f"t_final_s: must be a finite time > 0 (s), got {t_final_s}")
    if times.ndim != 1 or len(times) == 0 or not np.all(np.isfinite(times)):
        raise ValueError("times_s: give at least one finite burn time")
    if np.any(times < 0) or np.any(times > t_final_s):
        raise ValueError("times_s: burns must lie within [0, t_final_s]")
    if not max_dv_m_s > 0:  # NaN too
        raise ValueError(f"max_dv_m_s: must be > 0 (m/s), got {max_dv_m_s}")
    kw = {"j2": j2, "r_e": r_e, "mu": mu}
    chief_mean = _as_elements(chief_mean)
    roe0, target = _six(roe0, "roe0"), _six(target, "target")
    a = float(chief_mean.a_m)
    free = np.array(roe_propagate(chief_mean, ROE(*roe0), t_final_s, **kw)[1])
    M = a * np.concatenate([_columns(chief_mean, roe0, float(t), t_final_s, kw) for t in times], axis=1)  # (6, 3K)
    rhs = a * (target - free)
    dv, reached = _min_fuel(M, rhs, max_dv_m_s)
    dv = dv.reshape(len(times), 3)
    return ImpulsePlan(times, dv, float(t_final_s), free + (M @ dv.ravel()) / a, target, reached)


def _six(x, key: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (6,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{key}: give the six ROE (δa, δλ, δe_x, δe_y, δi_x, δi_y), finite, got {x}")
    return a


def _min_fuel(M: np.ndarray, rhs: np.ndarray, bound: float) -> tuple[np.ndarray, bool]:
    """min ‖x‖₁ s.t. M x = rhs, |x| ≤ bound (x = p − q, p, q ≥ 0); else bounded least squares."""
    k = M.shape[1]
    res = linprog(np.ones(2 * k), A_eq=np.hstack([M, -M]), b_eq=rhs,
                  bounds=[(0.0, None if np.isinf(bound) else bound)] * (2 * k), method="highs")
    if res.status == 0:
        return res.x[:k] - res.x[k:], True
    fit = lsq_linear(M, rhs, bounds=(-bound, bound) if np.isfinite(bound) else (-np.inf, np.inf))
    return fit.x, False
