"""Fault signatures: which fault a change looks like — joint and kind — from its pattern.

A joint fault changes the whole arm's FRFs, so the *size* of the change does not say where
the fault is; its *pattern* does. Friction that sticks stiffens a joint and lifts the modes
it takes part in; backlash softens it and lowers them; a fault at the shoulder and one at the
elbow move different modes at different sensors. The pattern of a test is its change
feature vector: per sensor and frequency band, the coherence-weighted mean of the signed
deviation of ln|G| from the baseline mean in units of the baseline's scatter. For a
**session** — the tests of one maintenance visit, one per excited joint — the vectors of its
tests are concatenated and normalised to unit length.

A :class:`SignatureLibrary` holds one unit centroid per fault class (e.g. "elbow_backlash"),
made from simulated faults on the robot model's digital twin (a fleet disjoint from any
benchmark's), and classifies by the largest cosine similarity. It answers for the robot model
it was made for; other robots fall back to the chain rule of :mod:`jointscope.monitor.assess`.
The library of the built-in twin ships with the package (``monitor/data/twin-2link.npz``,
rebuilt by :func:`train_library`, ``python benchmarks/build_signatures.py``).
"""

from __future__ import annotations

import io as _io
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from jointscope.errors import StoreError
from jointscope.monitor.baseline import Baseline, _log_abs

if TYPE_CHECKING:
    from jointscope.monitor.quantify import SizeModel

#: Cosine similarity below which a change is not recognised as any fault of the library,
#: for a library that does not carry its own (:attr:`SignatureLibrary.recognised`; files
#: made before 2026-12-22). On the two-link benchmark every fault visit scores ≥ 0.74
#: (moderate and high ≥ 0.815), while a 30 % heavier payload or a 10 % softer link 2 —
#: changes, not joint faults — score 0.45–0.64 (validation.md).
RECOGNISED = 0.7
#: A library's own threshold (:func:`recognition_threshold`): the closest any non-fault
#: change of its training fleet came to one of its signatures, plus this margin — twice
#: the largest amount by which a benchmark fleet's changes came closer than the training
#: fleet's did, of six libraries (+0.051, the Panda's controller library; validation.md) …
RECOGNITION_MARGIN = 0.1
#: … and never below this floor: a cosine of 0.5 is 60° apart, as near to orthogonal as to
#: the class.
RECOGNITION_FLOOR = 0.5

#: Band edges of the change features [Hz]: 2 Hz wide from 0.5 Hz.
DEFAULT_EDGES = tuple(float(v) for v in np.arange(0.5, 52.0, 2.0))


def change_features(f: np.ndarray, frf: np.ndarray, coherence: np.ndarray,
                    baseline: Baseline, edges: Sequence[float] = DEFAULT_EDGES) -> np.ndarray:
    """Signed, band-averaged change of ln|G| against a baseline, in baseline σ.

    Parameters
    ----------
    f : ndarray, shape (n_freq,)
        [Hz]
    frf, coherence : ndarray, shape (n_sensors, n_freq)
        The test's FRFs (complex) and coherence, sensors in the baseline's order.
    baseline : Baseline
    edges : sequence of float
        Band edges [Hz].

    Returns
    -------
    ndarray, shape (n_sensors * (len(edges) - 1),)
        Sensor-major; a band with no usable line gives 0.
    """
    z = (_log_abs(frf) - baseline.log_mag_mean) / baseline.log_mag_std  # as score_test
    w = np.minimum(baseline.weight, coherence)
    ok = np.isfinite(z) & np.isfinite(w)
    z = np.where(ok, z, 0.0)
    w = np.where(ok, w, 0.0)
    edges = np.asarray(edges, dtype=float)
    band = np.searchsorted(edges, f, side="right") - 1  # band index of each line
    inside = (band >= 0) & (band < edges.size - 1)
    n_bands = edges.size - 1
    out = np.zeros((z.shape[0], n_bands))
    for s in range(z.shape[0]):
        num = np.bincount(band[inside], weights=(w[s] * z[s])[inside], minlength=n_bands)
        den = np.bincount(band[inside], weights=w[s][inside], minlength=n_bands)
        out[s] = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    return out.ravel()


def session_vector(features: Mapping[str, np.ndarray], excitations: Sequence[str]) -> np.ndarray:
    """Concatenate per-excitation features in ``excitations`` order (zeros where a session
    lacks one) and normalise to unit length."""
    size = next(iter(features.values())).size
    parts = [np.asarray(features.get(e, np.zeros(size)), dtype=float) for e in excitations]
    v = np.concatenate(parts)
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else v


@dataclass(frozen=True)
class Diagnosis:
    """What the change of a visit looks like, by the signature library.

    Attributes
    ----------
    fault : str
        The closest class, e.g. "elbow_backlash".
    joint, kind : str
        Its joint, and "friction" or "backlash".
    similarity : float
        Cosine similarity to the class centroid, in [-1, 1].
    margin : float
        Similarity minus the runner-up's.
    similarities : mapping of str to float
        Per class.
    library : str
        The robot model of the library.
    excitations : tuple of str
        The excited joints of the visit's tests that were compared.
    threshold : float
        The library's recognition threshold (:attr:`SignatureLibrary.recognised`).
    """

    fault: str
    joint: str
    kind: str
    similarity: float
    margin: float
    similarities: Mapping[str, float]
    library: str = ""
    excitations: tuple[str, ...] = ()
    threshold: float = RECOGNISED

    @property
    def recognised(self) -> bool:
        """The change looks like this fault (similarity ≥ the library's threshold)."""
        return self.similarity >= self.threshold

    @property
    def confidence(self) -> float:
        """The margin over the room the runner-up left: 1 when nothing else is close."""
        return float(self.margin / max(1 - (self.similarity - self.margin), 1e-9))

    def to_dict(self) -> dict:
        return {"method": "signature", "library": self.library, "fault": self.fault,
                "joint": self.joint, "kind": self.kind, "similarity": self.similarity,
                "margin": self.margin, "recognised": self.recognised,
                "threshold": self.threshold,
                "confidence": self.confidence, "similarities": dict(self.similarities),
                "excitations": list(self.excitations)}

    @classmethod
    def from_dict(cls, d: Mapping) -> Diagnosis:
        sim = float(d["similarity"])
        margin = d.get("margin")
        if margin is None:  # stored by an earlier version: recover it from the confidence
            c = float(d["confidence"])
            margin = c * (1 - sim) / (1 - c) if c < 1 else 0.0
        return cls(d["fault"], d["joint"], d["kind"], sim, float(margin),
                   dict(d.get("similarities") or {}), d.get("library", ""),
                   tuple(d.get("excitations") or ()),
                   float(d.get("threshold", RECOGNISED)))  # earlier versions: the constant


@dataclass(frozen=True, eq=False)
class SignatureLibrary:
    """Unit centroids of fault classes for one robot model.

    Attributes
    ----------
    model : str
        The robot model (RobotSpec.model) it was made for.
    sensors : tuple of str
        Sensor order of the features.
    excitations : tuple of str
        Excited joints, in the order their features are concatenated.
    edges : tuple of float
        Band edges [Hz].
    faults, joints, kinds : tuple of str
        Per class.
    centroids : ndarray, shape (n_classes, n_features)
        Unit vectors over the full session (every excitation).
    n_sessions : int
        Sessions each centroid was averaged from.
    sizes : SizeModel, optional
        The size relations fitted on these centroids (:mod:`jointscope.monitor.quantify`):
        they hold only with them, so they travel in the same file.
    prototypes : ndarray, shape (n_prototypes, n_features), optional
        Unit centroids of each class per training severity; with them a visit is compared
        with every prototype and a class's similarity is its nearest prototype's. Why: a
        fault's change pattern can turn with its size (a large gap at the UR5's last joint
        changes the FRFs as friction there does, a small one does not), and one centroid
        over all sizes then sits between the patterns. None: the centroids alone (files
        made before 2026-12-22).
    prototype_faults : tuple of str
        The class of each prototype.
    recognised : float
        The similarity from which a visit's change is taken for one of the library's faults:
        set by :func:`recognition_threshold` from the non-fault changes (a heavier tool, a
        heavier link) of the training fleet, which it keeps below; :data:`RECOGNISED` for
        a file made before 2026-12-22.
    """

    model: str
    sensors: tuple[str, ...]
    excitations: tuple[str, ...]
    edges: tuple[float, ...]
    faults: tuple[str, ...]
    joints: tuple[str, ...]
    kinds: tuple[str, ...]
    centroids: np.ndarray
    n_sessions: int
    sizes: SizeModel | None = None
    prototypes: np.ndarray | None = None
    prototype_faults: tuple[str, ...] = ()
    recognised: float = RECOGNISED

    def __post_init__(self) -> None:
        if not (isinstance(self.recognised, float) and 0.0 < self.recognised < 1.0):
            raise ValueError(f"its recognition threshold {self.recognised!r} is not a "
                             "number between 0 and 1")

    def classify(self, features: Mapping[str, np.ndarray]) -> Diagnosis:
        """Diagnose a session from its per-excitation feature vectors (``{excited joint:
        change_features(...)}``); excitations it lacks are left out of the comparison."""
        present = [e for e in self.excitations if e in features]
        if not present:
            raise ValueError(f"no features for any of {self.excitations}")
        n = self.centroids.shape[1] // len(self.excitations)
        cols = np.concatenate([np.arange(i * n, (i + 1) * n)
                               for i, e in enumerate(self.excitations) if e in features])
        v = session_vector({e: features[e] for e in present}, present)
        if self.prototypes is None:
            sims = _unit_rows(self.centroids[:, cols]) @ v
        else:  # a class is as near as its nearest prototype
            each = _unit_rows(self.prototypes[:, cols]) @ v
            owner = np.array([self.faults.index(f) for f in self.prototype_faults])
            sims = np.full(len(self.faults), -np.inf)
            np.maximum.at(sims, owner, each)
        order = np.argsort(sims)[::-1]
        best = int(order[0])
        margin = float(sims[best] - sims[order[1]]) if sims.size > 1 else float(sims[best])
        return Diagnosis(self.faults[best], self.joints[best], self.kinds[best],
                         float(sims[best]), margin,
                         {k: float(v) for k, v in zip(self.faults, sims, strict=True)},
                         library=self.model, excitations=tuple(present),
                         threshold=self.recognised)

    # -- persistence ---------------------------------------------------------------------

    def to_bytes(self) -> bytes:
        meta = {"model": self.model, "sensors": self.sensors, "excitations": self.excitations,
                "edges": self.edges, "faults": self.faults, "joints": self.joints,
                "kinds": self.kinds, "n_sessions": self.n_sessions,
                "recognised": self.recognised}
        if self.sizes is not None:
            meta["sizes"] = json.loads(self.sizes.to_json())
        arrays = {"centroids": self.centroids}
        if self.prototypes is not None:
            meta["prototype_faults"] = self.prototype_faults
            arrays["prototypes"] = self.prototypes
        buf = _io.BytesIO()
        np.savez_compressed(buf, meta=np.array(json.dumps(meta)), **arrays)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> SignatureLibrary:
        with np.load(_io.BytesIO(data), allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            centroids = z["centroids"]
            prototypes = z["prototypes"] if "prototypes" in z.files else None
        owners = tuple(meta.get("prototype_faults") or ())
        if prototypes is not None and (
                prototypes.ndim != 2 or prototypes.shape[0] != len(owners)
                or prototypes.shape[1] != centroids.shape[1]
                or not set(owners) <= set(meta["faults"])):
            raise ValueError("its prototypes do not match its classes")
        sizes = None
        if meta.get("sizes") is not None:
            from jointscope.monitor.quantify import SizeModel

            sizes = SizeModel.from_json(json.dumps(meta["sizes"]))
        return cls(model=meta["model"], sensors=tuple(meta["sensors"]),
                   excitations=tuple(meta["excitations"]), edges=tuple(meta["edges"]),
                   faults=tuple(meta["faults"]), joints=tuple(meta["joints"]),
                   kinds=tuple(meta["kinds"]), centroids=centroids,
                   n_sessions=int(meta["n_sessions"]), sizes=sizes, prototypes=prototypes,
                   prototype_faults=owners if prototypes is not None else (),
                   recognised=_threshold(meta.get("recognised", RECOGNISED)))

    def save(self, path: str | Path) -> None:
        Path(path).write_bytes(self.to_bytes())


def _threshold(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"its recognition threshold {value!r} is not a number")
    return float(value)


def _unit_rows(a: np.ndarray) -> np.ndarray:
    return a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)


def build_library(model: str, sensors: Sequence[str], excitations: Sequence[str],
                  sessions: Sequence[tuple[str, str, str, Mapping[str, np.ndarray]]],
                  edges: Sequence[float] = DEFAULT_EDGES,
                  severities: Sequence[str] | None = None) -> SignatureLibrary:
    """Average the unit session vectors of labelled faulty sessions into unit centroids.

    Parameters
    ----------
    sessions : sequence of (fault, joint, kind, {excited joint: features})
    severities : sequence of str, optional
        Each session's severity label: the library then also holds a prototype per class
        and severity (:class:`SignatureLibrary`).
    """
    classes: dict[str, list] = {}
    labels: dict[str, tuple[str, str]] = {}
    by_severity: dict[tuple[str, str], list] = {}
    for i, (fault, joint, kind, feats) in enumerate(sessions):
        v = session_vector(feats, excitations)
        classes.setdefault(fault, []).append(v)
        labels[fault] = (joint, kind)
        if severities is not None:
            by_severity.setdefault((fault, severities[i]), []).append(v)
    faults = tuple(sorted(classes))
    c = _unit_rows(np.stack([np.mean(classes[k], axis=0) for k in faults]))
    keys = sorted(by_severity)
    prototypes = (_unit_rows(np.stack([np.mean(by_severity[k], axis=0) for k in keys]))
                  if keys else None)
    return SignatureLibrary(model=model, sensors=tuple(sensors), excitations=tuple(excitations),
                            edges=tuple(float(e) for e in edges), faults=faults,
                            joints=tuple(labels[k][0] for k in faults),
                            kinds=tuple(labels[k][1] for k in faults), centroids=c,
                            n_sessions=min(len(v) for v in classes.values()),
                            prototypes=prototypes,
                            prototype_faults=tuple(k[0] for k in keys))


#: A robot model name with no shipped library: the twin registered as a robot jointscope
#: has no model of (``demo --model-free``, ``bench detection --model-free``).
UNMODELLED = "unmodelled-2link"


@lru_cache(maxsize=8)
def builtin_library(model: str) -> SignatureLibrary | None:
    """The shipped library of a robot model, or None (read once per process)."""
    name = f"{model}.npz"
    try:
        data = resources.files("jointscope.monitor").joinpath("data", name).read_bytes()
    except (FileNotFoundError, OSError):
        return None
    try:
        return SignatureLibrary.from_bytes(data)
    except (ValueError, KeyError, TypeError) as exc:
        raise StoreError(f"the signature library {name} is corrupt: {exc}") from None


#: Folders searched for a model's library file ``<model>.signatures.npz`` (after the
#: shipped ones): those in this environment variable (``os.pathsep``-separated), then
#: :func:`user_library_dir`.
LIBRARY_PATH_ENV = "JOINTSCOPE_SIGNATURES"


#: The response sensor sets a library can be made for, and the infix of their file names.
SENSOR_SETS = {"accelerometers": "", "controller": ".controller", "both": ".both"}
#: Which of a model's libraries a robot that has the sensors of several gets.
LIBRARY_PREFERENCE = ("both", "accelerometers", "controller")


def library_file_name(model: str, sensors: str = "accelerometers") -> str:
    """The file name of a model's library for a sensor set (:data:`SENSOR_SETS`):
    ``<model>.signatures.npz`` (accelerometers), ``<model>.controller.signatures.npz``
    (the controller's own signals), ``<model>.both.signatures.npz``."""
    return f"{model}{SENSOR_SETS[sensors]}.signatures.npz"


def user_library_dir() -> Path:
    """The user's library folder: ``$XDG_DATA_HOME/jointscope/signatures`` (default
    ``~/.local/share/jointscope/signatures``); ``jointscope signatures build --install``
    copies a library there."""
    root = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(root) / "jointscope" / "signatures"


def library_dirs() -> list[Path]:
    """The folders :func:`library_for` searches, in order."""
    env = os.environ.get(LIBRARY_PATH_ENV, "")
    return [Path(p) for p in env.split(os.pathsep) if p] + [user_library_dir()]


def find_library_file(model: str, sensors: str = "accelerometers") -> Path | None:
    """The first library file of a model and sensor set in :func:`library_dirs`, or None."""
    for folder in library_dirs():
        path = folder / library_file_name(model, sensors)
        if path.is_file():
            return path
    return None


def read_library(path: str | Path) -> SignatureLibrary:
    """A library file; StoreError naming it if it cannot be read."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError as exc:
        raise StoreError(f"cannot read the signature library {path}: "
                         f"{exc.strerror or exc}") from None
    return _read_library(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=16)
def _read_library(path: str, mtime: int, size: int) -> SignatureLibrary:
    try:
        return SignatureLibrary.from_bytes(Path(path).read_bytes())
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise StoreError(f"the signature library {path} is corrupt or unreadable: "
                         f"{exc}") from None


def library_for(spec) -> SignatureLibrary | None:
    """The signature library the engine uses for a robot (:class:`jointscope.robot.
    RobotSpec`), None if its model has none.

    The candidates are the model's libraries for each sensor set (:data:`SENSOR_SETS`):
    shipped with the package (``<model>.npz``, ``<model>.controller.npz``) or as files in
    the folders of :func:`library_dirs` (``jointscope signatures build`` writes them). Of
    those whose sensors the robot has, the first in :data:`LIBRARY_PREFERENCE` (the
    accelerometers' library before the controller's: with both at hand it met every target
    of the two-link benchmark, docs/validation.md); if the robot has none of their sensor
    sets, the model's first library (its classification then uses the sensors it shares).
    A file made for another model than its name says is not used.
    """
    if not spec.model:
        return None
    candidates = []
    for sensors, infix in SENSOR_SETS.items():
        lib = builtin_library(f"{spec.model}{infix}")
        if lib is None:
            path = find_library_file(spec.model, sensors)
            lib = None if path is None else read_library(path)
            if lib is not None and lib.model != spec.model:
                lib = None
        if lib is not None:
            candidates.append((sensors, lib))
    have = set(spec.sensor_names)
    usable = {sensors: lib for sensors, lib in candidates if set(lib.sensors) <= have}
    for sensors in LIBRARY_PREFERENCE:
        if sensors in usable:
            return usable[sensors]
    return candidates[0][1] if candidates else None


# -- training from a simulated fleet ----------------------------------------------------------


def _analysed_case(job):
    """Worker: simulate one case of a suite and analyse it with the plan of its excited
    joint (the suite's; the thesis's by default). Returns (case, TestResult)."""
    from jointscope.analysis import analyze

    suite, case = job
    return case, analyze(suite.simulate(case), suite.plan(case.excited))


def fleet_tests(suite, *, workers: int | None = None,
                on_test: Callable[[int, int], None] | None = None) -> Iterator:
    """Simulate and analyse every case of a fleet (:class:`jointscope.sim.fleet.Suite` or
    :class:`jointscope.sim.serial_fleet.SerialSuite`) on ``workers`` processes; yields
    (Case, TestResult) in the suite's order and calls ``on_test(done, total)`` after each."""
    todo = suite.cases()
    workers = workers or min(2, os.cpu_count() or 1)
    jobs = [(suite, c) for c in todo]
    pool = ProcessPoolExecutor(workers) if workers > 1 else None
    try:
        results = pool.map(_analysed_case, jobs, chunksize=4) if pool else map(
            _analysed_case, jobs)
        for done, item in enumerate(results, 1):
            yield item
            if on_test:
                on_test(done, len(todo))
    finally:
        if pool:
            pool.shutdown(cancel_futures=True)


@dataclass(frozen=True)
class TrainingVisit:
    """One faulty visit of a training fleet: its label, its true size and its change
    features (per excited joint, against its robot's own baseline).

    Attributes
    ----------
    robot : int
        The robot of the fleet (the groups of the size relations' held-out residuals).
    fault, joint, kind : str
        The fault class, its joint, and "friction" or "backlash".
    value : float
        The fault as the suite adds it: Coulomb torque [N·m] or added half-gap [rad].
    features : mapping of str to ndarray
        ``{excited joint: change_features(...)}``.
    severity : str
        The suite's severity label ("low", "moderate", "high").
    """

    robot: int
    fault: str
    joint: str
    kind: str
    value: float
    features: Mapping[str, np.ndarray]
    severity: str = ""


def training_visits(suite, *, workers: int | None = None,
                    on_test: Callable[[int, int], None] | None = None,
                    edges: Sequence[float] = DEFAULT_EDGES,
                    roles: tuple[str, ...] = ("fault",)) -> list[TrainingVisit]:
    """Simulate a training fleet and return its faulty visits' change features.

    Each robot's baseline is built from its tests of no role in ``roles``, as the store
    would. ``roles=("change",)``: the non-fault changes' visits instead (their joint and
    kind "").
    """
    from jointscope.monitor.stack import TestArrays, baseline_of

    sensors = suite.sensors
    healthy: dict[tuple[int, str], list[TestArrays]] = {}
    faulty: dict[tuple[int, int], dict] = {}
    for case, result in fleet_tests(suite, workers=workers, on_test=on_test):
        arrays = TestArrays.from_result(result, sensors)
        if case.role in roles:
            faulty.setdefault((case.robot, case.session), {"case": case})[case.excited] = arrays
        else:
            # Note: the non-fault changes (payload, link stiffness) of the suite count as
            # healthy here, as they did when the shipped library was made; they move the
            # baseline's mean a little and widen its scatter.
            healthy.setdefault((case.robot, case.excited), []).append(arrays)
    baselines = {key: baseline_of(tests) for key, tests in healthy.items()}
    visits = []
    for entry in faulty.values():
        case = entry["case"]
        feats = {e: change_features(entry[e].f, entry[e].frf, entry[e].coherence,
                                    baselines[(case.robot, e)], edges)
                 for e in suite.excitations}
        fault = case.role == "fault"
        visits.append(TrainingVisit(case.robot, case.fault,
                                    suite.fault_joint(case.fault) if fault else "",
                                    suite.fault_kind(case.fault) if fault else "",
                                    case.value, feats, case.severity))
    return visits


def recognition_threshold(library: SignatureLibrary, suite, *, workers: int | None = None,
                          on_test: Callable[[int, int], None] | None = None
                          ) -> tuple[float, list[float]]:
    """The library's recognition threshold from its training fleet's non-fault changes.

    ``suite.changes_only()`` — the training robots with their baseline visits and one
    visit per change that is not a joint fault (a heavier tool or payload, a heavier or
    softer link) — is simulated; each change visit is classified, and the threshold is
    the highest similarity any of them reaches plus :data:`RECOGNITION_MARGIN`, at least
    :data:`RECOGNITION_FLOOR`. Why per library: how close a structural change comes to a
    joint fault's pattern depends on the model and on the sensors (the UR5's forearm 20 %
    heavier reaches 0.74 with its accelerometers and 0.54 with its controller's signals,
    validation.md), so one constant is either too high for one or too low for another.

    Returns
    -------
    threshold : float
    similarities : list of float
        Each change visit's similarity to its closest class.
    """
    visits = training_visits(suite.changes_only(), workers=workers, on_test=on_test,
                             edges=library.edges, roles=("change",))
    if not visits:
        raise ValueError("the fleet has no non-fault changes to set the threshold with")
    sims = [library.classify(v.features).similarity for v in visits]
    return max(RECOGNITION_FLOOR, max(sims) + RECOGNITION_MARGIN), sims


def train_library(suite=None, *, workers: int | None = None,
                  on_test: Callable[[int, int], None] | None = None,
                  sizes: bool = False, by_severity: bool = True,
                  recognition: bool = False) -> SignatureLibrary:
    """Simulate a training fleet of the twin and make the signature library of its faults.

    Every faulty visit's change features (all its excitations) go into its class's
    centroid (with ``by_severity`` also into its class's prototype of that severity). With
    ``sizes``, the library also carries the size relations fitted on the same
    visits (:func:`jointscope.monitor.quantify.fit_sizes`; the suite gives each joint's
    rated torque). With ``recognition``, its recognition threshold is set from the same
    robots' non-fault changes (:func:`recognition_threshold`; ``on_test`` then counts on
    past the fleet's own tests). Default fleet: :func:`training_suite`.
    """
    suite = suite or training_suite()
    visits = training_visits(suite, workers=workers, on_test=on_test)
    lib = build_library(suite.model, suite.sensors, suite.excitations,
                        [(v.fault, v.joint, v.kind, v.features) for v in visits],
                        severities=[v.severity for v in visits] if by_severity else None)
    if sizes:
        from jointscope.monitor.quantify import fit_sizes

        lib = replace(lib, sizes=fit_sizes(lib, visits, suite.rated_torque))
    if recognition:
        done = suite.n_tests
        threshold, _ = recognition_threshold(
            lib, suite, workers=workers,
            on_test=None if on_test is None else lambda k, n: on_test(done + k, done + n))
        lib = replace(lib, recognised=threshold)
    return lib


def training_suite():
    """The fleet the shipped library of the twin is made from: disjoint from the detection
    benchmark's (other seed, so other robots and other noise)."""
    from jointscope.sim.fleet import Suite

    return Suite(n_robots=6, n_holdout=0, seed=777)
