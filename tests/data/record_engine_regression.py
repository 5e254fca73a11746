"""Record the engine's assessments of the reduced detection suite and the demo (with and
without the twin's signature library) as the regression fixture engine_regression.json.

    python tests/data/record_engine_regression.py tests/data/engine_regression.json

Re-record only when a change of the engine's rules is meant to change its decisions, or on a
machine whose floating point differs from the recording machine's (``platform_probe``
differs: the decisions are then reproduced only there), and say in the commit which
decisions changed and why (tests/monitor/test_engine_regression.py).
"""

import dataclasses
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from tests.helpers import platform_probe

from jointscope.workflows.demo import run_demo
from jointscope.workflows.detection import Suite, run

KEEP = ("test", "level", "score", "located_joint", "confidence", "worst_sensor",
        "to_alarm_days", "frf_score", "htf_score", "indicator_score", "fault_kind",
        "unrecognised_change", "to_excite", "jumps", "located_by")


def slim(a):
    d = a.to_dict()
    out = {k: d[k] for k in KEEP}
    v = d["visit"]
    out.update(visit_tests=v["tests"], visit_score=v["score"], common_change=v["common_change"],
               trend=d["trend"],
               diagnosis=None if v["diagnosis"] is None else {
                   k: v["diagnosis"][k] for k in ("fault", "joint", "kind", "similarity",
                                                  "recognised", "confidence")})
    return out


def main(path: str) -> None:
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            check=False).stdout.strip()
    out = {"commit": commit, "platform_probe": platform_probe()}
    for name, model_free in (("reduced", False), ("reduced_model_free", True)):
        suite = dataclasses.replace(Suite.reduced(), model_free=model_free)
        out[name] = [{"robot_id": r.case.robot_id, "excited": r.case.excited,
                      "role": r.case.role, "session": r.case.session, "fault": r.case.fault,
                      "severity": r.case.severity, "test": r.test,
                      "assessment": None if r.assessment is None else slim(r.assessment)}
                     for r in run(suite)]
    for name, model_free in (("demo", False), ("demo_model_free", True)):
        with tempfile.TemporaryDirectory() as tmp:
            out[name] = [w.to_dict() for w in run_demo(Path(tmp), model_free=model_free)]
    Path(path).write_text(json.dumps(out, separators=(",", ":")))


if __name__ == "__main__":
    main(sys.argv[1])
