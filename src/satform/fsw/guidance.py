"""Guidance components: what every satellite should be doing (its desired states).

* ``virtual_structure`` — seed A: a virtual rigid body that can stretch, with formation
  feedback (eqs. 8, 12, 15–17), gives every satellite its desired state and derivatives
  (eqs. 6–7). Continuous flight software integrates its 19-number state with the plant;
  sampled flight software advances it over each period with the formation error held (LSODA:
  the damping K_Fv E² is stiff, §4.4).
* ``attitude_targets`` — a fixed desired attitude per satellite (``desired_mrp``, ω^d = 0),
  relative to the inertial reference frame (seed B §7, MRP feedback).
* ``stations`` — a fixed desired position per satellite (``station_m``, at rest in the reference
  frame), with an optional schedule of moves (formation keeping and reconfiguration).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, ClassVar, Literal

import numpy as np
from pydantic import Field, field_validator

from ..attitude import (
    mrp_from_quat,
    mrp_subtract,
    quat_angle,
    quat_error,
    quat_from_mrp,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
)
from ..components.registry import Component, FigureSpec, Var, register
from ..components.spec import Gain, Quat, ScenarioWarning, Strict, Vec3, as_matrix, check_gain, unit_quaternion
from ..control.tracking import error_quaternion
from ..control import swarm_laws
from ..control.tracking_kernel import formation_error_terms, rows, sum_formations
from ..sim.threads import over_satellites
from ..control.virtual_structure import (
    VS_STATE_SIZE,
    FormationGeometry,
    VSGains,
    VSGoal,
    VSState,
    desired_accelerations,
    desired_states,
    formation_error,
    target_states,
    vs_derivative,
)
from ..control.attitude_sync import settling_time
from .signals import Reference, attitude_quaternion

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["Guidance", "VirtualStructureGuidance", "AttitudeTargets", "Stations", "SETTLING_THRESHOLD_MRP"]

SETTLING_THRESHOLD_MRP = 0.01  # DESIGN A.4: |σ ⊖ σ^d| band


class Guidance(Component):
    """Base of the guidance components: ``reference(t, nav, state) -> Reference``."""

    role: ClassVar[str] = "guidance"
    continuous_size: int = 0

    def initial_state(self):
        return None

    def normalize_state(self, x):
        return x

    def advance(self, state, reference: Reference, dt: float):
        return state


# =============================================================================== virtual structure
class VSStateSpec(Strict):
    """A virtual-structure state (seed A Tables 1–2)."""

    position_m: Vec3 = [0.0, 0.0, 0.0]
    velocity_m_s: Vec3 = [0.0, 0.0, 0.0]
    attitude_quat: Quat = [0.0, 0.0, 0.0, 1.0]
    angular_velocity_rad_s: Vec3 = [0.0, 0.0, 0.0]
    expansion: Vec3 = [1.0, 1.0, 1.0]
    expansion_rate: Vec3 = [0.0, 0.0, 0.0]

    @field_validator("attitude_quat")
    @classmethod
    def _unit(cls, q, info):
        return unit_quaternion(q, info.field_name)

    def state(self) -> np.ndarray:
        """The (19,) state array."""
        return VSState(np.array(self.position_m), np.array(self.velocity_m_s), np.array(self.attitude_quat),
                       np.array(self.angular_velocity_rad_s), np.array(self.expansion),
                       np.array(self.expansion_rate)).pack()


class VSGainsSpec(Strict):
    """Seed A Table 4; gains are numbers (× I), 3 numbers (diagonal) or 3×3 matrices."""

    K_r: Gain = 0.03
    K_v: Gain = 0.25
    K_Fv: Gain = 0.32
    k_q: float = Field(0.05, ge=0)
    K_omega: Gain = 0.01
    K_Fomega: Gain = 0.02
    K_xi: Gain = 0.03
    K_xidot: Gain = 0.25
    K_Fxi: Gain = 0.01
    k_p: float = Field(0.0, ge=0)
    k_a: float = Field(0.0, ge=0)
    k_e: float = Field(0.0, ge=0)
    mass: float = Field(1.0, gt=0)
    inertia: Gain = 1.0

    _g = field_validator("K_r", "K_v", "K_Fv", "K_omega", "K_Fomega", "K_xi", "K_xidot", "K_Fxi",
                         "inertia")(check_gain)

    def gains(self, key: str) -> VSGains:
        m = {k: as_matrix(getattr(self, k), f"{key}.{k}")
             for k in ("K_r", "K_v", "K_Fv", "K_omega", "K_Fomega", "K_xi", "K_xidot", "K_Fxi")}
        return VSGains(**m, k_q=self.k_q, k_p=self.k_p, k_a=self.k_a, k_e=self.k_e, m_F=self.mass,
                       J_F=as_matrix(self.inertia, f"{key}.inertia"))


class VirtualStructureSpec(Strict):
    """Seed A's virtual structure: its initial and goal states, its gains (Table 4), the
    centripetal feed-forward (false: eq. 7 as printed) and whether to also fly the mission in
    deep space for comparison (Fig. 5). Each satellite gives its place in it (``offset_m``,
    ``offset_attitude_quat``) and may give its start as ``initial_offset_m`` in the initial VS."""

    type: Literal["virtual_structure"]
    initial: VSStateSpec = VSStateSpec()
    goal: VSStateSpec = VSStateSpec()
    gains: VSGainsSpec = VSGainsSpec()
    centripetal_feedforward: bool = True
    compare_deep_space: bool = False


_VS_RECORDS = {
    "desired_position": Var(("sat", "axis"), "m", "desired position from the virtual structure"),
    "desired_velocity": Var(("sat", "axis"), "m/s", "desired velocity from the virtual structure"),
    "desired_attitude": Var(("sat", "quat"), "1", "desired attitude"),
    "vs_position": Var(("axis",), "m", "virtual-structure centre"),
    "vs_velocity": Var(("axis",), "m/s", "virtual-structure velocity"),
    "vs_attitude": Var(("quat",), "1", "virtual-structure attitude q_F"),
    "vs_angular_velocity": Var(("axis",), "rad/s", "virtual-structure rate, F axes"),
    "vs_expansion": Var(("axis",), "1", "expansion ratios xi"),
    "vs_expansion_rate": Var(("axis",), "1/s", "expansion-ratio rates"),
    "formation_error": Var((), "1", "formation error E (seed A eqs. 15-17)"),
    "gamma_v": Var((), "1/s", "formation-feedback damping Gamma_v (first diagonal element)"),
    "gamma_omega": Var((), "1/s", "formation-feedback damping Gamma_omega"),
    "gamma_xi": Var((), "1/s", "formation-feedback damping Gamma_xi"),
}
_TARGET_RECORDS = {
    "target_position": Var(("sat", "axis"), "m", "end position of each satellite at the goal"),
    "target_attitude": Var(("sat", "quat"), "1", "end attitude of each satellite at the goal"),
}
_VS = "satform.plots.virtual_structure"


@register
class VirtualStructureGuidance(Guidance):
    """Seed A's virtual structure with formation feedback (see the module docstring).

    The formation error E (eqs. 15–17) compares each satellite's navigation state with its
    desired state, the rates in body axes as the torque law does (:func:`desired_rate_in_body`).
    """

    type_name: ClassVar[str] = "virtual_structure"
    Spec: ClassVar[type] = VirtualStructureSpec
    records: ClassVar[dict[str, Var]] = _VS_RECORDS
    static_records: ClassVar[dict[str, Var]] = _TARGET_RECORDS
    satellite_keys: ClassVar[tuple[str, ...]] = ("offset_m", "initial_offset_m", "offset_attitude_quat")
    continuous_ok: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = frozenset({"vs_continuous"})  # continuous only (sim.vs_kernel)
    figures: ClassVar[tuple[FigureSpec, ...]] = (
        FigureSpec("fig1_paths_3d.png", (("position", "vs_position"),), f"{_VS}:_fig1_paths_3d"),
        FigureSpec("fig2_sat1_quaternion.png", (("attitude", "vs_position"),), f"{_VS}:_fig2_sat1_quaternion"),
        FigureSpec("formation_feedback.png", (("formation_error",),), f"{_VS}:_fig_formation_feedback"),
        FigureSpec("tracking_errors.png", (("position", "desired_position"), ("attitude", "desired_attitude")),
                   f"{_VS}:_fig_tracking_errors"),
        FigureSpec("fig5_paths_fixed_vs_rotating.png", (("position",),), f"{_VS}:_fig5_paths_fixed_vs_rotating",
                   needs_comparison=True),
        FigureSpec("fig6_sat1_quaternion_orbit.png", (("attitude",),), f"{_VS}:_fig6_sat1_quaternion_orbit",
                   needs_comparison=True),
    )

    def __init__(self, *, gains: VSGains, goal: VSGoal, geometry: FormationGeometry, initial: np.ndarray,
                 design, centripetal: bool = True, sampled: bool = False, compare_deep_space: bool = False,
                 vs_rtol: float = 1e-8, vs_atol: float = 1e-10):
        self.gains, self.goal, self.geometry, self.initial = gains, goal, geometry, np.asarray(initial, dtype=float)
        self.design, self.centripetal, self.sampled = design, centripetal, sampled
        self.compare_deep_space = compare_deep_space
        self.continuous_size = 0 if sampled else VS_STATE_SIZE
        self.vs_rtol, self.vs_atol = vs_rtol, vs_atol
        self.n_vs_evaluations = 0
        self._cache: dict = {}

    @classmethod
    def build(cls, spec: VirtualStructureSpec, context) -> "VirtualStructureGuidance":
        offsets = context.per_satellite("offset_m", required=True,
                                        why="each satellite needs its place in the virtual structure "
                                            "(offset_m, m, VS frame)")
        attitude_offsets = context.per_satellite("offset_attitude_quat", default=[0.0, 0.0, 0.0, 1.0])
        geometry = FormationGeometry(np.array(offsets, dtype=float), attitude_offset=np.array(attitude_offsets))
        goal = VSGoal(*VSState.unpack(spec.goal.state()))
        return cls(gains=spec.gains.gains(f"{context.key}.gains"), goal=goal, geometry=geometry,
                   initial=spec.initial.state(), design=context.design, centripetal=spec.centripetal_feedforward,
                   sampled=context.period_s is not None, compare_deep_space=spec.compare_deep_space)

    @staticmethod
    def initial_positions(spec: VirtualStructureSpec, initial_offsets: list) -> list:
        """Start positions (m, reference frame) of satellites that give ``initial_offset_m``:
        ``s_F + R(q_F) Ξ s`` in the initial VS (None for the others)."""
        x = VSState.unpack(spec.initial.state())
        return [None if s is None else x.position + quat_rotate(x.attitude, x.expansion * np.array(s))
                for s in initial_offsets]

    # ------------------------------------------------------------------ the guidance
    def initial_state(self) -> np.ndarray:
        return np.array(self.initial, dtype=float)

    def normalize_state(self, x: np.ndarray) -> np.ndarray:
        if x.shape[-1] != VS_STATE_SIZE:
            return x
        v = VSState.unpack(x)
        return v._replace(attitude=quat_normalize(v.attitude)).pack()

    def _memo(self, name: str, key_array: np.ndarray, compute):
        """``compute()`` or its last result when ``key_array`` (the VS state it depends on) is
        unchanged: a VS at rest (a swarm's) then costs nothing per cycle."""
        key = np.ascontiguousarray(key_array).tobytes()
        hit = self._cache.get(name)
        if hit is None or hit[0] != key:
            hit = self._cache[name] = (key, compute())
        return hit[1]

    def reference(self, t: float, nav, vs: np.ndarray) -> Reference:
        q = attitude_quaternion(nav.attitude)
        desired = self._memo("desired", vs, lambda: desired_states(vs, self.geometry))  # seed A eq. 6
        E = self._formation_error(t, nav, q, desired)  # eqs. 15–17
        vs_dot, fb = self._vs_law(vs, E, nav.position.shape[-2])  # seed A eqs. 8, 12
        acc = self._memo("acc", np.concatenate([vs, vs_dot], axis=-1), lambda: desired_accelerations(
            vs, vs_dot, self.geometry, centripetal=self.centripetal))  # seed A eq. 7
        return Reference(desired, acc, state_dot=vs_dot, extras={"E": E, "feedback": fb, "vs": vs})

    def _vs_law(self, vs: np.ndarray, E: np.ndarray, n_satellites: int):
        """vs_derivative (seed A eqs. 8, 12); its compiled twin (the same numbers) in a large
        swarm, where numpy's cost per call on a 19-vector is a share of the cycle."""
        from ..sim.vs_kernel import _vs_derivative, vs_derivative_compiled, vs_law_arrays
        if not swarm_laws.use_compiled(n_satellites, "VS law", _vs_derivative):
            return vs_derivative(vs, E, self.gains, self.goal)
        if getattr(self, "_law_arrays", None) is None:
            self._law_arrays = vs_law_arrays(self.gains, self.goal)
        return vs_derivative_compiled(vs, E, self._law_arrays)

    def _formation_error(self, t: float, nav, q: np.ndarray, desired) -> np.ndarray:
        """E (seed A eqs. 15–17) of the navigation state against the desired states, (…); the
        compiled law for a large swarm (:mod:`satform.control.swarm_laws`)."""
        shape = nav.position.shape
        if not swarm_laws.use_compiled(shape[-2], "formation error", formation_error_terms):
            return formation_error(nav.position, nav.velocity, q, self.design.relative_rate(nav, q, t),
                                   desired._replace(angular_velocity=desired_rate_in_body(q, desired)))
        w_frame = self.design.frame_rate_at(t)
        q_shape = shape[:-1] + (4,)
        E = np.empty(int(np.prod(shape[:-2])))
        terms = np.empty(E.size * shape[-2])
        over_satellites(formation_error_terms, terms.size, rows(nav.position, shape), rows(nav.velocity, shape),
                        rows(q, q_shape), rows(nav.angular_velocity, shape), rows(desired.position, shape),
                        rows(desired.velocity, shape), rows(desired.attitude, q_shape),
                        rows(desired.angular_velocity, shape), w_frame is not None,
                        np.zeros(3) if w_frame is None else np.asarray(w_frame, dtype=float), terms)
        sum_formations(shape[-2], terms, E)
        return E.reshape(shape[:-2])

    def advance(self, vs: np.ndarray, reference: Reference, dt: float) -> np.ndarray:
        """The VS over one period with E held (LSODA: the damping K_Fv E² is stiff, §4.4)."""
        E = reference.extras["E"]
        shape = vs.shape
        if not np.any(reference.state_dot):
            return vs  # at rest at its goal: with E held the VS ODE is autonomous, so it stays

        def rhs(_t, y):
            self.n_vs_evaluations += 1
            return vs_derivative(y.reshape(shape), E, self.gains, self.goal)[0].ravel()

        from scipy.integrate import solve_ivp
        sol = solve_ivp(rhs, (0.0, dt), vs.ravel(), method="LSODA", rtol=self.vs_rtol, atol=self.vs_atol)
        return self.normalize_state(sol.y[:, -1].reshape(shape))

    # ------------------------------------------------------------------ telemetry
    def record(self, t, truth, signals, memory, held) -> dict:
        ref = signals.reference
        x = VSState.unpack(ref.extras["vs"])
        fb = ref.extras["feedback"]
        out = {
            "desired_position": ref.desired.position, "desired_velocity": ref.desired.velocity,
            "desired_attitude": ref.desired.attitude,
            "vs_position": x.position, "vs_velocity": x.velocity, "vs_attitude": x.attitude,
            "vs_angular_velocity": x.angular_velocity, "vs_expansion": x.expansion,
            "vs_expansion_rate": x.expansion_rate, "formation_error": np.asarray(ref.extras["E"]),
            "gamma_v": fb.gamma_v[..., 0, 0], "gamma_omega": fb.gamma_omega[..., 0, 0],
            "gamma_xi": fb.gamma_xi[..., 0, 0],
        }
        return {k: np.array(v, dtype=float) for k, v in out.items()}

    def targets(self):
        return target_states(self.goal, self.geometry)

    def paper_rows(self, scenario, fsw) -> list[dict]:
        """Seed A's reported results beside the metric that measures each (the report's table)."""
        if getattr(fsw.actuator, "type_name", "") == "thrusters":
            return [
                {"quantity": "closest pair distance (m)", "paper": "SPHERES 5-6, > 0.60",
                 "metric": "min_pairwise_distance_m", "note": "contact at 0.22 m (two 0.22 m diameters)"},
                {"quantity": "closest pair", "paper": "[5, 6]", "metric": "min_pair"},
                {"quantity": "all reach the Table 6 positions (m)", "paper": '"without any error"',
                 "metric": "final_position_error_m"},
                {"quantity": "force per axis direction (N)", "paper": "≤ 0.2 (two 0.1 N thrusters)",
                 "metric": "max_force_per_axis_N"},
            ]
        if self.sampled:  # a swarm or another sampled formation: not one of seed A's stages
            return []
        rows = [{"quantity": "final position error (m)", "paper": "0 (formation of Table 2 reached)",
                 "metric": "final_position_error_m"},
                {"quantity": "final attitude error (rad)", "paper": "0 (q_F^d tracked)",
                 "metric": "final_attitude_error_rad"}]
        if scenario.reference_frame == "lvlh":
            rows.append({"quantity": "largest deviation from the deep-space paths (m)",
                         "paper": "slightly more deviation on the way (Fig. 5)",
                         "metric": "max_deviation_from_deep_space_m"})
        return rows

    def static(self) -> dict:
        target = self.targets()
        return {"target_position": target.position, "target_attitude": target.attitude}

    def metrics(self, ds: xr.Dataset, memory) -> dict:
        goal = self.goal
        m = {
            "vs_final_position_error_m": float(np.linalg.norm(ds.vs_position.values[-1] - goal.position)),
            "vs_final_attitude_error_rad": float(quat_angle(quat_error(ds.vs_attitude.values[-1], goal.attitude))),
            "vs_final_expansion_error": float(np.max(np.abs(ds.vs_expansion.values[-1] - goal.expansion))),
            "formation_error_final": float(ds.formation_error.values[-1]),
        } if "vs_position" in ds else {}
        if "desired_position" in ds:  # how well the satellites follow the moving formation, at the end
            gap = ds.position.values[-1] - ds.desired_position.values[-1]
            m["final_tracking_error_m"] = float(np.linalg.norm(gap, axis=-1).max())
        if self.sampled:
            m["vs_derivative_evaluations"] = int(self.n_vs_evaluations)
        return m


def desired_rate_in_body(q: np.ndarray, desired) -> np.ndarray:
    """ω^d_i in body axes, ``R(q_e) ω^d_i`` with ``q_e = q* ⊗ q^d`` (shortest rotation), (..., N, 3).

    Seed A eq. 13's torque law compares the body rate with the desired rate rotated from the
    desired axes D_i into the body axes (:func:`satform.control.tracking.tracking_torque`); the
    formation error E (eqs. 15–17) compares them the same way (the adopted reading of
    spec/seed-a §4.3: eqs. 15–17 as printed mix the two frames, which coincide only at the
    desired attitude).
    """
    R_e = quat_to_matrix(error_quaternion(q, desired.attitude))  # D axes → B axes
    return (R_e @ desired.angular_velocity[..., None])[..., 0]


# =============================================================================== attitude targets
class AttitudeTargetsSpec(Strict):
    """Each satellite's desired attitude ``desired_mrp`` (relative to the inertial reference
    frame), held fixed (ω^d = 0)."""

    type: Literal["attitude_targets"]


@register
class AttitudeTargets(Guidance):
    """Fixed desired attitudes σ^d (N, 3); records the true tracking errors σ ⊖ σ^d and ω − ω^d."""

    type_name: ClassVar[str] = "attitude_targets"
    Spec: ClassVar[type] = AttitudeTargetsSpec
    satellite_keys: ClassVar[tuple[str, ...]] = ("desired_mrp",)
    batchable: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = frozenset({"rigid_bodies", "attitude_sync"})
    continuous_ok: ClassVar[bool] = True
    records: ClassVar[dict[str, Var]] = {
        "mrp": Var(("sat", "axis"), "1", "attitude MRP (shadow set, norm <= 1)"),
        "tracking_error_mrp": Var(("sat", "axis"), "1", "sigma (-) sigma_d, true"),
        "tracking_error_rate": Var(("sat", "axis"), "rad/s", "omega - omega_d, true"),
    }
    static_records: ClassVar[dict[str, Var]] = {
        "desired_mrp": Var(("sat", "axis"), "1", "desired MRP"),
        "target_attitude": _TARGET_RECORDS["target_attitude"],
    }

    def __init__(self, desired_mrp: np.ndarray):
        self.desired_mrp = np.asarray(desired_mrp, dtype=float)
        self.desired_quat = quat_from_mrp(self.desired_mrp)

    @classmethod
    def build(cls, spec, context) -> "AttitudeTargets":
        if context.frame.rotating:
            raise ValueError(f"{context.key}: attitude targets are fixed in inertial space (ω^d = 0); "
                             "use reference_frame = 'inertial'")
        return cls(np.array(context.per_satellite("desired_mrp", required=True,
                                                  why="each satellite needs its desired attitude"), dtype=float))

    def reference(self, t, nav, state) -> Reference:
        return Reference(desired_mrp=self.desired_mrp)

    def truth_record(self, s) -> dict:
        """Functions of the true state only (also valid on states stacked over time)."""
        true_mrp = mrp_from_quat(s.quaternion())
        return {"mrp": true_mrp, "tracking_error_mrp": mrp_subtract(true_mrp, self.desired_mrp),
                "tracking_error_rate": s.angular_velocity.copy()}

    def record(self, t, truth, signals, memory, held) -> dict:
        return self.truth_record(truth)

    def static(self) -> dict:
        return {"desired_mrp": self.desired_mrp, "target_attitude": self.desired_quat}

    def metrics(self, ds: xr.Dataset, memory) -> dict:
        """``settling_time_s`` and ``final_tracking_error_mrp`` (DESIGN A.4, true σ ⊖ σ^d)."""
        if "tracking_error_mrp" not in ds:
            return {}
        err = np.linalg.norm(ds.tracking_error_mrp.values, axis=-1)  # (T, N)
        settle = settling_time(ds.time.values, err, SETTLING_THRESHOLD_MRP)
        return {"settling_time_s": None if settle is None or not np.isfinite(settle) else float(settle),
                "final_tracking_error_mrp": float(err[-1].max())}


# =============================================================================== stations
class StationMove(Strict):
    """From ``time_s`` on, satellite ``satellite`` (numbered from 1) keeps station at ``station_m``."""

    time_s: float = Field(ge=0)
    satellite: int = Field(ge=1)
    station_m: Vec3


class StationsSpec(Strict):
    """Each satellite keeps station at ``station_m`` (m, reference frame; default: where it
    starts), at rest in the reference frame; ``moves`` change stations at given times."""

    type: Literal["stations"]
    moves: list[StationMove] = Field(default_factory=list)


@register
class Stations(Guidance):
    """Fixed desired positions in the reference frame, changed by a schedule of moves."""

    type_name: ClassVar[str] = "stations"
    Spec: ClassVar[type] = StationsSpec
    satellite_keys: ClassVar[tuple[str, ...]] = ("station_m",)
    continuous_ok: ClassVar[bool] = True
    records: ClassVar[dict[str, Var]] = {
        "desired_position": _VS_RECORDS["desired_position"],
        "desired_velocity": _VS_RECORDS["desired_velocity"],
    }
    static_records: ClassVar[dict[str, Var]] = {"target_position": _TARGET_RECORDS["target_position"]}

    def __init__(self, stations: np.ndarray, moves: list[tuple[float, int, np.ndarray]] = ()):
        self.stations = np.asarray(stations, dtype=float)
        self.moves = sorted(moves, key=lambda m: m[0])

    @classmethod
    def build(cls, spec: StationsSpec, context) -> "Stations":
        given = context.per_satellite("station_m")
        start = context.initial.position
        stations = np.array([start[i] if g is None else g for i, g in enumerate(given)], dtype=float)
        moves = []
        for k, m in enumerate(spec.moves):
            if m.time_s >= context.duration_s:  # a shortened run: say so, do not refuse
                warnings.warn(f"{context.key}.moves.{k + 1}: at {m.time_s:g} s, after the end of the run "
                              f"(duration_s = {context.duration_s:g} s): it does not happen", ScenarioWarning)
            if m.satellite > context.n:
                raise ValueError(f"{context.key}.moves.{k + 1}.satellite: satellite {m.satellite} does not exist "
                                 f"(N = {context.n})")
            moves.append((m.time_s, m.satellite - 1, np.array(m.station_m, dtype=float)))
        return cls(stations, moves)

    def stations_at(self, t: float) -> np.ndarray:
        out = self.stations
        for time_s, i, position in self.moves:
            if t >= time_s:
                out = out.copy() if out is self.stations else out
                out[i] = position
        return out

    def reference(self, t, nav, state) -> Reference:
        from ..control.virtual_structure import DesiredAccelerations, DesiredStates
        p = self.stations_at(t)
        zero = np.zeros_like(p)
        identity = np.broadcast_to([0.0, 0.0, 0.0, 1.0], p.shape[:-1] + (4,))
        return Reference(DesiredStates(p, zero, identity, zero), DesiredAccelerations(zero, zero))

    def breakpoints(self) -> list[float]:
        return [m[0] for m in self.moves]

    def record(self, t, truth, signals, memory, held) -> dict:
        d = signals.reference.desired
        return {"desired_position": np.array(np.broadcast_to(d.position, truth.position.shape)),
                "desired_velocity": np.array(np.broadcast_to(d.velocity, truth.position.shape))}

    def static(self) -> dict:
        return {"target_position": self.stations_at(np.inf)}
