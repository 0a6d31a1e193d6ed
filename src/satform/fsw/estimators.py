"""Estimator components: the navigation state the flight software acts on.

``direct`` (the default) takes each channel from the one sensor that measures it, with no
filtering: ideal sensors then give the truth, noisy ones their raw measurements (seed B's laws
use the raw measurements). A channel no sensor measures is left out (None); a stage that needs
it is refused when the scenario is built.
"""

from __future__ import annotations

from typing import ClassVar, Literal

from ..components.registry import Component, register
from ..components.spec import Strict
from ..dynamics.plant import PlantState

__all__ = ["DirectEstimator", "one_sensor", "pass_through"]


def one_sensor(sensors: list, cls: type, estimator: str):
    """The one sensor of class ``cls`` a filter needs (a ValueError naming it otherwise)."""
    found = [s for s in sensors if isinstance(s, cls)]
    if len(found) != 1:
        raise ValueError(f"estimator: the {estimator} needs exactly one [[sensors]] of type {cls.type_name!r}, the "
                         f"scenario has {len(found)}")
    return found[0]


def pass_through(sensors: list, used: tuple, estimated: tuple[str, ...]) -> dict[str, str]:
    """The channels a filter hands on unfiltered (channel → the sensor measuring it), from the
    sensors it does not use itself; a channel it estimates, or one measured twice, is refused."""
    out: dict[str, str] = {}
    for sensor in sensors:
        if any(sensor is u for u in used):
            continue
        for channel in sensor.provides:
            if channel in estimated or channel in out:
                other = out.get(channel, "the filter's own sensors")
                raise ValueError(f"sensors: {channel} is measured twice ({sensor.describe()} and {other}); give it "
                                 "one sensor")
            out[channel] = sensor.describe()
    return out


class DirectSpec(Strict):
    """Navigation state = the measurements, channel by channel."""

    type: Literal["direct"]


@register
class DirectEstimator(Component):
    """The measurements as the navigation state (a :class:`PlantState` whose unmeasured
    channels are None)."""

    role: ClassVar[str] = "estimator"
    type_name: ClassVar[str] = "direct"
    Spec: ClassVar[type] = DirectSpec
    batchable: ClassVar[bool] = True
    compiled: ClassVar[frozenset[str]] = frozenset({"rigid_bodies", "attitude_sync", "vs_continuous"})

    @classmethod
    def build(cls, spec, context) -> "DirectEstimator":
        owners: dict[str, str] = {}
        for sensor in context.sensors:
            for channel in sensor.provides:
                if channel in owners:
                    raise ValueError(f"sensors: {channel} is measured by both {owners[channel]} and "
                                     f"{sensor.describe()}; the direct estimator takes one measurement "
                                     "per channel (remove one sensor)")
                owners[channel] = sensor.describe()
        est = cls()
        est.available = frozenset(owners)
        return est

    def initial_memory(self):
        return None

    def estimate(self, t, measurements: dict, memory):
        m = measurements
        return PlantState(m.get("position"), m.get("velocity"), m.get("attitude"), m.get("angular_velocity")), memory
