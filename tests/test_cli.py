"""CLI: analyze on real and native files; bad input gives one line on stderr and exit 2;
the conventions every command shares (robot option, -q/-v anywhere, plain flags in --help,
one-line messages on a pipe, NO_COLOR).

Most tests run the app in-process (Typer's CliRunner); the few whose point is the real
process — pipes, a terminal, the console script — run ``jointscope`` as a subprocess."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from jointscope import __version__, io
from jointscope.cli import app
from tests.helpers import linear_recording

#: The console script of this environment (``python -m jointscope.cli`` as a fallback).
SCRIPT = ([str(Path(sys.executable).with_name("jointscope"))]
          if Path(sys.executable).with_name("jointscope").exists()
          else [shutil.which("jointscope")] if shutil.which("jointscope")
          else [sys.executable, "-m", "jointscope.cli"])


def run(*args, env=None):
    """The app in-process, as the console script would run it (wide terminal)."""
    res = CliRunner().invoke(app, list(args), env={"COLUMNS": "200", **(env or {})},
                             catch_exceptions=False)
    return SimpleNamespace(returncode=res.exit_code, stdout=res.stdout, stderr=res.stderr)


def script(*args, env=None, **kwargs):
    """The console script as a subprocess, its output to pipes."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("COLUMNS", "FORCE_COLOR", "TTY_COMPATIBLE", "NO_COLOR")} | (env or {})
    return subprocess.run([*SCRIPT, *args], capture_output=True, text=True, env=env,
                          **kwargs)


@pytest.fixture(scope="module")
def native_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "test.h5"
    io.write(linear_recording(), path)
    return path


def test_analyze_json(native_file):
    res = run("analyze", str(native_file), "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert set(data["channels"]) == {"A", "B", "C"}
    assert "rms_ratio:full" in data["channels"]["A"]["indicators"]
    assert isinstance(data["channels"]["A"]["warnings"], list)


def test_analyze_table_output(native_file):
    res = run("analyze", str(native_file))
    assert res.returncode == 0, res.stderr
    assert "rms full" in res.stdout and "A" in res.stdout


def test_analyze_real_table(shared_data):
    res = run("analyze", str(shared_data / "daisy_robot_arm.dat"), "--sample-rate", "1",
              "--set", "sample_rate=1.0", "--set", "n_samples=1024",
              "--set", "excitation.f_high=0.21", "--set", "frf.nperseg=384",
              "--set", "frf.overlap=0.5", "--set", 'frf.n_blocks="auto"',
              "--set", "frf.discard=0", "--set", "bands={full=[0.0, 0.2]}", "--json")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["channels"]["ch1"]["mean_coherence"] > 0.5


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["analyze", "/nonexistent.h5"], "file not found"),
        (["analyze", "{table}"], "no sample rate"),
        (["analyze", "{native}", "--set", "frf.nblocks=3"], "unknown plan key"),
        (["analyze", "{native}", "--set", "frf.n_blocks=40"], "needs"),
        (["analyze", "{garbage}"], "cannot tell the format"),
        (["analyze", "{fake_h5}"], "HDF5"),
        (["analyze", "{nan_table}", "--sample-rate", "100"], "NaN/Inf"),
        (["analyze", "{flat_table}", "--sample-rate", "100"], "constant"),
        (["analyze", "{native}", "--sample-rate", "100"], "plain tables only"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path, native_file, args, match):
    table = tmp_path / "t.csv"
    table.write_text("1,2\n3,4\n")
    garbage = tmp_path / "g.bin"
    garbage.write_bytes(bytes(range(256)))
    fake = tmp_path / "fake.h5"
    fake.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 40)
    nan_table = tmp_path / "nan.csv"
    nan_table.write_text("u,y\n" + "".join(f"{i % 7},{'nan' if i == 5 else i}\n"
                                          for i in range(600)))
    flat_table = tmp_path / "flat.csv"
    flat_table.write_text("u,y\n" + "".join(f"1.0,{i % 5}\n" for i in range(600)))
    args = [a.format(table=table, native=native_file, garbage=garbage, fake_h5=fake,
                     nan_table=nan_table, flat_table=flat_table) for a in args]
    res = run(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert match in lines[0]


EXAMPLES = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples"


def test_simulate_repeat_and_analyze(tmp_path):
    out = tmp_path / "t.h5"
    res = run("simulate", str(EXAMPLES / "healthy.toml"), "-o", str(out), "--repeat", "2",
              "--set", "seed=5", "--json")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert [r["seed"] for r in data["recordings"]] == [5, 6]
    first = tmp_path / "t_000.h5"
    assert first.exists() and (tmp_path / "t_001.h5").exists()
    rec = io.read(first)
    assert rec.names[:5] == ["u", "A", "B", "C", "D"] and rec.metadata["seed"] == 5
    res = run("analyze", str(first), "--json")
    assert res.returncode == 0 and set(json.loads(res.stdout)["channels"]) == set("ABCD")


def test_progress_on_a_pipe_is_a_line_per_tenth(tmp_path):
    # stderr is a pipe here: no bar (Rich cannot draw one there) but plain lines a log keeps.
    res = run("simulate", str(EXAMPLES / "healthy.toml"), "-o", str(tmp_path / "t.h5"),
              "--repeat", "2")
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("simulating: ")]
    assert [ln.split(" (")[0] for ln in lines] == ["simulating: 1/2", "simulating: 2/2"]
    assert "about" in lines[0] and " left" in lines[0] and "left" not in lines[1]
    assert "\x1b" not in res.stderr


def test_durations_read_as_people_write_them():
    from jointscope.cli.common import _duration

    assert [_duration(s) for s in (0.4, 42, 185, 3725)] == ["0 s", "42 s", "3 min 5 s",
                                                            "1 h 02 min"]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--set", "faults.bogus=1"], "faults.bogus"),
        (["--set", "robot.elbow_pid.kp=1e6"], "unstable"),
        (["--set", "robot.link1.length=-1"], "robot.link1.length"),
    ],
)
def test_simulate_bad_scenarios_exit_2(tmp_path, args, match):
    res = run("simulate", str(EXAMPLES / "healthy.toml"), "-o", str(tmp_path / "x.h5"), *args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], res.stderr


def test_examples_are_valid():
    from jointscope.robot import RobotSpec
    from jointscope.sim.serial_scenario import load_scenario

    for path in sorted(EXAMPLES.glob("*.toml")):
        if path.name.startswith("robot_"):
            RobotSpec.from_toml(path)
        else:
            load_scenario(path)  # the two-link twin's, or a serial robot's (names a spec)


def test_database_workflow(tmp_path):
    env_db = ["--db", f"sqlite:///{tmp_path / 'm.db'}"]
    assert run("db", "upgrade", *env_db).returncode == 0
    res = run("robot", "add", str(EXAMPLES / "robot_twin.toml"), *env_db)
    assert res.returncode == 0, res.stderr
    rec = tmp_path / "t.h5"
    assert run("simulate", str(EXAMPLES / "healthy.toml"), "-o", str(rec)).returncode == 0
    res = run("ingest", str(rec), "--robot", "twin-1", "--json", *env_db)
    assert res.returncode == 0, res.stderr
    (line,) = res.stdout.splitlines()  # one JSON object per file, as it commits
    assert json.loads(line)["test"] == 1 and json.loads(line)["level"] is None
    res = run("ingest", str(rec), "--robot", "twin-1", *env_db)
    assert res.returncode == 2 and "already stored" in res.stderr
    res = run("history", "twin-1", "--sensor", "C", "--json", *env_db)
    assert res.returncode == 0
    assert len(json.loads(res.stdout)["tests"]) == 1
    res = run("robot", "list", "--json", *env_db)
    assert json.loads(res.stdout)["robots"] == [
        {"id": "twin-1", "model": "twin-2link", "joints": ["shoulder", "elbow"],
         "sensors": ["A", "B", "C", "D"], "tests": 1}]
    # --quiet: no notes, no progress, no warnings; results still print.
    res = run("-q", "simulate", str(EXAMPLES / "healthy.toml"), "-o", str(tmp_path / "q.h5"),
              "--repeat", "2")
    assert res.returncode == 0 and res.stdout == "" and res.stderr == ""
    res = run("-q", "analyze", str(rec))
    assert res.returncode == 0 and "rms full" in res.stdout and res.stderr == ""
    res = run("-q", "-v", "version")
    assert res.returncode == 2
    for args, match in ((["history", "twin-9", "--sensor", "C"], "unknown robot"),
                        (["robot", "add", str(EXAMPLES / "healthy.toml")], "robot spec")):
        res = run(*args, *env_db)
        assert res.returncode == 2 and match in res.stderr, res.stderr


@pytest.mark.slow
def test_demo_json(tmp_path):
    res = run("demo", "--out", str(tmp_path / "d"), "--weeks", "3", "--json")
    assert res.returncode == 0, res.stderr
    weeks = json.loads(res.stdout)["weeks"]
    assert [w["week"] for w in weeks] == [1, 2, 3]
    assert all(w["level"] in "OSHE" for w in weeks)
    assert json.loads(res.stdout)["report"].endswith("report.html")
    assert (tmp_path / "d" / "report.html").stat().st_size > 100_000
    res = run("status", "--db", f"sqlite:///{tmp_path / 'd' / 'jointscope.db'}", "--json")
    assert res.returncode == 0 and json.loads(res.stdout)["robots"][0]["robot"] == "twin-1"
    res = run("demo", "--out", str(tmp_path / "e"), "--fault", "wrist_wear")
    assert res.returncode == 2 and "--fault" in res.stderr
    res = run("demo", "--out", str(tmp_path / "m"), "--weeks", "2", "--json", "--model-free",
              "--no-report")
    assert res.returncode == 0, res.stderr
    weeks = json.loads(res.stdout)["weeks"]
    assert weeks[-1]["located_joint"] == "elbow" and weeks[-1]["located_by"] == "common factor"
    assert weeks[-1]["fault_kind"] == "friction"  # by the harmonics of the elbow's own test


@pytest.mark.parametrize(("kind", "suffix"), [("sweep", ".csv"), ("stepped", ".json"),
                                              ("noise", ".npy")])
def test_excitation_tables(tmp_path, kind, suffix):
    out = tmp_path / f"x{suffix}"
    res = run("excitation", kind, "-o", str(out), "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["samples"] > 0 and "ripple_db" in report
    import numpy as np

    if suffix == ".csv":
        table = np.loadtxt(out, delimiter=",", skiprows=1)
        assert table.shape == (4250, 2) and abs(table[:, 1]).max() <= 0.5 + 1e-9
    elif suffix == ".json":
        assert json.loads(out.read_text())["sample_rate"] == 125.0
    else:
        assert np.load(out).size == 4250


def test_excitation_check_warns_of_dropouts_and_bad_input(tmp_path):
    res = run("excitation", "sweep", "-o", str(tmp_path / "s.csv"), "--nperseg", "1024")
    assert res.returncode == 0 and "drops" in res.stderr
    res = run("excitation", "chirp", "-o", str(tmp_path / "s.csv"))
    assert res.returncode == 2 and "sweep, stepped or noise" in res.stderr
    res = run("excitation", "sweep", "-o", str(tmp_path / "s.txt"))
    assert res.returncode == 2 and ".csv" in res.stderr
    res = run("excitation", "sweep", "-o", str(tmp_path / "s.csv"), "--f-high", "80")
    assert res.returncode == 2 and "Nyquist" in res.stderr


# -- the conventions every command shares (issue 13, item 11) --------------------------------

def _commands(cmd=None, path=()):
    """(path, click command) of every command and group of the app, the root first."""
    import typer

    cmd = cmd or typer.main.get_command(app)
    yield path, cmd
    for name, sub in getattr(cmd, "commands", {}).items():
        yield from _commands(sub, (*path, name))


def test_version_flag_and_command():
    for args in (["--version"], ["version"]):
        res = run(*args)
        assert res.returncode == 0 and res.stdout == f"{__version__}\n", args
    assert json.loads(run("version", "--json").stdout) == {"version": __version__}
    res = run("--version", "status")  # eager: before any command runs
    assert res.returncode == 0 and res.stdout == f"{__version__}\n"


def test_shell_completion_is_offered_and_completes():
    help_text = run("--help").stdout
    assert "--install-completion" in help_text and "--show-completion" in help_text
    # --show-completion is a flag: Typer finds the shell among the parent processes (with
    # shellingham), which fails where none is a shell (a CI runner, a background job).
    import shellingham

    try:
        shellingham.detect_shell()
    except shellingham.ShellDetectionFailure:
        pass
    else:
        res = script("--show-completion")
        assert res.returncode == 0 and "_JOINTSCOPE_COMPLETE" in res.stdout, res.stderr
    env = {"_JOINTSCOPE_COMPLETE": "complete_bash", "COMP_WORDS": "jointscope status --r",
           "COMP_CWORD": "2"}
    res = script(env=env)
    assert res.returncode == 0 and res.stdout.split() == ["--robot"], res.stderr


def test_help_shows_no_metavar_beside_a_flag():
    checked = 0
    for path, cmd in _commands():
        res = run(*path, "--help")
        assert res.returncode == 0, path
        text = res.stdout
        assert "<bool>" not in text, path
        assert "Examples" in text or "jointscope " in text.split("╭")[0], (
            f"{' '.join(path)}: --help has no example")
        flags = [o for p in cmd.get_params(cmd.context_class(cmd))
                 if getattr(p, "is_flag", False)
                 for o in (*p.opts, *p.secondary_opts)]
        assert "--help" in flags
        for flag in flags:
            rows = [ln for ln in text.splitlines() if re.search(rf"(^|\s){flag}(\s|$)", ln)]
            assert rows, (path, flag)
            after = rows[0].split(flag, 1)[1]
            assert not re.match(r"\s*(-\w\s+)?(--[\w-]+\s+)?<", after), (path, flag, rows[0])
            checked += 1
    assert checked > 40


def test_messages_are_one_line_on_a_pipe(tmp_path):
    """A pipe is 80 columns to Rich; an error, a warning and a result line stay whole."""
    long = tmp_path / ("x" * 150) / "test.h5"
    res = script("analyze", str(long))
    assert res.returncode == 2
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: file not found") and \
        lines[0].endswith("test.h5"), res.stderr
    res = script("excitation", "sweep", "-o", str(tmp_path / "s.csv"), "--nperseg", "1024")
    assert res.returncode == 0
    assert len(res.stdout.splitlines()) == 1 and "flatness" in res.stdout
    (warning,) = res.stderr.splitlines()
    assert warning.startswith("warning: ") and warning.endswith("out of the analysed bands")
    assert "\x1b" not in res.stdout + res.stderr  # a pipe gets no escape sequences


def _on_a_terminal(args, env):
    """Run the console script with stdout and stderr on a pseudo-terminal; its bytes."""
    import pty

    leader, follower = pty.openpty()
    base = {k: v for k, v in os.environ.items() if k not in ("NO_COLOR", "FORCE_COLOR")}
    proc = subprocess.Popen([*SCRIPT, *args], stdout=follower, stderr=follower,
                            env={**base, "TERM": "xterm-256color", "COLUMNS": "160", **env})
    os.close(follower)
    output = b""
    while True:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        output += chunk
    proc.wait(timeout=120)
    os.close(leader)
    return proc.returncode, output


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_no_color_means_no_escape_sequences(native_file, tmp_path):
    for args in (["--help"], ["analyze", str(native_file)],
                 ["excitation", "sweep", "-o", str(tmp_path / "s.csv"), "--nperseg", "1024"]):
        code, colour = _on_a_terminal(args, {})
        assert code == 0 and (b"\x1b[" in colour or args[0] == "excitation"), args  # styles...
        code, plain = _on_a_terminal(args, {"NO_COLOR": "1"})
        assert code == 0 and b"\x1b" not in plain, (args, plain[:300])  # ...but not these
        assert plain.replace(b"\r\n", b"\n").strip()


def test_verbose_prints_each_warning_once(native_file):
    for args in (["-v", "analyze", str(native_file)], ["analyze", str(native_file), "-v"]):
        res = run(*args, "--set", "sample_rate=130")
        assert res.returncode == 0
        assert res.stderr.count("differs from the plan's 130 Hz") == 1, res.stderr
        assert "warning: recording sample rate 125 Hz differs" in res.stderr
    res = run("-v", "analyze", str(native_file), "--set", "sample_rate=130", "--json")
    assert json.loads(res.stdout)["warnings"]  # with --json the log still tells (stderr)
    assert "differs from the plan's" in res.stderr


def test_quiet_and_verbose_after_the_command_name(tmp_path, native_file):
    sweep = ["excitation", "sweep", "-o", str(tmp_path / "s.csv"), "--nperseg", "1024"]
    res = run(*sweep)
    assert "warning:" in res.stderr
    for args in (["-q", *sweep], [*sweep, "-q"], [*sweep, "--quiet"]):
        res = run(*args)
        assert res.returncode == 0 and "flatness" in res.stdout and res.stderr == "", args
    res = run("simulate", str(EXAMPLES / "healthy.toml"), "-o", str(tmp_path / "q.h5"), "-q")
    assert res.returncode == 0 and res.stdout == "" and res.stderr == ""
    for args in ([*sweep, "-q", "-v"], ["-q", *sweep, "-v"], ["-v", *sweep, "--quiet"]):
        res = run(*args)
        assert res.returncode == 2 and "exclude each other" in res.stderr, args
    res = run("analyze", str(native_file), "-q", "--set", "sample_rate=130")
    assert res.returncode == 0 and "rms full" in res.stdout and res.stderr == ""


class FakeService:
    """What the robot-taking commands ask of the maintenance service, recorded."""

    def __init__(self):
        self.calls = []

    def open_store(self, db):
        return None

    def status(self, store, robot=None):
        self.calls.append(("status", robot))
        return []

    def indicator_history(self, store, robot, sensor, indicator):
        self.calls.append(("history", robot, sensor, indicator))
        return []

    def indicator_trend(self, store, robot, sensor, indicator):
        return None

    def set_baseline(self, store, robot, ids, last=5, **audit):
        self.calls.append(("baseline", robot, ids, last))
        return 7


def test_robot_is_an_option_everywhere_and_the_old_positional_still_works(monkeypatch):
    store = FakeService()
    monkeypatch.setattr("jointscope.cli.fleet._service", lambda: store)
    for new, old, call in (
            (["status", "--robot", "r1"], ["status", "r1"], ("status", "r1")),
            (["history", "--robot", "r1", "--sensor", "C"], ["history", "r1", "--sensor", "C"],
             ("history", "r1", "C", "rms_ratio:0-30")),
            (["baseline", "set", "--robot", "r1", "--last", "3"],
             ["baseline", "set", "r1", "--last", "3"], ("baseline", "r1", None, 3))):
        outputs = []
        for args in (new, old, [*new, "--json"], [*old, "--json"]):
            store.calls.clear()
            res = run(*args)
            assert res.returncode == 0 and store.calls == [call], (args, res.stderr)
            assert res.stderr == "", args  # the old form prints nothing extra
            outputs.append(res.stdout)
        assert outputs[0] == outputs[1] and outputs[2] == outputs[3], new
        command = new[:new.index("--robot")]
        text = run(*command, "--help").stdout
        assert "--robot" in text and "ROBOT" not in text and "robot_arg" not in text
        assert re.search(rf"Usage: \S+ {' '.join(command)} \[OPTIONS\]\s*$", text, re.M), text
        assert f"jointscope {' '.join(command)} --robot twin-1" in text  # the examples
    store.calls.clear()
    assert run("status").returncode == 0 and store.calls == [("status", None)]
    res = run("status", "--robot", "r1", "r2")
    assert res.returncode == 2 and "two robots" in res.stderr and store.calls[1:] == []
    res = run("history", "--sensor", "C")
    assert res.returncode == 2 and "--robot" in res.stderr
    for command in (["ingest"], ["report"]):
        assert "--robot" in run(*command, "--help").stdout


@pytest.fixture
def plain_table(tmp_path):
    """The native test as a CSV table, no sidecar: no sample rate anywhere in the file."""
    rec = linear_recording()
    path = tmp_path / "arm.csv"
    np.savetxt(path, np.column_stack([rec.samples(n) for n in rec.names]), delimiter=",",
               header=",".join(rec.names), comments="")
    return path


def test_plain_table_takes_the_plans_sample_rate(tmp_path, plain_table):
    plan = tmp_path / "plan.toml"
    plan.write_text("sample_rate = 125.0\n")
    res = run("analyze", str(plain_table), "--plan", str(plan), "--json")
    assert res.returncode == 0, res.stderr
    assert set(json.loads(res.stdout)["channels"]) == {"A", "B", "C"}
    (note,) = res.stderr.splitlines()
    assert note.startswith("note: ") and "plan's sample_rate, 125 Hz" in note
    assert run("-q", "analyze", str(plain_table), "--plan", str(plan)).stderr == ""
    res = run("analyze", str(plain_table))  # no plan: the error as before
    assert res.returncode == 2 and "no sample rate" in res.stderr
    explicit = run("analyze", str(plain_table), "--plan", str(plan), "--sample-rate", "125",
                   "--json")
    assert explicit.stderr == "" and json.loads(explicit.stdout) == json.loads(res_json(
        run("analyze", str(plain_table), "--plan", str(plan), "--json")))
    pytest.importorskip("matplotlib")
    pytest.importorskip("jinja2")
    target = tmp_path / "arm.html"
    res = run("report", str(plain_table), "--plan", str(plan), "-o", str(target), "--json")
    assert res.returncode == 0 and target.stat().st_size > 10_000, res.stderr
    assert "plan's sample_rate" in res.stderr


def res_json(res):
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_demo_shows_progress_from_the_start_and_takes_o(tmp_path, monkeypatch):
    """A spinner on stderr until the first week arrives (the baselines take ~30 s); none
    with -q or --json. run_demo is replaced by a quick stand-in."""
    calls = []

    class Week:
        def __init__(self, week):
            self.week = week

        def to_dict(self):
            return {"week": self.week, "fault": "elbow_friction",
                    "fault_level": 0.1 * self.week, "level": "O", "score": 1.0,
                    "located_joint": None, "located_by": None, "fault_kind": None,
                    "fault_size": None, "confidence": 0.0, "to_alarm_days": None,
                    "tests": [11, 12]}

    def fake_run_demo(out_dir, weeks=12, fault="elbow_friction", on_week=None,
                      model_free=False, on_baseline=None):
        calls.append(out_dir)
        rows = [Week(i + 1) for i in range(weeks)]
        for row in rows:
            if on_week is not None:
                on_week(row)
        return rows

    monkeypatch.setattr("jointscope.workflows.demo.run_demo", fake_run_demo)
    terminal = {"TTY_COMPATIBLE": "1", "NO_COLOR": "1"}
    res = run("demo", "-o", str(tmp_path / "d"), "--weeks", "2", "--no-report", env=terminal)
    assert res.returncode == 0, res.stderr
    assert calls == [tmp_path / "d"]
    assert "simulating the 5 baseline visits" in res.stderr
    assert "twin-1: elbow friction growing weekly" in res.stdout
    assert "jointscope status --db sqlite:///" in res.stdout
    for args in (["-q"], ["--json"]):
        res = run("demo", "--out", str(tmp_path / "e"), "--weeks", "2", "--no-report", *args,
                  env=terminal)
        assert res.returncode == 0 and "simulating" not in res.stderr, args
    assert [w["week"] for w in json.loads(res.stdout)["weeks"]] == [1, 2]
    assert re.search(r"--out\s+-o\s", run("demo", "--help").stdout)


def test_the_console_script_runs():
    res = script("--version")
    assert res.returncode == 0 and res.stdout == f"{__version__}\n"
    res = script("analyze", "--sample-rate", "x", "y.csv")
    assert res.returncode == 2 and res.stderr  # a usage error: exit 2


def test_ingest_names_the_missing_key_and_its_option(tmp_path):
    """The ingest contract: a recording without its excited joint or time is refused with
    one line naming the key and the option; with the options it is stored."""
    from jointscope import io
    from jointscope.recording import Recording
    from jointscope.sim.scenario import Scenario

    db = ["--db", f"sqlite:///{tmp_path / 'm.db'}"]
    assert run("db", "upgrade", *db).returncode == 0
    assert run("robot", "add", str(EXAMPLES / "robot_twin.toml"), *db).returncode == 0
    rec = Scenario(seed=3).simulate()  # no recorded_at
    bare = Recording(rec.channels, rec.data, rec.sample_rate,
                     {k: v for k, v in rec.metadata.items() if k != "excited_joint"})
    path = tmp_path / "bare.h5"
    io.write(bare, path)
    res = run("ingest", str(path), "--robot", "twin-1", *db)
    assert res.returncode == 2 and res.stdout == ""
    (line,) = res.stderr.splitlines()
    assert line.startswith("error: ") and "'excited_joint'" in line and "--excited-joint" in line
    res = run("ingest", str(path), "--robot", "twin-1", "--excited-joint", "elbow", *db)
    (line,) = res.stderr.splitlines()
    assert res.returncode == 2 and "'recorded_at'" in line and "--recorded-at" in line
    res = run("ingest", str(path), "--robot", "twin-1", "--excited-joint", "elbow",
              "--recorded-at", "2026-05-04T10:00:00+02:00", "--json", *db)
    assert res.returncode == 0, res.stderr
    test = json.loads(res.stdout)["test"]
    res = run("status", "--robot", "twin-1", "--json", *db)
    row = json.loads(res.stdout)["robots"][0]
    assert row["excited_joint"] == "elbow" and row["level"] is None
    from jointscope.monitor import service

    stored = service.test_summary(service.open_store(db[1]), test)
    assert stored.recorded_at.isoformat() == "2026-05-04T08:00:00+00:00"
