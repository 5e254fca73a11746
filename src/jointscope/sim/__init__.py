"""The digital twin and its parts: friction and backlash elements, the friction SDOF, the
linear test rig; the two-link arm is being built (see the issue tracker)."""

from jointscope.sim.elements import Friction, backlash_force, sliding_friction, stick_slip_step
from jointscope.sim.linear import linear_rig_recording
from jointscope.sim.sdof import SdofResult, simulate_sdof

__all__ = [
    "Friction",
    "SdofResult",
    "backlash_force",
    "linear_rig_recording",
    "simulate_sdof",
    "sliding_friction",
    "stick_slip_step",
]
