"""Every bad input of the corpus (tests/badinput/corpus.py) through the CLI: exit code 2,
exactly one ``error:`` line on stderr, no traceback, and no row changed in any table of the
database the command was pointed at (``JOINTSCOPE_DB``).

In-process (Typer's CliRunner) for speed; a few run the console script as a subprocess,
to check the real process the same way."""

import shutil

import pytest

from jointscope import io
from jointscope.monitor import service
from jointscope.monitor.store import Store
from jointscope.sim.scenario import Scenario
from tests.badinput.corpus import BAG_MAPPING, World, bag_of, corpus
from tests.badinput.rows import row_counts
from tests.badinput.runner import assert_one_error, run, script

CASES = corpus()

#: Defects the corpus found in files these tests may not change: expected to fail (strict:
#: once fixed, the case passes and the mark must go). None left since 2026-12-15 (a UFF
#: file cut inside a dataset and a damaged MCAP chunk are now errors).
KNOWN_DEFECTS: dict[str, str] = {}

#: Run as a real subprocess too: one of each kind.
SUBPROCESS = {"plan/syntax/analyze", "reader/h5/truncated-0.47", "reader/mcap/garbage",
              "--db/refused-port/status", "directory/ingest", "unreadable/analyze",
              "usage/unknown-option", "command/ingest-duplicate"}


def _table(rec) -> tuple[str, str]:
    """A recording as a plain CSV table and its TOML sidecar."""
    names = [c.name for c in rec.channels]
    rows = "\n".join(",".join(f"{v:.6g}" for v in col) for col in rec.data.T)
    side = "sample_rate = 125.0\n" + "".join(
        f'[[channels]]\nname = "{c.name}"\nrole = "{c.role}"\n' for c in rec.channels)
    return ",".join(names) + "\n" + rows + "\n", side


@pytest.fixture(scope="module")
def world(tmp_path_factory, robot_spec):
    folder = tmp_path_factory.mktemp("world")
    url = f"sqlite:///{folder / 'world.db'}"
    paths = []
    for i in range(4):
        rec = Scenario(seed=90 + i, recorded_at=f"2026-07-0{i + 1}T08:00:00+00:00").simulate()
        paths.append(folder / f"w{i}.h5")
        io.write(rec, paths[-1])
    with Store(url) as s:
        s.upgrade()
        service.add_robot(s, robot_spec)
        for p in paths[:3]:
            service.ingest_file(s, p, robot_id="twin-1")
        service.set_baseline(s, "twin-1", [1, 2])
    rec = io.read(paths[3])
    table, side = _table(rec)
    io.write(rec, folder / "fresh.uff")
    return url, World(folder=folder, fresh=paths[3], stored=paths[2],
                      h5_bytes=paths[3].read_bytes(), table_text=table, sidecar_text=side,
                      mcap_bytes=bag_of(rec), mapping_text=BAG_MAPPING,
                      uff_bytes=(folder / "fresh.uff").read_bytes())


def test_the_valid_inputs_are_valid(world, tmp_path):
    """The world's files analyse cleanly: each case's one bad thing is what fails it."""
    _, w = world
    files = {"f.h5": w.h5_bytes, "f.uff": w.uff_bytes, "f.mcap": w.mcap_bytes}
    for name, data in files.items():
        path = tmp_path / name
        path.write_bytes(data)
        extra = ["--mapping", tmp_path / "m.toml"] if name.endswith(".mcap") else []
        (tmp_path / "m.toml").write_text(w.mapping_text)
        res = run("analyze", path, *extra, "--json")
        assert res.returncode == 0, (name, res.stderr)
    (tmp_path / "t.csv").write_text(w.table_text)
    (tmp_path / "t.csv.toml").write_text(w.sidecar_text)
    res = run("analyze", tmp_path / "t.csv", "--json")
    assert res.returncode == 0, res.stderr


def test_the_corpus_is_large_and_covers_every_kind():
    kinds = {c.id.split("/")[0] for c in CASES}
    assert {"plan", "scenario", "robot-spec", "mapping", "sidecar", "reader", "--set",
            "command", "--db", "missing", "directory", "unreadable"} <= kinds
    assert len(CASES) >= 100
    assert {c.id.split("/")[1] for c in CASES if c.id.startswith("reader/")} \
        >= {"h5", "csv", "uff", "mcap"}


@pytest.mark.parametrize("case", [
    pytest.param(c, id=c.id, marks=[pytest.mark.xfail(strict=True, reason=KNOWN_DEFECTS[c.id])]
                 if c.id in KNOWN_DEFECTS else []) for c in CASES])
def test_bad_input_is_one_error_line_and_changes_nothing(case, world, tmp_path):
    url, w = world
    args = [str(a) for a in case.build(tmp_path, w)]
    before = row_counts(url)
    env = {"JOINTSCOPE_DB": url}
    res = run(*args, env=env)
    assert_one_error(res, case.says)
    if case.id in SUBPROCESS:
        assert_one_error(script(*args, env=env), case.says)
    assert row_counts(url) == before
    shutil.rmtree(tmp_path, ignore_errors=True)  # sockets and big files go at once
