"""The size of a located fault in physical units: added friction torque, backlash gap.

A change score says "much changed" in baseline σ and saturates; a planner needs "about
1.5 N·m more friction at the elbow" to compare with the drive's catalogue. For a visit the
signature library has recognised, the size comes from how far the visit's change pattern
extends along its fault class's signature: the projection x = v·c of the (unnormalised)
change-feature vector v on the class's unit centroid c. On the model's twin, x grows as a
power of the fault's size (log-log linear over friction at 2–15 % of rated torque and
backlash at 0.2–1.5 catalogue gaps; docs/method.md §9), so

    ln(size) = a + b·ln(x),

fitted per fault class on a simulated training fleet of the model (scattered robots, each
with its own baseline), its residual corrected by a ridge regression on the visit's whole
change-feature vector (:func:`fit_relation`: a robot unlike the training ones shifts x as a
larger or smaller fault would, and the change's shape tells the two apart), with a normal
prediction interval from the leave-one-robot-out residuals as the 90 % interval. Outside
the range of x seen in training the estimate is
withheld (``None``, with the reason) rather than extrapolated. Only visits located by their
signature get a size: without a recognised class there is no calibrated relation.

The relation of each model is stored beside its signature library as JSON
(``monitor/data/<model>.size.json``), made by :func:`train_sizes`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

from jointscope.errors import StoreError
from jointscope.monitor.signatures import Diagnosis, SignatureLibrary, TrainingVisit

#: How far beyond the training range of the projection an estimate is still given.
RANGE_MARGIN = 1.25
#: Arcminutes per radian.
ARCMIN = 60 * 180 / math.pi


@dataclass(frozen=True)
class FaultSize:
    """The estimated size of a located fault.

    Attributes
    ----------
    kind : str
        "friction" or "backlash".
    joint : str
    value, low, high : float
        The estimate and its 90 % interval, in ``unit``: added Coulomb friction torque at
        the joint output [N·m], or the total backlash gap [arcmin].
    unit : str
        "N·m" or "arcmin".
    share_of_rated : float or None
        Friction as a share of the joint's rated torque (None for backlash or where the
        rated torque is unknown).
    """

    kind: str
    joint: str
    value: float
    low: float
    high: float
    unit: str
    share_of_rated: float | None = None

    def to_dict(self) -> dict:
        return {"kind": self.kind, "joint": self.joint, "value": self.value, "low": self.low,
                "high": self.high, "unit": self.unit, "share_of_rated": self.share_of_rated}

    @classmethod
    def from_dict(cls, d: Mapping) -> FaultSize:
        return cls(d["kind"], d["joint"], float(d["value"]), float(d["low"]),
                   float(d["high"]), d["unit"], d.get("share_of_rated"))

    @property
    def text(self) -> str:
        share = (f"; {100 * self.share_of_rated:.1f} % of rated torque"
                 if self.share_of_rated is not None else "")
        what = "added friction" if self.kind == "friction" else "backlash gap"
        return (f"about {self.value:.3g} {self.unit} {what} at the {self.joint} (90 %: "
                f"{self.low:.3g}–{self.high:.3g} {self.unit}{share})")


@dataclass(frozen=True)
class SizeRelation:
    """ln(size) = intercept + slope·ln(x) for one fault class, size in its unit."""

    fault: str
    kind: str
    joint: str
    unit: str
    intercept: float
    slope: float
    residual_low: float  # 5th percentile of the training residuals (ln units)
    residual_high: float  # 95th percentile
    x_min: float
    x_max: float
    rated_torque: float | None
    n_visits: int
    #: The training visits it was fitted on: (true size, projection, robot) each — kept so
    #: that the relation can be refitted (:meth:`SizeModel.refitted`) and audited.
    training: tuple[tuple[float, float, int], ...] = ()
    #: The residual correction (empty: none): ln(size) gains (v − feature_mean)·weights,
    #: v the visit's whole change-feature vector (:func:`fit_relation`).
    weights: tuple[float, ...] = ()
    feature_mean: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.weights) != len(self.feature_mean):
            raise ValueError(f"size relation {self.fault}: {len(self.weights)} weights for "
                             f"{len(self.feature_mean)} feature means")

    def log_size(self, x: float, v: np.ndarray | None = None) -> float:
        """ln(size) of a visit whose projection is ``x`` (and feature vector ``v``)."""
        out = self.intercept + self.slope * math.log(x)
        if self.weights and v is not None:
            out += float((np.asarray(v, dtype=float) - np.asarray(self.feature_mean))
                         @ np.asarray(self.weights))
        return out


@dataclass(frozen=True)
class SizeModel:
    """The size relations of one robot model, per fault class."""

    model: str
    relations: Mapping[str, SizeRelation]

    def to_json(self) -> str:
        return json.dumps({"model": self.model, "relations": {
            k: r.__dict__ for k, r in self.relations.items()}}, indent=1)

    @classmethod
    def from_json(cls, text: str) -> SizeModel:
        d = json.loads(text)
        relations = {}
        for k, v in d["relations"].items():
            v = dict(v)
            v["training"] = tuple((float(a), float(b), int(c))
                                  for a, b, c in v.get("training", ()))
            v["weights"] = tuple(float(w) for w in v.get("weights", ()))
            v["feature_mean"] = tuple(float(m) for m in v.get("feature_mean", ()))
            relations[k] = SizeRelation(**v)
        return cls(d["model"], relations)

    def refitted(self) -> SizeModel:
        """The relations fitted anew on their kept training visits (:func:`fit_relation`
        as it is now); a relation without them, or with a residual correction (whose
        feature vectors are not kept), stays as it is."""
        out = {}
        for k, r in self.relations.items():
            if not r.training or r.weights:
                out[k] = r
                continue
            sizes, xs, robots = zip(*r.training, strict=True)
            out[k] = fit_relation(r.fault, r.kind, r.joint, r.unit, sizes, xs, r.rated_torque,
                                  groups=robots)
        return SizeModel(self.model, out)


@dataclass(frozen=True)
class SizeEstimate:
    """A size, or the reason there is none."""

    size: FaultSize | None
    reason: str = ""


def visit_vector(features: Mapping[str, np.ndarray], library: SignatureLibrary) -> np.ndarray:
    """v: the visit's change features in the library's excitation order (zeros for a
    missing excitation), unnormalised."""
    n = library.centroids.shape[1] // len(library.excitations)
    return np.concatenate([np.asarray(features.get(e, np.zeros(n)), dtype=float)
                           for e in library.excitations])


def projection(features: Mapping[str, np.ndarray], library: SignatureLibrary,
               fault: str) -> float:
    """x = v·c: the visit's change features (:func:`visit_vector`) projected on the fault
    class's unit centroid."""
    return float(visit_vector(features, library) @ library.centroids[library.faults.index(fault)])


def estimate_size(diagnosis: Diagnosis, features: Mapping[str, np.ndarray],
                  library: SignatureLibrary, sizes: SizeModel) -> SizeEstimate:
    """The fault's size from a recognised diagnosis and the visit's change features."""
    rel = sizes.relations.get(diagnosis.fault)
    if rel is None:
        return SizeEstimate(None, f"no size relation for {diagnosis.fault}")
    x = projection(features, library, diagnosis.fault)
    if not (rel.x_min / RANGE_MARGIN <= x <= rel.x_max * RANGE_MARGIN):
        return SizeEstimate(None, f"outside the calibrated range (projection {x:.3g}, "
                                  f"calibrated {rel.x_min:.3g}–{rel.x_max:.3g})")
    v = visit_vector(features, library)
    if rel.weights and len(rel.weights) != v.size:
        return SizeEstimate(None, f"the size relation of {diagnosis.fault} was fitted on "
                                  f"{len(rel.weights)} features, this library gives {v.size}")
    centre = rel.log_size(x, v)
    value = math.exp(centre)
    share = value / rel.rated_torque if rel.kind == "friction" and rel.rated_torque else None
    return SizeEstimate(FaultSize(rel.kind, rel.joint, value,
                                  math.exp(centre + rel.residual_low),
                                  math.exp(centre + rel.residual_high), rel.unit, share))


@lru_cache(maxsize=8)
def builtin_sizes(model: str) -> SizeModel | None:
    """The shipped size relations of a robot model, or None."""
    try:
        text = resources.files("jointscope.monitor").joinpath("data", f"{model}.size.json") \
            .read_text()
    except (FileNotFoundError, OSError):
        return None
    try:
        return SizeModel.from_json(text)
    except (ValueError, KeyError, TypeError) as exc:
        raise StoreError(f"the size relations of {model} are corrupt: {exc}") from None


def sizes_for(spec, library: SignatureLibrary | None = None) -> SizeModel | None:
    """The size relations the engine uses for a robot: those its signature library
    (``library``, default :func:`~jointscope.monitor.signatures.library_for`'s) carries, or
    for the shipped library of a model its shipped ones. They are fitted on that library's
    centroids, so a robot classified with another library (the controller's signals of a
    model whose size relations were fitted on its accelerometers) gets none."""
    from jointscope.monitor.signatures import builtin_library, library_for

    if not spec.model:
        return None
    library = library if library is not None else library_for(spec)
    if library is None:
        return None
    if library.sizes is not None:
        return library.sizes
    if library is builtin_library(spec.model):
        return builtin_sizes(spec.model)
    return None


#: The residual correction's ridge penalty, as a share of the training features' mean
#: squared distance from their mean: scale-free, so one value serves every model and
#: sensor set (the benchmark's estimates hardly change between 0.01 and 1, validation.md).
RIDGE_SHARE = 0.1


def _fit_law(lnx: np.ndarray, s: np.ndarray, X: np.ndarray | None):
    """(intercept, slope, feature mean, weights) of ln(size) on ln(x), and of its residual
    on the feature vectors X by ridge regression (mean and weights None without X)."""
    slope, intercept = np.polyfit(lnx, s, 1)
    if X is None:
        return float(intercept), float(slope), None, None
    res = s - (intercept + slope * lnx)
    mean = X.mean(axis=0)
    Xc = X - mean
    gram = Xc @ Xc.T
    penalty = RIDGE_SHARE * float(np.trace(gram)) / len(s)
    if penalty <= 0:  # every training vector alike: nothing to correct with
        return float(intercept), float(slope), mean, np.zeros(X.shape[1])
    weights = Xc.T @ np.linalg.solve(gram + penalty * np.eye(len(s)), res - res.mean())
    return float(intercept + res.mean()), float(slope), mean, weights


def _predict(law, lnx: np.ndarray, X: np.ndarray | None) -> np.ndarray:
    intercept, slope, mean, weights = law
    out = intercept + slope * lnx
    return out if weights is None else out + (X - mean) @ weights


def fit_relation(fault: str, kind: str, joint: str, unit: str, sizes: Sequence[float],
                 xs: Sequence[float], rated_torque: float | None,
                 groups: Sequence[int] | None = None,
                 features: np.ndarray | None = None) -> SizeRelation:
    """Least-squares ln(size) on ln(x), with a 90 % prediction interval; with
    ``features`` (each training visit's whole change-feature vector, rows as ``sizes``)
    its residual corrected by a ridge regression on them.

    Why the correction: the projection on the class's centroid sums the change over
    every sensor and band, so a robot whose drive or structure differs from the training
    robots' shifts it as a larger or smaller fault would; the shape of the change (which
    bands moved how much) tells the two apart. On the UR5's benchmark fleet, trained on
    its tied-severity visits and tested on other robots with continuous sizes, the
    correction raised backlash's Spearman from 0.83 to 0.98 and cut the median error from
    20 % to 6 % (friction 0.98 → 0.99, 13 % → 5 %; validation.md, issue 18). The penalty
    is :data:`RIDGE_SHARE` of the features' spread, so that with few visits in many
    dimensions the correction stays small where the data do not pin it down.

    With ``groups`` (the robot of each point, at least three robots) the interval comes from
    leave-one-robot-out residuals — each robot's points predicted from a fit on the others,
    so that they carry the relation's variation from robot to robot, which a new robot
    brings — as a normal prediction interval: their mean ± t(0.95, n − 1)·s·√(1 + 1/n).
    Why not their 5th–95th percentiles (the first version): with 36 points those rest on
    two points a side; on the two-link twin they covered the truth in 81 % of a new fleet's
    friction visits, while the held-out residuals' standard deviation equals that of the
    new fleet's errors (0.043 / 0.044 shoulder friction, 0.122 / 0.112 elbow friction,
    0.119 / 0.113 backlash in ln units) and the normal interval from it covers 94 % and
    96 % (validation.md). Without groups: the in-sample residuals (n − 2 degrees of
    freedom).
    """
    from scipy import stats

    s = np.log(np.asarray(sizes, dtype=float))
    x = np.log(np.asarray(xs, dtype=float))
    X = None if features is None else np.asarray(features, dtype=float).reshape(s.size, -1)
    law = _fit_law(x, s, X)
    res = s - _predict(law, x, X)
    dof = s.size - 2
    if groups is not None and len(set(groups)) >= 3:
        g = np.asarray(groups)
        held = np.empty_like(res)
        for robot in np.unique(g):
            out = g == robot
            sub = _fit_law(x[~out], s[~out], None if X is None else X[~out])
            held[out] = s[out] - _predict(sub, x[out], None if X is None else X[out])
        res, dof = held, s.size - 1
    centre = float(np.mean(res)) if dof == s.size - 1 else 0.0
    spread = float(np.sqrt(np.sum((res - centre) ** 2) / max(dof, 1)))
    half = float(stats.t.ppf(0.95, max(dof, 1))) * spread * math.sqrt(1 + 1 / s.size)
    training = () if groups is None else tuple(
        (float(a), float(b), int(c)) for a, b, c in zip(sizes, xs, groups, strict=True))
    intercept, slope, mean, weights = law
    return SizeRelation(fault, kind, joint, unit, intercept, slope,
                        centre - half, centre + half, float(np.exp(x.min())),
                        float(np.exp(x.max())), rated_torque, int(s.size), training,
                        () if weights is None else tuple(float(w) for w in weights),
                        () if mean is None else tuple(float(m) for m in mean))


#: Relative σ (log-normal) by which each training visit's fault size is scattered around
#: its severity's (:func:`jointscope.sim.fleet.scattered_size`). Why not the severities'
#: exact sizes: trained on three tied sizes, the leave-one-robot-out residuals hold no
#: error from sizes between them, where real faults lie, and the interval came out too
#: narrow — on the Panda's benchmark fleet with continuous sizes it covered 79 % (friction)
#: and 84 % (backlash) of the truths; relations fitted on continuous sizes of the same
#: fleet's other robots covered 91 % and 92 % (validation.md, issue 18).
TRAINING_SIZE_SCATTER = 0.2

#: Severities of the training fleet: finer and wider than the benchmark's.
TRAINING_SHARES = {
    "shoulder_friction": (0.02, 0.035, 0.05, 0.075, 0.1, 0.15),
    "elbow_friction": (0.02, 0.035, 0.05, 0.075, 0.1, 0.15),
    "elbow_backlash": (0.2, 0.35, 0.5, 0.75, 1.0, 1.5),
}


def size_in_unit(kind: str, value: float) -> float:
    """A fault as a fleet adds it — Coulomb torque [N·m] or added half-gap [rad] — in the
    unit of its size estimate: N·m, or the total gap in arcmin."""
    return value if kind == "friction" else 2 * value * ARCMIN


def fit_sizes(library: SignatureLibrary, visits: Sequence[TrainingVisit],
              rated_torque: Callable[[str], float]) -> SizeModel:
    """The size relation of each fault class of ``library`` from labelled training visits
    (:func:`~jointscope.monitor.signatures.training_visits`): true size against the
    projection of each visit's change on its class's centroid, corrected on the visit's
    whole feature vector, the interval from leave-one-robot-out residuals
    (:func:`fit_relation`)."""
    points: dict[str, list[tuple[float, float, int]]] = {}
    vectors: dict[str, list[np.ndarray]] = {}
    labels: dict[str, tuple[str, str]] = {}
    for v in visits:
        size = size_in_unit(v.kind, v.value)
        x = projection(v.features, library, v.fault)
        if x > 0 and size > 0:
            points.setdefault(v.fault, []).append((size, x, v.robot))
            vectors.setdefault(v.fault, []).append(visit_vector(v.features, library))
            labels[v.fault] = (v.kind, v.joint)
    relations = {}
    for fault, pts in sorted(points.items()):
        kind, joint = labels[fault]
        relations[fault] = fit_relation(
            fault, kind, joint, "N·m" if kind == "friction" else "arcmin",
            [p[0] for p in pts], [p[1] for p in pts],
            float(rated_torque(joint)) if kind == "friction" else None,
            groups=[p[2] for p in pts], features=np.array(vectors[fault]))
    return SizeModel(library.model, relations)


def train_sizes(n_robots: int = 6, seed: int = 778, *, workers: int | None = None,
                on_test: Callable[[int, int], None] | None = None,
                size_scatter: float = TRAINING_SIZE_SCATTER) -> SizeModel:
    """Simulate a training fleet of the twin (disjoint from the signature library's, seed
    777, and the benchmark's), its fault sizes scattered around the training severities
    (:data:`TRAINING_SIZE_SCATTER`), and fit the size relation of each fault class on the
    shipped library's centroids."""
    from jointscope.monitor.signatures import builtin_library, training_visits
    from jointscope.sim.fleet import Suite
    from jointscope.sim.twin import TWIN_MODEL

    library = builtin_library(TWIN_MODEL)
    suite = Suite(n_robots=n_robots, n_holdout=0, seed=seed, changes=(),
                  size_scatter=size_scatter,
                  severities={f: {f"s{i}": v for i, v in enumerate(shares)}
                              for f, shares in TRAINING_SHARES.items()})
    visits = training_visits(suite, workers=workers, on_test=on_test, edges=library.edges)
    return fit_sizes(library, visits, suite.rated_torque)
