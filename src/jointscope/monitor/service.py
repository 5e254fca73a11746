"""The maintenance service: load → engine → save, one transaction per operation.

Every front end — the CLI, the demo, the HTTP API and its workers — calls these functions
and nothing below them. Each opens one unit of work on the :class:`~jointscope.monitor.store.
Store`, reads what :func:`jointscope.monitor.engine.assess_test` needs, calls it and saves
its result; either everything an operation writes is committed or nothing is.

The ingest contract (docs/format.md, "What the engine reads"): a recording must say which
joint was excited, at which posture and when; each may instead be given by the caller
(``excited_joint=``, ``posture=``, ``recorded_at=``, the CLI's ``--excited-joint``,
``--posture``, ``--recorded-at``). Nothing is silently defaulted.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from jointscope.errors import IngestError, StoreError
from jointscope.monitor import journal
from jointscope.monitor.assess import LEVELS, Limits, robot_limits, trend
from jointscope.monitor.engine import (
    VISIT_HOURS,
    EngineTest,
    PartnerTest,
    assess_test,
    visit_partners,
)
from jointscope.monitor.maintenance import (
    AssessedPoint,
    ConditionAlert,
    MaintenanceEvent,
    awaiting_baseline,
    clean_note,
    condition_alerts,
)
from jointscope.monitor.quantify import sizes_for
from jointscope.monitor.results import (
    Assessment,
    IndicatorPoint,
    IndicatorTrend,
    StatusRow,
    TestSummary,
)
from jointscope.monitor.signatures import library_for
from jointscope.monitor.stack import SensorSpectra, TestArrays, baseline_of
from jointscope.monitor.store import (
    BaselineEntry,
    NewTest,
    Repository,
    RobotContents,
    Store,
    StoredBaseline,
)
from jointscope.plan import TestPlan
from jointscope.robot import RobotSpec


def open_store(url: str | None = None) -> Store:
    """The store at ``url`` (default: ``JOINTSCOPE_DB`` or ``sqlite:///jointscope.db``)."""
    return Store(url)


# -- robots ------------------------------------------------------------------------------------


def add_robot(store: Store, spec: RobotSpec) -> None:
    """Register a robot. ConfigError for limits that contradict each other, StoreError if
    its id exists."""
    robot_limits(spec)  # fail here, not at the first assessment
    with store.unit() as repo:
        repo.add_robot(spec)


def robot(store: Store, robot_id: str) -> RobotSpec:
    with store.read() as repo:
        return repo.robot(robot_id)


def robot_ids(store: Store) -> list[str]:
    with store.read() as repo:
        return repo.robot_ids()


@dataclass(frozen=True)
class RobotListing:
    """A registered robot as listed: id, model, joints in chain order, sensors in chain
    order, number of stored tests."""

    id: str
    model: str
    joints: tuple[str, ...]
    sensors: tuple[str, ...]
    tests: int

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "model": self.model, "joints": list(self.joints),
                "sensors": list(self.sensors), "tests": self.tests}


def robot_listing(store: Store) -> list[RobotListing]:
    """Every registered robot (what ``robot list`` and ``GET /robots`` show), in one read."""
    with store.read() as repo:
        out = []
        for rid in repo.robot_ids():
            spec = repo.robot(rid)
            out.append(RobotListing(rid, spec.model, tuple(spec.joint_names),
                                    tuple(s.name for s in spec.sensors_in_chain_order()),
                                    len(repo.tests(rid))))
        return out


# -- ingest ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TestIdentity:
    """What the engine reads of a recording's metadata, resolved (the ingest contract).

    Attributes
    ----------
    robot : str
    excited_joint : str
    posture : float
        [deg]
    recorded_at : datetime
        Time zone aware.
    """

    __test__ = False  # not a pytest test class

    robot: str
    excited_joint: str
    posture: float
    recorded_at: datetime


def resolve_identity(metadata: Mapping[str, Any], *, robot_id: str | None = None,
                     excited_joint: str | None = None, posture: float | None = None,
                     recorded_at: str | datetime | None = None) -> TestIdentity:
    """Resolve the ingest contract: each key from the argument, else from the recording's
    metadata; IngestError naming the key and the option that supplies it if neither has it.

    Parameters
    ----------
    metadata : mapping
        The recording's metadata (keys ``robot_id``, ``excited_joint``, ``posture_deg``,
        ``recorded_at``).
    recorded_at : str or datetime, optional
        ISO 8601 (a time without zone is UTC), or ``"now"``.
    """
    rid = robot_id if robot_id is not None else metadata.get("robot_id")
    if not rid or not isinstance(rid, str):
        raise IngestError("the recording names no robot (metadata key 'robot_id'): give "
                          "--robot ID (upload field robot_id)")
    joint = excited_joint if excited_joint is not None else metadata.get("excited_joint")
    if joint is None:
        raise IngestError("the recording does not say which joint was excited (metadata key "
                          "'excited_joint'): give --excited-joint NAME (upload field "
                          "excited_joint)")
    if not isinstance(joint, str) or not joint:
        raise IngestError(f"metadata key 'excited_joint' must be a joint name, got {joint!r}")
    angle = posture if posture is not None else metadata.get("posture_deg")
    if angle is None:
        raise IngestError("the recording does not give the test posture (metadata key "
                          "'posture_deg' [deg]): give --posture DEG (upload field "
                          "posture_deg)")
    if isinstance(angle, bool) or not isinstance(angle, int | float) \
            or not math.isfinite(angle):
        raise IngestError(f"metadata key 'posture_deg' must be a finite angle in degrees, "
                          f"got {angle!r}")
    when = recorded_at if recorded_at is not None else metadata.get("recorded_at")
    if when is None:
        raise IngestError("the recording does not say when it was recorded (metadata key "
                          "'recorded_at', ISO 8601): give --recorded-at TIME (or "
                          "--recorded-at now; upload field recorded_at)")
    return TestIdentity(rid, joint, float(angle), _parse_time(when))


def _parse_time(value: str | datetime) -> datetime:
    if isinstance(value, datetime):
        t = value
    elif isinstance(value, str) and value.strip().lower() == "now":
        t = datetime.now(UTC)
    elif isinstance(value, str):
        try:
            t = datetime.fromisoformat(value.strip())
        except ValueError:
            raise IngestError(f"metadata key 'recorded_at' must be an ISO 8601 time such as "
                              f"2026-01-05T08:00:00+00:00, got {value!r}") from None
    else:
        raise IngestError(f"metadata key 'recorded_at' must be an ISO 8601 time, got {value!r}")
    # Stored in UTC: SQLite keeps no zone, so a time kept with its own offset would read
    # back hours off.
    return t.astimezone(UTC) if t.tzinfo is not None else t.replace(tzinfo=UTC)


@dataclass(frozen=True)
class IngestOutcome:
    """A stored test and its assessment (None while its configuration has no baseline).

    ``reassessed``: the recording was stored before but never assessed (its configuration
    had no baseline then); it was assessed now instead of refused as a duplicate.
    """

    test: int
    robot: str
    assessment: Assessment | None
    reassessed: bool = False

    def to_dict(self) -> dict[str, Any]:
        a = self.assessment
        return {"test": self.test, "robot": self.robot, "reassessed": self.reassessed,
                "level": None if a is None else a.level,
                "located_joint": None if a is None else a.located_joint,
                "fault_kind": None if a is None else a.fault_kind,
                "kind_by": None if a is None else a.kind_method,
                "score": None if a is None else a.score}


def ingest_result(store: Store, result, recording: bytes, *, robot_id: str | None = None,
                  new_config: bool = False, excited_joint: str | None = None,
                  posture: float | None = None, recorded_at: str | datetime | None = None,
                  sensor_map: Mapping[str, str] | None = None,
                  assess: bool = True, recording_in_database: bool = True) -> IngestOutcome:
    """Store an analysed test and assess it, in one transaction.

    Parameters
    ----------
    result : TestResult
        The analysis (:func:`jointscope.analysis.analyze`) of ``recording``.
    recording : bytes
        The file as received (kept; its SHA-256 identifies the test).
    robot_id, excited_joint, posture, recorded_at
        The ingest contract's keys where the recording's metadata lacks them (see
        :func:`resolve_identity`).
    new_config : bool
        Accept a test configuration (excited joint, posture, plan) that no baseline of the
        robot has yet — its healthy tests, to make a baseline from.
    sensor_map : mapping of str to str, optional
        Recording channel name → the robot spec's sensor name, for recordings whose
        channels are named otherwise.
    assess : bool
        Assess the test after storing it (if its configuration has a baseline).
    recording_in_database : bool
        Keep ``recording``'s bytes in the database. The fleet service keeps them in its
        upload store under their SHA-256 and passes False: the database then holds the hash
        and size only (a test's row costs about 30 KB instead of the recording's size more).

    Raises
    ------
    IngestError
        A key of the contract is missing or bad, or the recording does not fit the robot.
    StoreError
        Unknown robot, the recording is stored already, or the database refuses.
    """
    ident = resolve_identity(result.metadata, robot_id=robot_id, excited_joint=excited_joint,
                             posture=posture, recorded_at=recorded_at)
    channels = _mapped_channels(result, sensor_map or {})
    with store.unit() as repo:
        spec = repo.robot(ident.robot)
        unknown = [n for n in channels if n not in spec.sensor_names]
        if unknown:
            raise IngestError(f"sensors {', '.join(unknown)} are not in robot "
                              f"{ident.robot!r}'s spec (sensors: "
                              f"{', '.join(spec.sensor_names)}); map channels to sensors with "
                              "--channel-map CHANNEL=SENSOR (upload field sensor_map)")
        if ident.excited_joint not in spec.joint_names:
            raise IngestError(f"excited joint {ident.excited_joint!r} is not a joint of robot "
                              f"{ident.robot!r} (joints: {', '.join(spec.joint_names)})")
        meta = {**dict(result.metadata), "excited_joint": ident.excited_joint,
                "posture_deg": ident.posture, "recorded_at": ident.recorded_at.isoformat()}
        first = next(iter(result.channels.values()))
        forms = {sensor_map.get(n, n) if sensor_map else n: c.frf.form
                 for n, c in result.channels.items() if c.frf.form != first.frf.form}
        new = NewTest(robot=ident.robot, recorded_at=ident.recorded_at,
                      excited_joint=ident.excited_joint, posture=ident.posture,
                      plan=result.plan.to_dict(), metadata=meta,
                      warnings=tuple(result.warnings), form=first.frf.form,
                      arrays=TestArrays.from_channels(result.f, channels, list(channels),
                                                     result.harmonic_f),
                      recording=recording, recording_in_database=recording_in_database,
                      forms=forms)
        stored = repo.baseline(ident.robot, new.config_key)
        if assess and stored is not None:
            # All or nothing: a test its baseline cannot score is not stored either.
            lacking = [n for n in stored.baseline.sensors if n not in channels]
            if lacking:
                raise IngestError(
                    f"the recording has no channels for sensors {', '.join(lacking)}, which "
                    f"baseline {stored.id} of this test configuration was made with; a test "
                    "is assessed on every baseline sensor (map differently named channels "
                    "with --channel-map CHANNEL=SENSOR, upload field sensor_map); nothing "
                    "was stored")
        if not new_config:
            keys = repo.baseline_keys(ident.robot)
            if keys and new.config_key not in keys:
                raise IngestError(
                    f"the test configuration of this recording ({ident.excited_joint} "
                    f"excited, posture {ident.posture:g}°, its plan) differs from every "
                    f"baseline of robot {ident.robot!r}; ingest its healthy tests with "
                    "--new-config (upload field new_config) and set a baseline for it first")
        existing = repo.test_with_recording(ident.robot, new.sha256)
        if existing is not None:
            # Stored before but never assessed (no baseline then): assess it now. A test
            # the baseline was made from is its reference, never assessed against it.
            own = stored is not None and existing in stored.test_ids
            if assess and not own and repo.assessment(existing) is None:
                a = _assess(repo, existing)
                if a is not None:
                    return IngestOutcome(existing, ident.robot, a, reassessed=True)
            raise StoreError(f"this recording is already stored as test {existing} of "
                             f"robot {ident.robot!r}")
        test_id = repo.add_test(new)
        assessment = _assess(repo, test_id) if assess else None
    return IngestOutcome(test_id, ident.robot, assessment)


def _mapped_channels(result, sensor_map: Mapping[str, str]):
    from jointscope.monitor.stack import SensorData

    unknown = [c for c in sensor_map if c not in result.channels]
    if unknown:
        raise IngestError(f"--channel-map names channels the recording does not have: "
                          f"{', '.join(unknown)} (channels: {', '.join(result.channels)})")
    out = {}
    for name, ch in result.channels.items():
        sensor = sensor_map.get(name, name)
        if sensor in out:
            raise IngestError(f"two channels map to sensor {sensor!r}")
        out[sensor] = SensorData(ch.frf.values, ch.htf, ch.frf.coherence, ch.indicators,
                                 ch.harmonics)
    return out


def ingest_file(store: Store, path: str | Path, plan: TestPlan | None = None, *,
                read_options: Mapping[str, Any] | None = None,
                **options: Any) -> IngestOutcome:
    """Read a recording file, analyse it with ``plan``, store and assess it (one
    transaction); ``read_options`` go to the reader (:func:`jointscope.io.read`: e.g. an
    MCAP file's ``mapping``, a table's ``sample_rate``), ``options`` as for
    :func:`ingest_result`."""
    from jointscope import io
    from jointscope.analysis import analyze

    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise StoreError(f"cannot read {path}: {exc.strerror}") from None
    recording = io.read(path, **dict(read_options or {}))
    return ingest_result(store, analyze(recording, plan), data, **options)


# -- assessment --------------------------------------------------------------------------------


def assess_stored(store: Store, test_id: int, limits: Limits | None = None
                  ) -> Assessment | None:
    """Assess a stored test against its configuration's baseline and store the assessment
    (None if the configuration has no baseline yet). ``limits`` default to the robot's own
    (its spec's ``[limits]``), else the engine's."""
    with store.unit() as repo:
        return _assess(repo, test_id, limits)


def _assess(repo: Repository, test_id: int, limits: Limits | None = None,
            baseline: StoredBaseline | None = None) -> Assessment | None:
    """Assess a stored test and store the assessment: against ``baseline``, by default the
    newest of its configuration (None, and nothing stored, if it has none)."""
    t = repo.test(test_id)
    spec = repo.robot(t.robot)
    limits = limits or robot_limits(spec)
    stored = baseline or repo.baseline(t.robot, t.config_key)
    if stored is None:
        return None
    if baseline is None and journal.retired(repo.s, t.robot, t.config_key, stored.id):
        return None  # repaired since: the test waits for the new baseline (record_repair)
    base = stored.baseline
    arrays = repo.test_arrays(test_id, base.sensors)
    bands = TestPlan.from_dict(t.plan).resolved_bands(float(arrays.f[-1]))
    baselines = {}
    candidates = []
    # A test made healthy reference is a partner only of another reference test: a test
    # of today is never paired with a baseline test (of this or an earlier baseline).
    members = repo.baseline_members(t.robot)
    for other in repo.tests_near(t.robot, t.recorded_at, VISIT_HOURS, t.config_key):
        if other.id in members and t.id not in members:
            continue
        if other.config_key not in baselines:
            baselines[other.config_key] = repo.baseline(t.robot, other.config_key)
        if baselines[other.config_key] is not None:
            candidates.append(other)
    partners = []
    for other in visit_partners(t.recorded_at, t.excited_joint, candidates):
        o_base = baselines[other.config_key].baseline
        partners.append(PartnerTest(other.id, other.excited_joint, other.recorded_at,
                                    repo.test_arrays(other.id, o_base.sensors), o_base))
    library = library_for(spec)
    a = assess_test(EngineTest(t.id, t.robot, t.excited_joint, t.recorded_at, arrays, bands,
                               t.warnings),
                    base, spec=spec, limits=limits, history=repo.score_history(test_id),
                    partners=partners, library=library, sizes=sizes_for(spec, library))
    repo.save_assessment(a, stored.id)
    return a


# -- baselines ---------------------------------------------------------------------------------


def set_baseline(store: Store, robot_id: str, test_ids: Sequence[int] | None = None,
                 last: int = 5, *, by: str = "", note: str = "") -> int:
    """Make a baseline from healthy tests: the given ones, or the last ``last`` tests of
    the robot's most recent configuration. Returns its id. The audit log records it
    (``by``: who; ``note``: why), in the same transaction."""
    note = clean_note(note, what="reason")
    with store.unit() as repo:
        tests = repo.tests(robot_id)
        if not tests:
            raise StoreError(f"robot {robot_id!r} has no tests to make a baseline from")
        by_id = {t.id: t for t in tests}
        if test_ids:
            repeated = sorted({i for i in test_ids if list(test_ids).count(i) > 1})
            if repeated:
                raise StoreError(f"tests {', '.join(map(str, repeated))} are given more than "
                                 "once; a baseline needs distinct tests")
            unknown = [i for i in test_ids if i not in by_id]
            if unknown:
                raise StoreError(f"tests {unknown} are not tests of robot {robot_id!r}")
            chosen = [by_id[i] for i in test_ids]
            if len({t.config_key for t in chosen}) > 1:
                raise StoreError("a baseline's tests must share one test configuration "
                                 "(excited joint, posture, plan)")
        else:
            key = tests[-1].config_key
            chosen = [t for t in tests if t.config_key == key][-last:]
        if len(chosen) < 2:
            raise StoreError("a baseline needs at least two tests of one configuration")
        spec = repo.robot(robot_id)
        present = repo.sensors_of(chosen[0].id)
        sensors = [x.name for x in spec.sensors_in_chain_order() if x.name in present]
        base = baseline_of([repo.test_arrays(t.id, sensors) for t in chosen])
        key = chosen[0].config_key
        baseline_id = repo.add_baseline(robot_id, key, [t.id for t in chosen], base)
        journal.add(repo.s, robot_id, key, "baseline", by, note,
                    tests=[t.id for t in chosen], baseline=baseline_id)
        # The configuration's tests that were waiting for a baseline are assessed now, in
        # recording order (each one's trend sees those before it), so none is left behind.
        members = {t.id for t in chosen}
        for t in tests:
            if t.config_key == key and t.id not in members and repo.assessment(t.id) is None:
                _assess(repo, t.id)
        return baseline_id


def baseline_tests(store: Store, test_id: int) -> list[int]:
    """Ids of the healthy tests behind the baseline a test is (or would be) scored
    against; empty if its configuration has none."""
    with store.read() as repo:
        t = repo.test(test_id)
        stored = repo.baseline(t.robot, t.config_key)
        return [] if stored is None else list(stored.test_ids)


# -- managing the database ---------------------------------------------------------------------
#
# Deleting keeps the history consistent: an assessment always refers to a baseline that
# exists and was made from tests that exist, and each assessment's trend and visit are
# those of the tests still stored. Whatever a deletion changes is re-assessed in the same
# transaction (docs/guide.md, "Managing the database").


@dataclass(frozen=True)
class BaselineDeletion:
    """A deleted baseline and what became of the assessments made against it.

    Attributes
    ----------
    baseline : BaselineEntry
        The baseline as it was.
    replacement : int or None
        The baseline its configuration's tests are now assessed against: the previous one
        of the configuration (else the next one); None if it was the only one.
    reassessed : tuple of int
        Tests re-assessed, in recording order: those assessed against the deleted baseline
        and its own tests (against ``replacement``), and the later tests of the
        configuration and the visit partners in others (against their own baselines: their
        trend or visit saw the changed scores).
    unassessed : tuple of int
        Tests whose assessment was removed because no baseline of their configuration is
        left: they wait for one, as tests do before the first (``set_baseline`` assesses
        them).
    """

    baseline: BaselineEntry
    replacement: int | None
    reassessed: tuple[int, ...]
    unassessed: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"baseline": self.baseline.to_dict(), "replacement": self.replacement,
                "reassessed": list(self.reassessed), "unassessed": list(self.unassessed)}


@dataclass(frozen=True)
class TestDeletion:
    """A deleted test.

    Attributes
    ----------
    test : TestSummary
        The test as it was.
    recording_deleted : bool
        Its recording was deleted too (False: another test, perhaps of another robot, has
        the same recording, which stays).
    baselines : tuple of BaselineDeletion
        The baselines made from it, deleted with it.
    reassessed : tuple of int
        Tests re-assessed because their trend or visit included it, in recording order.
    """

    __test__ = False  # not a pytest test class

    test: TestSummary
    recording_deleted: bool
    baselines: tuple[BaselineDeletion, ...]
    reassessed: tuple[int, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"test": self.test.to_dict(), "recording_deleted": self.recording_deleted,
                "baselines": [b.to_dict() for b in self.baselines],
                "reassessed": list(self.reassessed)}


def list_baselines(store: Store, robot_id: str | None = None) -> list[BaselineEntry]:
    """The baselines of one robot (or of all), by robot and age, oldest first."""
    with store.read() as repo:
        return repo.baseline_entries(robot_id)


def baseline_entry(store: Store, baseline_id: int) -> BaselineEntry:
    """One baseline as listed (StoreError if there is none)."""
    with store.read() as repo:
        return repo.baseline_entry(baseline_id)


def baselines_of_test(store: Store, test_id: int) -> list[BaselineEntry]:
    """The baselines made from a test (deleting the test deletes them too)."""
    with store.read() as repo:
        return repo.baselines_with_test(test_id)


def delete_baseline(store: Store, baseline_id: int) -> BaselineDeletion:
    """Delete a baseline, in one transaction.

    The assessments made against it are re-assessed against the previous baseline of its
    configuration (if it was the first, the next one), and so are its own tests, which are
    ordinary tests once it is gone; with no baseline left, their assessments are removed
    and the tests wait for a new one. Later tests of the configuration (their trend) and
    other configurations' tests of the same visits are re-assessed against their own
    baselines.
    """
    with store.unit() as repo:
        return _delete_baseline(repo, repo.baseline_entry(baseline_id), frozenset())


def delete_test(store: Store, test_id: int, *, with_baselines: bool = False) -> TestDeletion:
    """Delete a test — its spectra, indicators, assessment and, unless another test has
    it too, its recording — in one transaction.

    A test a baseline was made from is deleted only with ``with_baselines``, and then the
    baselines go too (see :func:`delete_baseline`; their tests are re-assessed against a
    baseline the test is not in). The later tests of its configuration and the tests of
    its visit are re-assessed, since their trend and visit included it.

    Raises
    ------
    StoreError
        No such test, or a baseline was made from it and ``with_baselines`` is False.
    """
    with store.unit() as repo:
        t = repo.test(test_id)
        made = repo.baselines_with_test(test_id)
        if made and not with_baselines:
            ids = ", ".join(str(b.id) for b in made)
            raise StoreError(
                f"test {test_id} is one of the tests baseline{'s' * (len(made) > 1)} {ids} of "
                f"robot {t.robot!r} {'were' if len(made) > 1 else 'was'} made from; delete "
                "the baseline too (--with-baselines: the tests assessed against it are then "
                "re-assessed against the previous baseline), or delete it first "
                "('jointscope baseline delete ID'); nothing was deleted")
        starts = _visit_starts(repo, t.robot, [t])
        recording_deleted = repo.delete_test(test_id)
        going = frozenset(b.id for b in made)
        gone = tuple(_delete_baseline(repo, repo.baseline_entry(b.id), going) for b in made)
        return TestDeletion(t, recording_deleted, gone,
                            _reassess(repo, t.robot, starts, {}))


def robot_contents(store: Store, robot_id: str) -> RobotContents:
    """What the database holds of a robot (what :func:`remove_robot` deletes)."""
    with store.read() as repo:
        return repo.robot_contents(robot_id)


def remove_robot(store: Store, robot_id: str) -> RobotContents:
    """Remove a robot with its tests, spectra, indicators, baselines and assessments, in
    one transaction; its recordings go too unless another robot's test has the same one.
    Returns what was deleted."""
    with store.unit() as repo:
        return repo.remove_robot(robot_id)


def _delete_baseline(repo: Repository, entry: BaselineEntry,
                     going: frozenset[int]) -> BaselineDeletion:
    """Delete one baseline and re-assess what depended on it; ``going``: baselines being
    deleted in the same operation, never chosen as the replacement."""
    others = [b for b in repo.baseline_entries(entry.robot)
              if b.config_key == entry.config_key and b.id != entry.id and b.id not in going]
    earlier = [b for b in others if b.id < entry.id]
    replacement = earlier[-1] if earlier else (others[0] if others else None)
    tests = repo.tests(entry.robot, entry.config_key)
    orphaned = [t for t in tests if repo.assessment_baseline(t.id) == entry.id]
    repo.delete_baseline(entry.id)  # with the assessments made against it
    if replacement is None:
        # Nothing to assess them against: they wait, as before the first baseline. Other
        # configurations' tests that had them as visit partners are re-assessed.
        starts = _visit_starts(repo, entry.robot, orphaned)
        starts.pop(entry.config_key, None)
        return BaselineDeletion(entry, None, _reassess(repo, entry.robot, starts, {}),
                                tuple(t.id for t in orphaned))
    # Its own tests were never assessed while it stood; now they are ordinary tests.
    waiting = [t for t in tests if t.id in entry.test_ids
               and repo.assessment_baseline(t.id) is None]
    moved = orphaned + waiting
    return BaselineDeletion(entry, replacement.id,
                            _reassess(repo, entry.robot, _visit_starts(repo, entry.robot, moved),
                                      {t.id: replacement.id for t in moved}), ())


def _visit_starts(repo: Repository, robot_id: str,
                  changed: Sequence[TestSummary]) -> dict[str, datetime]:
    """Per configuration, the earliest test whose assessment a change of ``changed`` can
    alter: the changed tests themselves (and, through the trend, every later test of their
    configuration), and the tests of other configurations in their visits."""
    starts: dict[str, datetime] = {}

    def earliest(key: str, when: datetime) -> None:
        starts[key] = min(starts.get(key, when), when)

    window = VISIT_HOURS * 3600.0
    everyone = repo.tests(robot_id) if changed else []
    for t in changed:
        earliest(t.config_key, t.recorded_at)
        for o in everyone:
            if o.config_key != t.config_key and \
                    abs((o.recorded_at - t.recorded_at).total_seconds()) <= window:
                earliest(o.config_key, o.recorded_at)
    return starts


def _reassess(repo: Repository, robot_id: str, starts: Mapping[str, datetime],
              targets: Mapping[int, int]) -> tuple[int, ...]:
    """Re-assess, in recording order (each trend sees the new scores before it), the
    robot's tests of each configuration in ``starts`` recorded from its time on: those in
    ``targets`` against the baseline id given there, the other assessed ones against the
    baseline they were assessed against. A baseline's own tests are not assessed against
    it. Returns the ids re-assessed."""
    done = []
    baselines: dict[int, StoredBaseline] = {}
    for t in repo.tests(robot_id):
        start = starts.get(t.config_key)
        if start is None or t.recorded_at < start:
            continue
        bid = targets[t.id] if t.id in targets else repo.assessment_baseline(t.id)
        if bid is None:
            continue
        if bid not in baselines:
            baselines[bid] = repo.stored_baseline(bid)
        if t.id in baselines[bid].test_ids:
            continue
        _assess(repo, t.id, baseline=baselines[bid])
        done.append(t.id)
    return tuple(done)


# -- reading -----------------------------------------------------------------------------------


def test_summary(store: Store, test_id: int) -> TestSummary:
    with store.read() as repo:
        return repo.test(test_id)


def tests(store: Store, robot_id: str, config: str | None = None) -> list[TestSummary]:
    with store.read() as repo:
        return repo.tests(robot_id, config)


def assessment(store: Store, test_id: int) -> Assessment | None:
    with store.read() as repo:
        return repo.assessment(test_id)


def assessments(store: Store, robot_id: str, config: str | None = None) -> list[Assessment]:
    with store.read() as repo:
        return repo.assessments(robot_id, config)


def indicators(store: Store, test_id: int) -> dict[str, dict[str, float | None]]:
    with store.read() as repo:
        return repo.indicators(test_id)


def spectra(store: Store, test_id: int, sensor: str) -> SensorSpectra:
    with store.read() as repo:
        return repo.spectra(test_id, sensor)


def test_arrays(store: Store, test_id: int) -> TestArrays:
    """A test's spectra and indicators stacked over its sensors, in chain order."""
    with store.read() as repo:
        t = repo.test(test_id)
        present = repo.sensors_of(test_id)
        order = [x.name for x in repo.robot(t.robot).sensors_in_chain_order()
                 if x.name in present]
        return repo.test_arrays(test_id, order)


def recording_bytes(store: Store, test_id: int) -> bytes:
    """The recording of a test as received; StoreError if the fleet service keeps it in its
    upload store instead (:func:`ingest_result` with ``recording_in_database=False``)."""
    with store.read() as repo:
        return repo.recording_bytes(test_id)


def test_of_recording(store: Store, robot_id: str, sha256: str) -> int | None:
    """The id of the robot's test of the recording with this SHA-256, if stored."""
    with store.read() as repo:
        return repo.test_with_recording(robot_id, sha256)


def status(store: Store, robot_id: str | None = None) -> list[StatusRow]:
    """Per robot and test configuration, the latest assessment."""
    with store.read() as repo:
        if robot_id:
            repo.robot(robot_id)
        out = []
        for rid in [robot_id] if robot_id else repo.robot_ids():
            for key in repo.config_keys(rid):
                a = repo.latest_assessment(rid, key)
                excited = a.excited_joint if a is not None else repo.tests(rid, key)[0] \
                    .excited_joint
                repair = _awaiting(repo, rid, key)
                if repair is not None:  # the condition before the repair is not current
                    out.append(StatusRow(rid, key, excited, None, repair.at.isoformat()))
                else:
                    out.append(StatusRow(rid, key, excited, a))
        return out


def indicator_history(store: Store, robot_id: str, sensor: str,
                      indicator: str) -> list[IndicatorPoint]:
    """One indicator at one sensor over the robot's tests, in recording order, with the
    robust z-score (value − baseline median) / baseline σ where the test's configuration
    has a baseline."""
    with store.read() as repo:
        spec = repo.robot(robot_id)
        spec.sensor(sensor)
        rows = repo.indicator_values(robot_id, sensor, indicator)
        if not rows and repo.tests(robot_id):
            raise StoreError(f"no indicator {indicator!r} stored; keys look like "
                             "'rms_ratio:0-30'")
        reference: dict[str, tuple[float, float] | None] = {}
        members: dict[str, tuple[int, ...]] = {}
        for key in {t.config_key for t, _ in rows}:
            stored = repo.baseline(robot_id, key)
            reference[key] = None
            members[key] = () if stored is None else stored.test_ids
            if stored is not None:
                b = stored.baseline
                if sensor in b.sensors and indicator in b.indicator_names:
                    i, k = b.sensors.index(sensor), b.indicator_names.index(indicator)
                    reference[key] = (float(b.centre[i, k]), float(b.spread[i, k]))
    out = []
    for t, value in rows:
        ref = reference[t.config_key]
        z = None
        if ref is not None and value is not None and np.isfinite(ref[1]) and ref[1] > 0:
            z = (value - ref[0]) / ref[1]
        out.append(IndicatorPoint(t.id, t.recorded_at.isoformat(), t.excited_joint,
                                  t.config_key, value, z, t.id in members[t.config_key]))
    return out


def indicator_trend(store: Store, robot_id: str, sensor: str, indicator: str,
                    limits: Limits | None = None) -> IndicatorTrend | None:
    """Theil–Sen trend of an indicator's |z| over the recent tests of the latest test's
    configuration, with the projected days until |z| reaches the alert and the alarm
    limits (None with fewer than three scored tests)."""
    limits = limits or Limits()
    # The trend of a change: the baseline's own tests are its reference, not points of it.
    history = [h for h in indicator_history(store, robot_id, sensor, indicator)
               if h.z is not None and not h.in_baseline]
    if not history:
        return None
    key = history[-1].config
    mine = [h for h in history if h.config == key]
    t0 = datetime.fromisoformat(mine[-1].recorded_at)
    days = [(datetime.fromisoformat(h.recorded_at) - t0).total_seconds() / 86400 for h in mine]
    # Friction can push an indicator either way: trend the distance from the centre.
    tr = trend(days, [abs(h.z) for h in mine], limits, min_span=limits.min_trend_days)
    return None if tr is None else IndicatorTrend(key, len(mine), tr)


# -- maintenance: acknowledgements, repairs, the audit log ---------------------------------------


def _awaiting(repo: Repository, robot_id: str, key: str) -> MaintenanceEvent | None:
    """The repair of a configuration whose new baseline is not set yet (None if none)."""
    repairs = journal.events(repo.s, robot_id, key, kinds=("repaired",), limit=1)
    if not repairs:
        return None
    stored = repo.baseline(robot_id, key)
    return awaiting_baseline(None if stored is None else stored.id, repairs)


def awaiting_baselines(store: Store, robot_id: str) -> dict[str, MaintenanceEvent]:
    """Per configuration of the robot that was repaired and has no baseline since, the
    repair: its tests are not assessed until a baseline is made from tests after it."""
    with store.read() as repo:
        out = {}
        for key in repo.config_keys(robot_id):
            repair = _awaiting(repo, robot_id, key)
            if repair is not None:
                out[key] = repair
        return out


def _alerts_of(repo: Repository, robot_id: str, key: str) -> list[ConditionAlert]:
    history = repo.assessments(robot_id, key)
    if not history:
        return []
    points = [AssessedPoint(a.test, datetime.fromisoformat(a.recorded_at), a.level,
                            repo.assessment_baseline(a.test) or 0) for a in history]
    events = journal.events(repo.s, robot_id, key, kinds=("acknowledged", "repaired"))
    return condition_alerts(robot_id, key, history[-1].excited_joint, points, events)


def alerts(store: Store, robot_id: str | None = None, *,
           include_closed: bool = True) -> list[ConditionAlert]:
    """The condition alerts of a robot (or of all): per configuration, each run of
    assessed tests above O, open until a test is O again or a repair is recorded
    (:mod:`jointscope.monitor.maintenance`). Open ones first, worst level first, then
    oldest first; closed ones newest first."""
    with store.read() as repo:
        found = []
        for rid in [robot_id] if robot_id else repo.robot_ids():
            repo.robot(rid)
            for key in repo.config_keys(rid):
                found += _alerts_of(repo, rid, key)
    opened = sorted((a for a in found if a.status == "open"),
                    key=lambda a: (-LEVELS.index(a.level), a.opened_at))
    closed = sorted((a for a in found if a.status != "open"),
                    key=lambda a: a.closed_at or a.opened_at, reverse=True)
    return opened + (closed if include_closed else [])


def acknowledge_alert(store: Store, robot_id: str, test_id: int, note: str = "", *,
                      by: str) -> MaintenanceEvent:
    """Acknowledge the open alert a test belongs to (who, when, a note), in one
    transaction.

    Parameters
    ----------
    test_id : int
        Any test of the alert (usually its first).
    by : str
        Who (a user's name; an API token's id and name).

    Raises
    ------
    StoreError
        No such robot or test, the test is in no open alert, or the note is too long.
    """
    note = clean_note(note)
    with store.unit() as repo:
        repo.robot(robot_id)
        t = repo.test(test_id)
        if t.robot != robot_id:
            raise StoreError(f"test {test_id} is not a test of robot {robot_id!r}")
        alert = next((a for a in _alerts_of(repo, robot_id, t.config_key)
                      if a.status == "open" and test_id in a.tests), None)
        if alert is None:
            raise StoreError(f"test {test_id} of robot {robot_id!r} is in no open alert "
                             "(its level is O, it is not assessed, or a repair closed it)")
        return journal.add(repo.s, robot_id, t.config_key, "acknowledged", by, note,
                           tests=[alert.first_test], level=alert.level)


def record_repair(store: Store, robot_id: str, config: str, note: str, *, by: str,
                  at: datetime | None = None) -> MaintenanceEvent:
    """Record that a configuration's joint drive was repaired, in one transaction.

    The repair closes the configuration's open alert and retires its baseline: the tests
    recorded after it are not assessed until a baseline is made from them (the new
    healthy reference; :func:`set_baseline`), and :func:`status` shows the configuration
    as repaired, awaiting that baseline.

    Parameters
    ----------
    config : str
        The test configuration's key, or a unique prefix of it (at least 6 characters).
    note : str
        What was done (required).
    by : str
        Who.
    at : datetime, optional
        When (default: now).

    Raises
    ------
    StoreError
        No such robot or configuration, or no note.
    """
    note = clean_note(note, required=True, what="note of what was repaired")
    with store.unit() as repo:
        repo.robot(robot_id)
        keys = repo.config_keys(robot_id)
        match = [k for k in keys if k == config] or \
            ([k for k in keys if k.startswith(config)] if len(config) >= 6 else [])
        if len(match) != 1:
            raise StoreError(f"robot {robot_id!r} has no test configuration {config!r} "
                             f"(configurations: {', '.join(k[:10] for k in keys) or 'none'})")
        stored = repo.baseline(robot_id, match[0])
        return journal.add(repo.s, robot_id, match[0], "repaired", by, note,
                           baseline=None if stored is None else stored.id,
                           at=None if at is None else _parse_time(at))


def maintenance_events(store: Store, robot_id: str | None = None, *,
                       limit: int | None = 200) -> list[MaintenanceEvent]:
    """The audit log, newest first: baselines set (which tests, why), alerts
    acknowledged, repairs recorded — who and when."""
    with store.read() as repo:
        if robot_id is not None:
            repo.robot(robot_id)
        return journal.events(repo.s, robot_id, limit=limit)


__all__ = ["BaselineDeletion", "IngestOutcome", "TestDeletion", "TestIdentity",
           "acknowledge_alert", "add_robot", "alerts", "assess_stored", "assessment",
           "assessments", "awaiting_baselines", "baseline_entry", "baseline_tests",
           "baselines_of_test", "delete_baseline", "delete_test", "indicator_history",
           "indicator_trend", "indicators", "ingest_file", "ingest_result", "list_baselines",
           "maintenance_events", "open_store", "record_repair", "recording_bytes", "remove_robot",
           "resolve_identity", "robot", "robot_contents", "robot_ids", "robot_limits",
           "set_baseline", "spectra", "status", "test_arrays", "test_of_recording",
           "test_summary", "tests"]
