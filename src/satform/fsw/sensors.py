"""Sensor components: the only stage of the flight software that sees the truth.

A sensor returns *channels* — ``position``, ``velocity`` (m, m/s, reference frame),
``attitude`` (relative to the reference frame: a quaternion or an MRP), ``angular_velocity``
(inertial rate, body axes, rad/s) — and the estimator makes a navigation state of them.

* ``ideal`` (the default): every channel, exact (the papers' assumption);
* ``attitude_rate``: seed B's attitude sensor and gyro (§4, eqs. 18, 22): the MRP attitude and
  the body rate with seeded zero-mean Gaussian noise, one independent stream per run of a batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from ..attitude import mrp_from_quat
from ..components.registry import Component, Var, register
from ..components.spec import Strict
from ..sensors import measure_mrp, measure_rate, measurement_bound, mrp_sigma_from_euler_accuracy

__all__ = ["Sensor", "IdealSensor", "AttitudeRateSensor", "NoiseStreams", "CHANNELS", "samples_per_output"]

CHANNELS = ("position", "velocity", "attitude", "angular_velocity")
KERNELS_ALL = frozenset({"rigid_bodies", "attitude_sync"})


class Sensor(Component):
    """Base of the sensors: ``measure(t, truth, memory) -> (channels, memory)``."""

    role: ClassVar[str] = "sensor"
    provides: ClassVar[tuple[str, ...]] = ()
    #: measurement-error bounds (attitude MRP, rate rad/s) a law may use (seed B Note 1)
    bounds: tuple[float, float] = (0.0, 0.0)

    def initial_memory(self):
        return None

    @staticmethod
    def delivered(signals, channel: str, own: np.ndarray) -> np.ndarray:
        """What the estimator received on ``channel`` at the last sample — the sensor's output
        after any ``sensor_fault`` — or ``own`` (its output) where the signals do not hold it."""
        got = None if signals is None else signals.measurements.get(channel)
        return np.array(own if got is None else got, dtype=float)


def samples_per_output(period_s: float | None, context) -> int:
    """How many flight-software samples one sensor sample spans: ``period_s`` (None: every
    sample) must be a whole multiple of the flight software's period."""
    if period_s is None:
        return 1
    ratio = period_s / context.period_s
    every = int(round(ratio))
    if every < 1 or abs(ratio - every) > 1e-9 * max(ratio, 1.0):
        raise ValueError(f"{context.key}.period_s: {period_s:g} s is not a whole multiple of the flight software's "
                         f"period ({context.period_s:g} s)")
    return every


class IdealSensorSpec(Strict):
    """Every channel measured exactly (or only those in ``channels``, beside other sensors)."""

    type: Literal["ideal"]
    channels: list[Literal["position", "velocity", "attitude", "angular_velocity"]] | None = None

    @model_validator(mode="after")
    def _some(self):
        if self.channels is not None and (not self.channels or len(set(self.channels)) != len(self.channels)):
            raise ValueError("channels: give each measured channel once (omit the key for all four)")
        return self


@register
class IdealSensor(Sensor):
    """Exact measurements of every channel (the truth, as the plant keeps it)."""

    type_name: ClassVar[str] = "ideal"
    Spec: ClassVar[type] = IdealSensorSpec
    provides: ClassVar[tuple[str, ...]] = CHANNELS
    batchable: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = KERNELS_ALL | {"vs_continuous"}
    continuous_ok: ClassVar[bool] = True

    @classmethod
    def build(cls, spec, context) -> "IdealSensor":
        sensor = cls()
        if spec.channels is not None:
            sensor.provides = tuple(c for c in CHANNELS if c in spec.channels)
        return sensor

    def measure(self, t, truth, memory):
        every = {"position": truth.position, "velocity": truth.velocity, "attitude": truth.attitude,
                 "angular_velocity": truth.angular_velocity}
        return (every if len(self.provides) == len(CHANNELS) else {c: every[c] for c in self.provides}), memory


class NoiseStreams:
    """Independent seeded Gaussian streams, one per batch element (run), buffered in blocks.

    Run k's noise depends only on (seed, k), not on how runs are batched together.
    """

    def __init__(self, seeds: list[int], shape: tuple[int, ...], block: int = 256):
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._shape = shape
        self._block = block
        self._buf: np.ndarray | None = None
        self._pos = block

    def _refill(self) -> None:
        self._buf = np.stack([r.standard_normal((self._block,) + self._shape) for r in self._rngs], axis=1)
        self._pos = 0

    def draw(self) -> np.ndarray:
        """Standard-normal samples, (B, *shape)."""
        if self._pos >= self._block:
            self._refill()
        out = self._buf[self._pos]
        self._pos += 1
        return out

    def draw_many(self, count: int) -> np.ndarray:
        """The next ``count`` samples at once, (count, B, *shape): the same numbers, in the same
        order, as ``count`` calls of :meth:`draw` (the compiled path consumes them so)."""
        out = np.empty((count, len(self._rngs)) + self._shape)
        done = 0
        while done < count:
            if self._pos >= self._block:
                self._refill()
            take = min(count - done, self._block - self._pos)
            out[done:done + take] = self._buf[self._pos:self._pos + take]
            self._pos += take
            done += take
        return out


class _Unit:
    """A 'generator' that returns pre-drawn standard normals, so that the sensor functions of
    :mod:`satform.sensors` add σ·n with n from :class:`NoiseStreams`."""

    def __init__(self, normals: np.ndarray):
        self._n = normals

    def standard_normal(self, shape=None):
        if shape is not None and tuple(shape) != self._n.shape:
            raise ValueError(f"noise of shape {shape} requested, {self._n.shape} drawn")
        return self._n


class AttitudeRateSpec(Strict):
    """Seed B §4: attitude sensor (MRP σ given directly, or as an Euler-angle accuracy converted
    by the paper's procedure) and gyro, zero-mean Gaussian, sampled with the flight software."""

    type: Literal["attitude_rate"]
    attitude_sigma_mrp: float | None = Field(None, ge=0)
    attitude_sigma_deg: float | None = Field(None, ge=0)
    rate_sigma_deg_s: float = Field(0.1, ge=0)

    @model_validator(mode="after")
    def _one(self):
        if (self.attitude_sigma_mrp is None) == (self.attitude_sigma_deg is None):
            raise ValueError("give exactly one of attitude_sigma_mrp or attitude_sigma_deg")
        return self


@dataclass
class MeasuredAttitude:
    """The last measurements (..., N, 3): MRP attitude and body rate (rad/s)."""

    mrp: np.ndarray
    rate: np.ndarray


@register
class AttitudeRateSensor(Sensor):
    """Noisy MRP attitude and body rate (seed B eqs. 18, 22); bounds m = 3σ (Note 1)."""

    type_name: ClassVar[str] = "attitude_rate"
    Spec: ClassVar[type] = AttitudeRateSpec
    provides: ClassVar[tuple[str, ...]] = ("attitude", "angular_velocity")
    batchable: ClassVar[bool] = True  # not with attitude_sigma_deg (see satform.campaign._batchable)
    compiled: ClassVar[frozenset[str]] = frozenset({"attitude_sync"})
    continuous_ok: ClassVar[bool] = False
    records: ClassVar[dict[str, Var]] = {
        "measured_mrp": Var(("sat", "axis"), "1", "attitude-sensor output (MRP)"),
        "measured_angular_velocity": Var(("sat", "axis"), "rad/s", "gyro output"),
    }

    def __init__(self, n: int, sigma_mrp: float, sigma_rate_rad_s: float, seeds: list[int], batched: bool,
                 seed_dependent_sigma: bool = False):
        self.n, self.sigma_mrp, self.sigma_rate = n, float(sigma_mrp), float(sigma_rate_rad_s)
        self.seeds, self.batched = list(seeds), batched
        self.noise = NoiseStreams(self.seeds, (2, n, 3))
        self.bounds = (float(measurement_bound(self.sigma_mrp)), float(measurement_bound(self.sigma_rate)))
        self._seed_dependent = seed_dependent_sigma  # σ from an Euler accuracy is drawn with the run's seed

    @classmethod
    def build(cls, spec: AttitudeRateSpec, context) -> "AttitudeRateSensor":
        if spec.attitude_sigma_deg is not None:
            sigma_q = mrp_sigma_from_euler_accuracy(spec.attitude_sigma_deg, np.random.default_rng(context.seed))
        else:
            sigma_q = spec.attitude_sigma_mrp
        seeds = context.run_seeds
        return cls(context.n, sigma_q, np.radians(spec.rate_sigma_deg_s), seeds, context.batched,
                   seed_dependent_sigma=spec.attitude_sigma_deg is not None)

    def initial_memory(self) -> MeasuredAttitude:
        lead = (len(self.seeds),) if self.batched else ()
        z = np.zeros(lead + (self.n, 3))
        return MeasuredAttitude(z, z.copy())

    def measure(self, t, truth, memory):
        true_mrp = mrp_from_quat(truth.quaternion())
        normals = self.noise.draw()  # (B, 2, N, 3)
        if not self.batched:
            normals = normals[0]
        mrp = measure_mrp(true_mrp, self.sigma_mrp, _Unit(normals[..., 0, :, :]))
        rate = measure_rate(truth.angular_velocity, self.sigma_rate, _Unit(normals[..., 1, :, :]))
        return {"attitude": mrp, "angular_velocity": rate}, MeasuredAttitude(mrp, rate)

    def record(self, t, truth, signals, memory, held) -> dict:
        return {"measured_mrp": self.delivered(signals, "attitude", memory.mrp),
                "measured_angular_velocity": self.delivered(signals, "angular_velocity", memory.rate)}

    def attrs(self) -> dict:
        return {"sigma_mrp": self.sigma_mrp, "sigma_rate_rad_s": self.sigma_rate}
