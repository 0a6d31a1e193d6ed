"""Imports every built-in component module, so that each registers itself (in this order)."""

from .. import generators  # noqa: F401
from ..dynamics import drag, forces, torques  # noqa: F401
from ..fsw import (actuators, attitude_sensing, estimators, faults, guidance, links, mekf, network,  # noqa: F401
                   relative_nav, safety_filter, sensors, shapers)
from ..fsw.controllers import (attitude_sync, base, drag_phasing, lqr, mean_elements, mpc,  # noqa: F401
                               mrp_feedback, roe_impulsive, vs_tracking)
