"""Benchmark: simulated seconds per wall-clock second of the serial-robot twin, one core.

The default plan's test length (4250 samples at 125 Hz, 34 s; 32 physics steps per sample)
on the robots of ``examples/robots`` (UR5, Panda), shoulder-lift joint excited by a 0.04 rad/s
sweep: linear (no nonlinearity), nominal drives (Coulomb friction with sticking at every gear
input), and with friction across the excited joint and backlash in its gear. After the JIT
warm-up; fastest of ``--repeat`` runs.

Run:  OMP_NUM_THREADS=1 taskset -c 0 python benchmarks/serial_speed.py [--repeat 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from jointscope.signal import sweep
from jointscope.sim.arm import SensorChain
from jointscope.sim.elements import Friction
from jointscope.sim.serial import Faults, build_model, run_test
from jointscope.sim.urdf import load_robot

ROBOTS = Path(__file__).resolve().parents[1] / "examples" / "robots"
FS, N_SAMPLES = 125.0, 4250


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    u = sweep(FS, 30.0, f_low=0.0, f_high=60.0, amplitude=0.04, mode="up-down",
              cycles=N_SAMPLES / FS / 30.0)
    result = {}
    for name in ("ur5", "panda"):
        robot = load_robot(ROBOTS / f"{name}.toml")
        model = build_model(robot)
        joint = robot.joint_names[1]
        run_test(model, joint, u[:100])  # JIT warm-up (or numba's cache)
        cases = {"linear": {"nonlinear": False}, "nominal": {},
                 "faults": {"faults": Faults(joint_friction={joint: Friction(1.0)},
                                             backlash={joint: 5e-4})}}
        rows = {}
        for label, kw in cases.items():
            best = float("inf")
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                run_test(model, joint, u, **kw)
                best = min(best, time.perf_counter() - t0)
            rows[label] = {"wall_s": round(best, 3),
                           "real_time_factor": round(N_SAMPLES / FS / best, 1)}
        n_x = model.system(joint).with_sensors(SensorChain()).A.shape[0]
        result[name] = {"states": n_x, **rows}
    if args.json:
        print(json.dumps(result))
        return
    for name, rows in result.items():
        print(f"{name} ({rows['states']} states):")
        for label in ("linear", "nominal", "faults"):
            r = rows[label]
            print(f"  {label:<8} {r['wall_s']:.3f} s = {r['real_time_factor']}× real time")


if __name__ == "__main__":
    main()
