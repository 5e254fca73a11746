"""A corpus of bad inputs, generated in code: every configuration file (plan, scenario, robot
spec, ROS 2 mapping, table sidecar), every reader (damaged .h5, .csv, .uff, .mcap) and the
commands' options (bad --set values, ids, URLs, missing files, directories as files,
unreadable files).

Each :class:`Case` builds its command line in a folder of its own, from a :class:`World` of
valid inputs, so that the one bad thing in it is what the case is about.
"""

from __future__ import annotations

import math
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tests.badinput.runner import EXAMPLES


@dataclass(frozen=True)
class World:
    """Valid inputs: ``fresh`` a recording of the twin not yet stored (its configuration
    has a baseline), ``stored`` one that is; a table with its sidecar, a ROS 2 bag with its
    mapping, a UFF file, the twin's spec and the healthy scenario. The database (through
    ``JOINTSCOPE_DB``) holds twin-1 with tests 1-3 and a baseline of tests 1 and 2."""

    folder: Path
    fresh: Path
    stored: Path
    h5_bytes: bytes
    table_text: str
    sidecar_text: str
    mcap_bytes: bytes
    mapping_text: str
    uff_bytes: bytes


@dataclass(frozen=True)
class Case:
    """One bad input: ``build(folder, world)`` writes its files and returns the command
    line; ``says``: a fragment of the one error line, where it matters which error."""

    id: str
    build: Callable[[Path, World], list]
    says: str = ""


def put(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def socket_file(folder: Path, name: str) -> Path:
    """A path that exists but cannot be opened as a file (a Unix socket): unreadable to any
    user, root too (a chmod 000 file is readable by root)."""
    path = folder / name
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    s.close()
    return path


def garbage(n: int, seed: int) -> bytes:
    import numpy as np

    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def flip(data: bytes, at: float) -> bytes:
    """``data`` with the bytes around fraction ``at`` inverted."""
    b = bytearray(data)
    i = int(at * len(b))
    for k in range(i, min(i + 64, len(b))):
        b[k] ^= 0xFF
    return bytes(b)


# -- configuration files -------------------------------------------------------------------

BAD_PLANS = {
    "syntax": "[frf\nnperseg = 256\n",
    "unknown-key": "[frf]\nnblocks = 3\n",
    "wrong-type": '[frf]\nnperseg = "big"\n',
    "negative-block": "[frf]\nnperseg = -5\n",
    "overlap-above-1": "[frf]\noverlap = 1.5\n",
    "unknown-window": '[frf]\nwindow = "triangle-ish"\n',
    "band-reversed": "[bands]\nlow = [30.0, 10.0]\n",
    "zero-rate": "sample_rate = 0\n",
    "nan-rate": "sample_rate = nan\n",
    "inf-overlap": "[frf]\noverlap = inf\n",
    "hilbert-method": '[hilbert]\nmethod = "fast"\n',
    "table-as-value": "frf = 3\n",
    "not-utf8": b"\xff\xfe[frf]\x00\x81",
}

BAD_SCENARIOS = {
    "syntax": 'name = "x\n',
    "unknown-key": "[test]\nexcite = \"shoulder\"\n",
    "unknown-joint": '[test]\nexcited = "wrist"\n',
    "negative-friction": "[faults]\nshoulder_friction = -1.0\n",
    "unknown-fault": "[faults]\nknee_friction = 1.0\n",
    "seed-type": 'seed = "one"\n',
    "bad-time": 'recorded_at = "yesterday"\n',
    "zero-substeps": "[test]\nsubsteps = 0\n",
    "negative-noise": "[nuisance]\nsensor_noise = -0.1\n",
    "not-utf8": b"\x80\x81name = 1",
}

_SPEC_HEAD = 'id = "r1"\nmodel = "m"\n'
_JOINTS = '[[joints]]\nname = "j1"\n[[joints]]\nname = "j2"\n'
_SENSORS = '[sensors.A]\nlink = 1\nposition = 0.1\n'
BAD_SPECS = {
    "syntax": 'id = "r1\n',
    "no-id": 'model = "m"\n' + _JOINTS + _SENSORS,
    "id-type": 'id = 5\nmodel = "m"\n' + _JOINTS + _SENSORS,
    "no-joints": _SPEC_HEAD + _SENSORS,
    "unknown-key": _SPEC_HEAD + _JOINTS + _SENSORS + "colour = 'red'\n",
    "sensor-link-beyond-chain": _SPEC_HEAD + _JOINTS + "[sensors.A]\nlink = 9\nposition = 0.1\n",
    "sensor-position-text": _SPEC_HEAD + _JOINTS + '[sensors.A]\nlink = 1\nposition = "tip"\n',
    "limits-contradict": _SPEC_HEAD + _JOINTS + _SENSORS + "[limits]\nalert = 8.0\nalarm = 6.0\n",
    "limits-unknown": _SPEC_HEAD + _JOINTS + _SENSORS + "[limits]\nalrt = 2.0\n",
    "joint-twice": _SPEC_HEAD + _JOINTS + '[[joints]]\nname = "j1"\n' + _SENSORS,
    "not-utf8": b"id = \xff\xfe",
}

BAD_MAPPINGS = {
    "empty": "",
    "channel-not-table": 'u = "cmd"\n',
    "no-topic": '[u]\nfield = "data"\n',
    "no-field": '[u]\ntopic = "/cmd"\n',
    "negative-index": '[u]\ntopic = "/cmd"\nfield = "data"\nindex = -1\n',
    "unknown-key": '[u]\ntopic = "/cmd"\nfield = "data"\ncolour = "red"\n',
    "bad-role": '[u]\ntopic = "/cmd"\nfield = "data"\nrole = "boss"\n',
    "field-number": '[u]\ntopic = "/cmd"\nfield = 3\n',
    "missing-topic-in-bag": '[u]\ntopic = "/nope"\nfield = "data"\nrole = "excitation"\n'
                            '[A]\ntopic = "/imu"\nfield = "linear_acceleration.y"\n',
    "private-field": '[u]\ntopic = "/cmd"\nfield = "__class__"\n',
    "syntax": "[u\n",
}

BAD_SIDECARS_TOML = {
    "syntax": "sample_rate = \n",
    "unknown-key": "sample_rate = 125.0\nrate = 3\n",
    "negative-rate": "sample_rate = -125.0\n",
    "text-rate": 'sample_rate = "fast"\n',
    "metadata-not-table": "sample_rate = 125.0\nmetadata = 3\n",
    "channels-not-array": "sample_rate = 125.0\nchannels = 3\n",
    "channel-without-name": "sample_rate = 125.0\n[[channels]]\nrole = \"response\"\n",
    "channel-bad-role": 'sample_rate = 125.0\n[[channels]]\nname = "u"\nrole = "boss"\n',
    "channel-unknown-key": 'sample_rate = 125.0\n[[channels]]\nname = "u"\ncolour = 1\n',
}
BAD_SIDECARS_JSON = {
    "syntax": '{"sample_rate": ',
    "array": "[1, 2, 3]",
    "nan-rate": '{"sample_rate": NaN}',
}


def _config_cases() -> list[Case]:
    out = []
    for name, text in BAD_PLANS.items():
        out.append(Case(f"plan/{name}/analyze", lambda d, w, t=text: [
            "analyze", w.fresh, "--plan", put(d, "plan.toml", t)]))
        out.append(Case(f"plan/{name}/ingest", lambda d, w, t=text: [
            "ingest", w.fresh, "--robot", "twin-1", "--plan", put(d, "plan.toml", t)]))
    for name in ("syntax", "unknown-key", "negative-block"):
        out.append(Case(f"plan/{name}/report-file", lambda d, w, t=BAD_PLANS[name]: [
            "report", w.fresh, "-o", d / "r.html", "--plan", put(d, "plan.toml", t)]))
    for name, text in BAD_SCENARIOS.items():
        out.append(Case(f"scenario/{name}", lambda d, w, t=text: [
            "simulate", put(d, "s.toml", t), "-o", d / "out.h5"]))
    for name, text in BAD_SPECS.items():
        out.append(Case(f"robot-spec/{name}", lambda d, w, t=text: [
            "robot", "add", put(d, "spec.toml", t)]))
    out.append(Case("robot-spec/already-registered", lambda d, w: [
        "robot", "add", EXAMPLES / "robot_twin.toml"], "already registered"))
    out.append(Case("robot-spec/a-scenario", lambda d, w: [
        "robot", "add", EXAMPLES / "healthy.toml"]))
    for name, text in BAD_MAPPINGS.items():
        out.append(Case(f"mapping/{name}", lambda d, w, t=text: [
            "analyze", put(d, "bag.mcap", w.mcap_bytes), "--mapping", put(d, "map.toml", t)],
            "" if name in ("missing-topic-in-bag", "syntax") else "mapping"))
    out.append(Case("mapping/none-given", lambda d, w: [
        "analyze", put(d, "bag.mcap", w.mcap_bytes)], "--mapping"))
    for name, text in BAD_SIDECARS_TOML.items():
        out.append(Case(f"sidecar/toml/{name}", lambda d, w, t=text: [
            "analyze", _table_with(d, w, "t.csv.toml", t)], "t.csv.toml"))
    for name, text in BAD_SIDECARS_JSON.items():
        out.append(Case(f"sidecar/json/{name}", lambda d, w, t=text: [
            "analyze", _table_with(d, w, "t.csv.json", t)], "t.csv.json"))
    return out


def _table_with(folder: Path, w: World, side: str, text: str) -> Path:
    put(folder, side, text)
    return put(folder, "t.csv", w.table_text)


# -- readers --------------------------------------------------------------------------------

#: Where files are cut. Not at one half: a recording's UFF datasets are of equal size, so
#: half of an even number of them is a whole, valid, shorter file.
CUTS = (0.0, 0.01, 0.1, 0.47, 0.9, 0.999)
#: Where to invert 64 bytes: inside data the reader needs (an MCAP file also holds indexes
#: a reader can do without: damage there is no damage).
FLIPS = {"h5": (0.3, 0.5), "uff": (0.2, 0.5), "mcap": (0.05, 0.5)}


def _reader_cases() -> list[Case]:
    out = []
    formats = {"h5": lambda w: w.h5_bytes, "uff": lambda w: w.uff_bytes,
               "mcap": lambda w: w.mcap_bytes}
    for ext, data in formats.items():
        extra = (lambda d, w: ["--mapping", put(d, "map.toml", w.mapping_text)]) \
            if ext == "mcap" else (lambda d, w: [])
        for cut in CUTS:
            out.append(Case(f"reader/{ext}/truncated-{cut:g}", lambda d, w, c=cut, x=ext,
                            g=data, e=extra: [
                "analyze", put(d, f"f.{x}", g(w)[:int(c * len(g(w)))]), *e(d, w)]))
        out.append(Case(f"reader/{ext}/garbage", lambda d, w, x=ext, e=extra: [
            "analyze", put(d, f"f.{x}", garbage(5000, 7)), *e(d, w)]))
        for at in FLIPS[ext]:
            out.append(Case(f"reader/{ext}/flipped-{at:g}", lambda d, w, x=ext, g=data,
                            e=extra, a=at: [
                "analyze", put(d, f"f.{x}", flip(g(w), a)), *e(d, w)]))
    header = "u,A,B\n"
    rows = "".join(f"{math.sin(k / 3):.5f},{math.cos(k / 5):.5f},{k % 7}\n" for k in range(800))
    tables = {
        "empty": "",
        "header-only": header,
        "ragged-row": header + rows[:2000] + "1,2\n" + rows[2000:],
        "text-cell": header + rows.replace("\n", "\nabc,1,2\n", 1),
        "nan-cell": header + rows.replace("\n", "\nnan,1,2\n", 1),
        "one-column": "u\n" + "".join(f"{k}\n" for k in range(800)),
        "one-row": header + "1,2,3\n",
        "binary": garbage(4000, 5),
        "constant": header + "1,1,1\n" * 800,
    }
    for name, text in tables.items():
        out.append(Case(f"reader/csv/{name}", lambda d, w, t=text: [
            "analyze", put(d, "t.csv", t), "--sample-rate", "125"]))
    return out


# -- commands and options ---------------------------------------------------------------------

BAD_SETS = ["frf.nblocks=3", "frf.nperseg=abc", "noequals", "=5", "frf.nperseg=",
            "bands={full=[0,", "frf.overlap=2", "sample_rate=-1", "frf=1",
            "hilbert.method=quadrature2"]
BAD_SCENARIO_SETS = ["faults.shoulder_friction=-1", "test.excited=wrist", "seed=1.5",
                     "nope.key=1", "recorded_at=never"]


def _option_cases() -> list[Case]:
    out = []
    for s in BAD_SETS:
        out.append(Case(f"--set/analyze/{s}", lambda d, w, s=s: [
            "analyze", w.fresh, "--set", s]))
    for s in BAD_SETS[:4]:
        out.append(Case(f"--set/report-file/{s}", lambda d, w, s=s: [
            "report", w.fresh, "-o", d / "r.html", "--set", s]))
    for s in BAD_SCENARIO_SETS:
        out.append(Case(f"--set/simulate/{s}", lambda d, w, s=s: [
            "simulate", EXAMPLES / "healthy.toml", "-o", d / "o.h5", "--set", s]))
    ids = {
        "report-no-test": (["report", "999", "-o", "{d}/r.html"], "no test 999"),
        "report-neither": (["report", "abc", "-o", "{d}/r.html"], "neither a file nor"),
        "report-both": (["report", "1", "--robot", "twin-1", "-o", "{d}/r.html"], "either"),
        "report-unknown-robot": (["report", "--robot", "twin-9", "-o", "{d}/r.html"],
                                 "unknown robot"),
        "test-delete-none": (["test", "delete", "999", "--yes"], "no test 999"),
        "test-delete-text": (["test", "delete", "abc", "--yes"], "Invalid value"),
        "test-delete-baseline-test": (["test", "delete", "1", "--yes"], "--with-baselines"),
        "baseline-delete-none": (["baseline", "delete", "999", "--yes"], "no baseline 999"),
        "baseline-delete-text": (["baseline", "delete", "1.5", "--yes"], "Invalid value"),
        "baseline-set-text": (["baseline", "set", "--robot", "twin-1", "--tests", "a,b"],
                              "comma-separated"),
        "baseline-set-repeated": (["baseline", "set", "--robot", "twin-1", "--tests",
                                   "1,1,1"], "more than once"),
        "baseline-set-unknown": (["baseline", "set", "--robot", "twin-1", "--tests",
                                  "998,999"], "not tests of robot"),
        "baseline-set-last-1": (["baseline", "set", "--robot", "twin-1", "--last", "1"],
                                "--last"),
        "baseline-set-no-robot": (["baseline", "set"], "--robot ID"),
        "baseline-list-unknown": (["baseline", "list", "--robot", "twin-9"], "unknown robot"),
        "robot-remove-unknown": (["robot", "remove", "--robot", "twin-9", "--yes"],
                                 "unknown robot"),
        "robot-remove-two": (["robot", "remove", "--robot", "twin-1", "twin-2", "--yes"],
                             "two robots"),
        "history-sensor": (["history", "--robot", "twin-1", "--sensor", "Z"], "Z"),
        "history-indicator": (["history", "--robot", "twin-1", "--sensor", "C",
                               "--indicator", "nope"], "no indicator"),
        "history-robot": (["history", "--robot", "twin-9", "--sensor", "C"], "unknown robot"),
        "status-robot": (["status", "--robot", "twin-9"], "unknown robot"),
        "ingest-robot": (["ingest", "{fresh}", "--robot", "twin-9"], "unknown robot"),
        "ingest-duplicate": (["ingest", "{stored}", "--robot", "twin-1"], "already stored"),
        "ingest-joint": (["ingest", "{fresh}", "--robot", "twin-1", "--excited-joint",
                          "wrist"], "wrist"),
        "ingest-time": (["ingest", "{fresh}", "--robot", "twin-1", "--recorded-at",
                         "yesterday"], "ISO 8601"),
        "ingest-posture-nan": (["ingest", "{fresh}", "--robot", "twin-1", "--posture",
                                "nan"], "finite"),
        "ingest-posture-text": (["ingest", "{fresh}", "--robot", "twin-1", "--posture",
                                 "flat"], "Invalid value"),
        "ingest-new-posture": (["ingest", "{fresh}", "--robot", "twin-1", "--posture", "30"],
                               "differs from every baseline"),
        "channel-map-noequals": (["ingest", "{fresh}", "--robot", "twin-1", "--channel-map",
                                  "A"], "--channel-map"),
        "channel-map-unknown": (["ingest", "{fresh}", "--robot", "twin-1", "--channel-map",
                                 "acc9=A"], "does not have"),
        "channel-map-twice": (["ingest", "{fresh}", "--robot", "twin-1", "--channel-map",
                               "A=B"], "map to sensor"),
    }
    for name, (args, says) in ids.items():
        out.append(Case(f"command/{name}", lambda d, w, a=args: [
            x.format(d=d, fresh=w.fresh, stored=w.stored) for x in a], says))
    urls = {
        "nonsense": "nonsense",
        "no-folder": "sqlite:////nonexistent/folder/x.db",
        "missing-file": "sqlite:///{d}/none.db",
        "folder-as-db": "sqlite:///{d}",
        "refused-port": "postgresql+psycopg://u:pw@127.0.0.1:1/x",
        "driver-missing": "mysql://u@127.0.0.1/x",
        "not-a-db": "sqlite:///{notdb}",
    }
    for name, url in urls.items():
        for cmd in (["status"], ["ingest", "{fresh}", "--robot", "twin-1"],
                    ["baseline", "delete", "1", "--yes"]):
            out.append(Case(f"--db/{name}/{cmd[0]}", lambda d, w, u=url, c=cmd: [
                *(x.format(fresh=w.fresh) for x in c), "--db",
                u.format(d=d, notdb=put(d, "x.db", b"not sqlite" * 50))]))
    missing = {
        "analyze": ["analyze", "{d}/none.h5"],
        "ingest": ["ingest", "{d}/none.h5", "--robot", "twin-1"],
        "robot-add": ["robot", "add", "{d}/none.toml"],
        "simulate": ["simulate", "{d}/none.toml", "-o", "{d}/o.h5"],
        "plan": ["analyze", "{fresh}", "--plan", "{d}/none.toml"],
        "mapping": ["analyze", "{bag}", "--mapping", "{d}/none.toml"],
        "report": ["report", "{d}/none.h5", "-o", "{d}/r.html"],
    }
    for name, args in missing.items():
        out.append(Case(f"missing/{name}", lambda d, w, a=args: [
            x.format(d=d, fresh=w.fresh, bag=put(d, "b.mcap", w.mcap_bytes)) for x in a]))
        # The same place given a directory, and a path that cannot be opened (a socket).
        out.append(Case(f"directory/{name}", lambda d, w, a=args: [
            x.format(d=d, fresh=w.fresh, bag=put(d, "b.mcap", w.mcap_bytes))
            .replace("none.h5", "dir.h5").replace("none.toml", "dir.toml")
            for x in _mkdirs(d, a)]))
        out.append(Case(f"unreadable/{name}", lambda d, w, a=args: [
            x.format(d=d, fresh=w.fresh, bag=put(d, "b.mcap", w.mcap_bytes))
            .replace("none.h5", "sock.h5").replace("none.toml", "sock.toml")
            for x in _sockets(d, a)]))
    out.append(Case("directory/report-output", lambda d, w: [
        "report", "1", "-o", _mkdirs(d, ["{d}/dir.h5"]) and d / "dir.h5"]))
    out.append(Case("unreadable/no-permission", _no_permission))
    excitation = {
        "kind": ["excitation", "triangle", "-o", "{d}/e.csv"],
        "f-high-beyond-nyquist": ["excitation", "sweep", "-o", "{d}/e.csv", "--f-high", "100"],
        "samples-zero": ["excitation", "sweep", "-o", "{d}/e.csv", "--samples", "0"],
        "mode": ["excitation", "sweep", "-o", "{d}/e.csv", "--mode", "sideways"],
        "rate-zero": ["excitation", "sweep", "-o", "{d}/e.csv", "--sample-rate", "0"],
        "output-suffix": ["excitation", "sweep", "-o", "{d}/e.xlsx"],
    }
    for name, args in excitation.items():
        out.append(Case(f"excitation/{name}", lambda d, w, a=args: [x.format(d=d) for x in a]))
    table_opts = {
        "rate-zero": ["--sample-rate", "0"], "rate-negative": ["--sample-rate", "-125"],
        "rate-nan": ["--sample-rate", "nan"], "rate-inf": ["--sample-rate", "inf"],
        "rate-text": ["--sample-rate", "fast"],
        "roles-count": ["--sample-rate", "125", "--roles", "excitation"],
        "roles-unknown": ["--sample-rate", "125", "--roles", "boss" + ",response" * 7],
        "excitation-unknown": ["--sample-rate", "125", "--excitation", "zz"],
    }
    for name, opts in table_opts.items():
        out.append(Case(f"table-option/{name}", lambda d, w, o=opts: [
            "analyze", put(d, "t.csv", w.table_text), *o]))
    out.append(Case("table-option/rate-on-h5", lambda d, w: [
        "analyze", w.fresh, "--sample-rate", "125"], "plain tables"))
    usage = {
        "unknown-command": ["frobnicate"], "unknown-option": ["status", "--colour"],
        "quiet-and-verbose": ["-q", "-v", "status"], "missing-argument": ["analyze"],
        "extra-argument": ["status", "a", "b"], "demo-weeks-zero": ["demo", "--weeks", "0"],
        "bench-robots-one": ["bench", "detection", "--robots", "1"],
        "simulate-repeat-zero": ["simulate", str(EXAMPLES / "healthy.toml"), "-o",
                                 "{d}/o.h5", "--repeat", "0"],
    }
    for name, args in usage.items():
        out.append(Case(f"usage/{name}", lambda d, w, a=args: [x.format(d=d) for x in a]))
    return out


def _mkdirs(folder: Path, args: list[str]) -> list[str]:
    for a in args:
        for stem in ("none.h5", "none.toml", "dir.h5"):
            if a.endswith(stem):
                (folder / stem.replace("none", "dir")).mkdir(exist_ok=True)
    return args


def _sockets(folder: Path, args: list[str]) -> list[str]:
    for a in args:
        for stem in ("none.h5", "none.toml"):
            if a.endswith(stem) and not (folder / stem.replace("none", "sock")).exists():
                socket_file(folder, stem.replace("none", "sock"))
    return args


def _no_permission(folder: Path, w: World) -> list:
    """A file its user may not read (meaningless for root, who reads anything: then a
    socket stands in)."""
    if os.geteuid() == 0:
        return ["analyze", socket_file(folder, "locked.h5")]
    path = put(folder, "locked.h5", w.h5_bytes)
    path.chmod(0)
    return ["analyze", path]


BAG_MAPPING = """[u]
topic = "/cmd"
field = "data"
role = "excitation"
unit = "V"
[A]
topic = "/imu"
field = "linear_acceleration.y"
unit = "V"
"""


def bag_of(rec) -> bytes:
    """A ROS 2 bag (MCAP) of a recording's excitation ``u`` and sensor ``A`` at its rate, as
    a controller would log them: a file the reader takes whole (with :data:`BAG_MAPPING`)."""
    import io as _io

    from mcap_ros2.writer import Writer

    from tests.fuzz.inputs import IMU

    names = [c.name for c in rec.channels]
    u, a = rec.data[names.index("u")], rec.data[names.index("A")]
    buf = _io.BytesIO()
    w = Writer(buf, chunk_size=65536)
    cmd = w.register_msgdef("std_msgs/msg/Float64", "float64 data")
    imu = w.register_msgdef("sensor_msgs/msg/Imu", IMU)
    for k in range(u.size):
        ns = 1_700_000_000_000_000_000 + round(k * 1e9 / rec.sample_rate)
        stamp = {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}
        w.write_message("/cmd", cmd, {"data": float(u[k])}, log_time=ns)
        w.write_message("/imu", imu, {"header": {"stamp": stamp, "frame_id": "link1"},
                                      "linear_acceleration": {"x": 0.0, "y": float(a[k]),
                                                              "z": 9.81}}, log_time=ns)
    w.finish()
    return buf.getvalue()


def corpus() -> list[Case]:
    """Every case, ids unique."""
    cases = [*_config_cases(), *_reader_cases(), *_option_cases()]
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids)), "duplicate case ids"
    return cases
