"""Simulated test rigs. For now a linear rig of resonators; the two-link digital twin with
friction and backlash is being built (see the issue tracker)."""

from jointscope.sim.linear import linear_rig_recording

__all__ = ["linear_rig_recording"]
