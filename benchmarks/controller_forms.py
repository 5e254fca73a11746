"""Which FRF form conditions the Hilbert check of the controller's signals best (method.md §10).

Run:  python benchmarks/controller_forms.py        # about 5 s

The exact linear FRFs of the two-link twin (no friction, no backlash, ideal encoders; the
sampled-data closed loop, :func:`jointscope.sim.twin.linear_controller_frf`) from the
velocity command to each joint's encoder angle, joint velocity and motor effort, on the
thesis plan's lines (125 Hz, blocks of 512, to 60 Hz). A linear FRF is causal, so its HT
equals it; what is left is the check's own error (band truncation, the sampled-data
system's periodic spectrum), the floor a fault has to rise above. It is measured by the
noncausal power ratio ``npr:full`` and ``rms_ratio:10-20`` for each labelling:

* the FRF as receptance, mobility or inertance (the work form is mobility in every case,
  so the labels differ by the power of j2πf the check divides by);
* for efforts, the dynamic-stiffness alternatives: the reciprocal 1/G (command per unit
  effort), and the excited joint's own effort over its encoder angle (dynamic stiffness
  τ/θ) and its inverse (dynamic compliance θ/τ), each in the three labellings.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jointscope.analysis import hilbert_check
from jointscope.plan import TestPlan
from jointscope.signal.frf import FRF
from jointscope.sim.arm import ArmParams
from jointscope.sim.elements import Friction
from jointscope.sim.twin import JOINTS, Test, linear_controller_frf

FORMS = ("receptance", "mobility", "inertance")


def linear_robot() -> ArmParams:
    p = ArmParams()
    return dataclasses.replace(
        p, encoder_counts=0,
        shoulder=dataclasses.replace(p.shoulder, friction=Friction(0.0, None, 0.01, 0.01)),
        elbow=dataclasses.replace(p.elbow, backlash=0.0,
                                  gear_friction=Friction(0.0, None, 0.5, 2e-6)))


def _inverse(G: np.ndarray) -> np.ndarray:
    out = np.zeros_like(G)
    out[1:] = 1 / G[1:]
    return out


def floors(G: np.ndarray, f: np.ndarray, plan: TestPlan) -> dict[str, tuple[float, float]]:
    out = {}
    for form in FORMS:
        ind = hilbert_check(FRF(f, G, None, form), plan, fit_bands=False).indicators
        out[form] = (float(ind["npr:full"]), float(ind["rms_ratio:10-20"]))
    return out


def main() -> None:
    robot, plan = linear_robot(), TestPlan()
    f = np.arange(plan.frf.nperseg // 2 + 1) * plan.sample_rate / plan.frf.nperseg
    f = f[f <= plan.excitation.f_high + 0.5 * f[1]]
    print("npr:full / rms_ratio:10-20 of the linear FRF; lower is better conditioned")
    print(f"{'excited':9s} {'signal':30s} " + " ".join(f"{x:>18s}" for x in FORMS))
    for excited in JOINTS:
        H = linear_controller_frf(robot, Test(excited), f)
        rows = dict(H)
        for j in JOINTS:
            rows[f"1/eff_{j}"] = _inverse(H[f"eff_{j}"])
        own_t, own_q = H[f"eff_{excited}"], H[f"enc_{excited}"]
        rows[f"eff/enc_{excited} (stiffness)"] = own_t * _inverse(own_q)
        rows[f"enc/eff_{excited} (compliance)"] = own_q * _inverse(own_t)
        for name, G in rows.items():
            fl = floors(G, f, plan)
            cells = " ".join(f"{fl[x][0]:8.4f} / {fl[x][1]:7.3f}" for x in FORMS)
            print(f"{excited:9s} {name:30s} {cells}")


if __name__ == "__main__":
    main()
