"""Closing rules learned from counterfactual flights (issue 33, items 1-4).

A dense close-time table (:class:`~surrogates.flight_data.TrainingFlights`) turns "when to
close" into an optimal-stopping problem with full counterfactual labels: at each grid instant
of each flight, what the sensors showed and whether closing there captures.  Four rules are
learned from it, all of the same class, :class:`LearnedClosingRule` (kind in :data:`KINDS`):

``threshold`` (:func:`fit_threshold_rule`)
    A model of P[success | close now, observation, time] (:class:`SuccessModel`), and "close
    at the first grid instant whose predicted success reaches τ", τ chosen by K-fold
    cross-validation *over flights* (every instant of a flight in the same fold): the τ whose
    rule captures the most held-out flights (ties: the lower mean CQI, then the lower τ).
``lsm`` (:func:`fit_lsm_rule`)
    Regression-based backward induction (Longstaff & Schwartz 2001; Becker, Cheridito &
    Jentzen, JMLR 2019): from the last grid time backwards, the value of continuing at
    instant j is a logistic regression, on instant j's features, of the realised outcome of
    the rule from j+1 on; close at j when the predicted success of closing now is at least
    that continuation value.
``contextual`` (:func:`fit_contextual_rule`)
    The close time as an affine function of the observed launch-time scenario (distance,
    tilt, spin y, spin z at t = 0, standardised), clipped to the grid and rounded to its
    nearest time; its 5 parameters maximise the training flights' successes by Bayesian
    optimisation (BoTorch: every evaluation is a table lookup), with a bootstrap over flights
    of the parameters.
``scenario-aware`` (:func:`fit_scenario_aware_rule`)
    :class:`~surrogates.scenario_aware.ScenarioAwareCloseTime` (its GP map from launch
    features to a close time) refitted on the table: each flight's target is the grid time
    that captures most of its neighbours in launch-feature space (a Gaussian kernel whose width
    is chosen by leave-one-flight-out), so every flight's outcome at every grid time enters.

**Why scikit-learn for the success model.** The table has N × T labelled instants (200 × 25 =
5,000 on the full table) with binary labels; the model is refitted in every cross-validation
fold and at every point of a learning curve.  An L2-penalised logistic regression is convex
(one optimum, deterministic, no restarts), fits in milliseconds, gives probabilities and
predicts by a dot product that is recomputed from the saved weights in plain numpy, bit for
bit, with nothing unpickled.  A GP classifier (GPyTorch) would need a variational
approximation and inducing points at this size and a nondeterministic fit, for a smooth
low-dimensional function.  Its design is a *varying-coefficient* logistic model:
``logit P = Σ_k φ_k(t) (a_k + b_k·z + c_k·z²)``, φ_k Gaussian bumps over the grid, z the
standardised observation features (:data:`~surrogates.flight_data.FEATURE_NAMES` but time),
so both the baseline rate and each feature's effect change with time, and the squares let the
success lie in a band of a feature (a gap neither too large nor too small).  The penalty C is
chosen by grouped cross-validation (log-loss).  BoTorch is used where the objective is a
black box of few parameters: the contextual rule.

**Decisions at the grid instants only.** A learned rule is asked at every 0.1 s decision
instant but decides only at the table's grid times (labels exist only there): before the first
it waits, between grid times it waits, and the last grid time is a forced close (the
:class:`policy.decisions.DecisionSchedule` forced last decision).  So on any dense table of
held-out flights, a rule's outcome is a lookup (:meth:`LearnedClosingRule.close_indices`),
and the same rule run through :func:`capture.simulate` or :func:`capture.flights.
evaluate_rules` closes at the same grid time with the outcome the table lists there
(``tests/surrogates/test_learned_rules.py``).

**Files** (:meth:`LearnedClosingRule.save`, :func:`load_learned_rule`): ``NAME.json`` (kind,
grid, scalar parameters, every array's shape, the SHA-256 of the weights, the training
table's id) and ``NAME.npz`` (float64 arrays, read with ``allow_pickle=False``).  Loading
checks the weights' hash, the arrays' names, shapes and finiteness, and refuses any mismatch
with one line (:class:`LearnedRuleError`).  ``rule_id`` is ``"learned:<12 hex>"`` of the
SHA-256 of the file content (the JSON, which holds the weights' hash).
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from capture.records import Observation
from surrogates.features import DEFAULT_FEATURES
from surrogates.flight_data import (
    FEATURE_NAMES,
    LAUNCH_FEATURE_NAMES,
    OBSERVATION_WIDTH,
    TrainingFlights,
    instant_features,
    launch_features,
)

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "KINDS",
    "ContextualFit",
    "LearnedClosingRule",
    "LearnedRuleError",
    "SuccessModel",
    "fit_contextual_rule",
    "fit_lsm_rule",
    "fit_scenario_aware_rule",
    "fit_success_model",
    "fit_threshold_rule",
    "load_learned_rule",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: The kinds of learned rule (see the module docstring).
KINDS: tuple[str, ...] = ("threshold", "lsm", "contextual", "scenario-aware")
#: Version of the JSON + npz layout.
FORMAT_VERSION = 1
#: The ``format`` field of a learned rule's JSON.
FORMAT = "tethernet-learned-rule"
#: Penalties C tried by the grouped cross-validation of the success model.
DEFAULT_CS: tuple[float, ...] = (0.01, 0.1, 1.0, 10.0)
#: Thresholds τ tried by the threshold rule's cross-validation.
DEFAULT_THRESHOLDS: tuple[float, ...] = tuple(round(0.05 * i, 2) for i in range(1, 20))
_N_FEATURES = len(FEATURE_NAMES) - 1  # all but time
_TIME_TOL_S = 1e-6
_MAX_JSON_BYTES = 4_000_000


class LearnedRuleError(ValueError):
    """A learned-rule file or fit input is refused; the message is one line naming it."""


def _seed_rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(key)))


def _logit(p: float) -> float:
    q = min(max(p, 1e-3), 1 - 1e-3)
    return math.log(q / (1 - q))


def _sigmoid(x: FloatArray) -> FloatArray:
    out: FloatArray = 1.0 / (1.0 + np.exp(-x))
    return out


def _rowdot(x: FloatArray, w: FloatArray) -> FloatArray:
    """Row-wise dot product by elementwise product and sum: the same floats for one row as for
    many (no BLAS blocking), so a live decision equals the table's."""
    out: FloatArray = np.sum(x * w, axis=1)
    return out


# ------------------------------------------------------------------- the success model
@dataclass(frozen=True)
class SuccessModel:
    """P[success | close now, observation features, time]: a varying-coefficient logistic
    model (see the module docstring).

    :ivar mean, scale: (8,) standardisation of the features other than time.
    :ivar centres_s: (K,) centres of the Gaussian time bumps (s); ``width_s`` their width.
    :ivar coef: (K·17,) weights of ``φ_k(t)·[1, z, z²]``, bump-major; ``intercept`` the
        constant.
    :ivar C: the L2 penalty it was fitted with.
    """

    mean: FloatArray
    scale: FloatArray
    centres_s: FloatArray
    width_s: float
    coef: FloatArray
    intercept: float
    C: float

    def standardise(self, features: FloatArray) -> FloatArray:
        """(M, 8) standardised features (columns 1.. of :func:`instant_features`)."""
        out: FloatArray = (features[:, 1:] - self.mean) / self.scale
        return out

    def design(self, features: FloatArray) -> FloatArray:
        """(M, K·17) design matrix of (M, 9) :func:`instant_features` rows: each time bump
        times ``[1, z, z²]`` (z the 8 standardised features)."""
        f = np.asarray(features, dtype=np.float64)
        zs = self.standardise(f)
        z = np.concatenate([np.ones((f.shape[0], 1)), zs, zs * zs], axis=1)
        phi = np.exp(-0.5 * ((f[:, :1] - self.centres_s[None, :]) / self.width_s) ** 2)
        return (phi[:, :, None] * z[:, None, :]).reshape(f.shape[0], -1)

    def predict(self, features: FloatArray) -> FloatArray:
        """(M,) predicted P[success] of closing at each of M instants ((M, 9) features)."""
        return _sigmoid(_rowdot(self.design(features), self.coef) + self.intercept)


def _time_basis(times_s: FloatArray, n_basis: int) -> tuple[FloatArray, float]:
    k = max(1, min(int(n_basis), times_s.size))
    lo, hi = float(times_s[0]), float(times_s[-1])
    centres = np.linspace(lo, hi, k) if k > 1 else np.array([0.5 * (lo + hi)])
    width = (hi - lo) / (k - 1) if k > 1 else max(hi - lo, 1.0)
    return centres, float(width) if width > 0 else 1.0


def _fit_logistic(x: FloatArray, y: NDArray[np.bool_], C: float) -> tuple[FloatArray, float]:
    """L2 logistic regression weights and intercept (a constant for one-class labels)."""
    if y.size == 0:
        return np.zeros(x.shape[1]), 0.0
    if y.all() or not y.any():
        return np.zeros(x.shape[1]), _logit(float(y.mean()))
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.linear_model import LogisticRegression
    from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

    # one BLAS thread: the fits are small, and threads only contend on a shared machine
    with warnings.catch_warnings(), threadpool_limits(limits=1):
        warnings.simplefilter("ignore", ConvergenceWarning)
        lr = LogisticRegression(C=C, max_iter=2000, tol=1e-6).fit(x, y)
    return np.asarray(lr.coef_[0], dtype=np.float64), float(lr.intercept_[0])


def _model_with(
    features: FloatArray, y: NDArray[np.bool_], times_s: FloatArray, C: float, n_basis: int
) -> SuccessModel:
    rest = features[:, 1:]
    mean = rest.mean(axis=0)
    scale = rest.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    centres, width = _time_basis(times_s, n_basis)
    shell = SuccessModel(mean, scale, centres, width, np.zeros(0), 0.0, C)
    coef, b = _fit_logistic(shell.design(features), y, C)
    return SuccessModel(mean, scale, centres, width, coef, b, C)


def _folds(n: int, n_folds: int, seed: int) -> list[IntArray]:
    """Flights (positions) of each fold: a seeded permutation cut in ``n_folds`` parts."""
    k = max(2, min(int(n_folds), n))
    perm = _seed_rng(seed, 1).permutation(n)
    return [np.sort(part) for part in np.array_split(perm, k)]


def _rows(flights: TrainingFlights, which: IntArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """(M, 9) features and (M,) labels of the available instants of flights ``which``."""
    f = flights.features()[which]
    ok = flights.available[which]
    return f[ok], flights.table.success[which][ok]


def fit_success_model(
    flights: TrainingFlights,
    *,
    Cs: Sequence[float] = DEFAULT_CS,
    n_basis: int = 5,
    n_folds: int = 5,
    seed: int = 0,
) -> tuple[SuccessModel, dict[str, Any]]:
    """Fit :class:`SuccessModel` on every available instant of every flight; the penalty C is
    the one of ``Cs`` with the lowest grouped (by flight) cross-validated log-loss.

    :return: the model and ``{"C": ..., "cv_log_loss": {C: loss}}``.
    """
    if flights.n_flights < 2:
        raise LearnedRuleError(
            f"n_flights = {flights.n_flights}: need at least 2 to cross-validate"
        )
    times = flights.close_times_s
    feats, avail, succ = flights.features(), flights.available, flights.table.success
    losses: dict[float, float] = {}
    for C in Cs:
        if not (math.isfinite(float(C)) and float(C) > 0):
            raise LearnedRuleError(f"C = {C!r} must be a positive number")
        total, count = 0.0, 0
        for test in _folds(flights.n_flights, n_folds, seed):
            train = np.setdiff1d(np.arange(flights.n_flights), test)
            m = _model_with(
                feats[train][avail[train]], succ[train][avail[train]], times, float(C), n_basis
            )
            p = np.clip(m.predict(feats[test][avail[test]]), 1e-9, 1 - 1e-9)
            y = succ[test][avail[test]]
            total += float(-np.sum(np.where(y, np.log(p), np.log1p(-p))))
            count += int(y.size)
        losses[float(C)] = total / max(count, 1)
    best_c = min(losses, key=lambda c: (losses[c], c))
    model = _model_with(feats[avail], succ[avail], times, best_c, n_basis)
    return model, {"C": best_c, "cv_log_loss": {repr(c): v for c, v in losses.items()}}


def _first_at_least(p: FloatArray, avail: NDArray[np.bool_], level: FloatArray) -> IntArray:
    """(N,) per flight the first grid index j < T-1 with ``p >= level`` (T-1: the forced last
    decision; the first unavailable index if the flight ended before either)."""
    t = p.shape[1]
    stop = avail & (p >= level)
    stop[:, -1] = True
    ended = ~avail
    first_stop = np.argmax(stop, axis=1)
    first_end = np.where(ended.any(axis=1), np.argmax(ended, axis=1), t)
    return np.minimum(first_stop, first_end).astype(np.int64)


def _lookup(flights: TrainingFlights, idx: IntArray) -> tuple[int, float]:
    rows = np.arange(flights.n_flights)
    succ = flights.table.success[rows, idx]
    cqi = flights.table.cqi[rows, idx]
    cqi = np.where(np.isfinite(cqi), cqi, 10.0)
    return int(succ.sum()), float(cqi.mean())


# ------------------------------------------------------------------------ the rule
class _Episode:
    """One run's decisions: the launch observation kept, a decision at grid instants only."""

    def __init__(self, rule: LearnedClosingRule) -> None:
        self._rule = rule
        self._launch: FloatArray | None = None
        self._target: int | None = None

    def __call__(self, obs: Observation) -> bool:
        rule = self._rule
        row = obs.as_vector()
        if self._launch is None:
            if abs(float(obs.time_s)) > _TIME_TOL_S:
                raise LearnedRuleError(
                    f"a learned rule's first observation must be at t = 0, got t = {obs.time_s!r} s"
                )
            self._launch = row
            self._target = rule.target_index(row)
        j = rule.grid_index(float(obs.time_s))
        if j is None:
            return False
        return rule.decide_at(j, row, self._launch, self._target)


class LearnedClosingRule:
    """A closing rule learned from a flight table (see the module docstring).

    Use it wherever a closing rule goes (an :class:`~capture.records.EpisodicClosingRule`:
    :meth:`new_episode` per run); it decides only at :attr:`close_times_s` and always closes at
    the last.  Build with the ``fit_*`` functions or :func:`load_learned_rule`.

    :param kind: one of :data:`KINDS`.
    :param close_times_s: (T,) the training table's grid (s).
    :param arrays: the kind's float64 arrays (see :meth:`expected_shapes`).
    :param params: the kind's JSON scalars.
    :param training: the training table's id (:attr:`TrainingFlights.provenance`).
    :param fit: JSON notes of the fit (cross-validation scores, bootstrap intervals).
    """

    def __init__(
        self,
        kind: str,
        close_times_s: Sequence[float] | FloatArray,
        arrays: dict[str, FloatArray],
        params: dict[str, Any],
        training: dict[str, Any] | None = None,
        fit: dict[str, Any] | None = None,
    ) -> None:
        if kind not in KINDS:
            raise LearnedRuleError(f"kind = {kind!r} must be one of {', '.join(KINDS)}")
        self.kind = kind
        times = np.asarray(close_times_s, dtype=np.float64)
        if (
            times.ndim != 1
            or times.size < 1
            or not np.all(np.isfinite(times))
            or np.any(np.diff(times) <= 0)
        ):
            raise LearnedRuleError(
                "close_times_s must be a strictly increasing list of finite seconds"
            )
        self.close_times_s = times
        self.params = dict(params)
        self.training = dict(training or {})
        self.fit = dict(fit or {})
        self.arrays = {k: np.ascontiguousarray(v, dtype=np.float64) for k, v in arrays.items()}
        self._check_arrays()
        self._build()
        self._rule_id: str | None = None

    # ---- arrays and their shapes ------------------------------------------------------
    def expected_shapes(self) -> dict[str, tuple[int, ...]]:
        """The arrays this kind needs and their shapes (from the grid and ``params``)."""
        t = self.close_times_s.size
        d, dl = _N_FEATURES, len(LAUNCH_FEATURE_NAMES)
        if self.kind in ("threshold", "lsm"):
            k = _int_param(self.params, "n_basis", 1, t)
            shapes: dict[str, tuple[int, ...]] = {
                "mean": (d,),
                "scale": (d,),
                "centres_s": (k,),
                "coef": (k * (2 * d + 1),),
                "intercept": (1,),
            }
            if self.kind == "lsm":
                shapes.update({"cont_coef": (max(t - 1, 0), d), "cont_intercept": (max(t - 1, 0),)})
            return shapes
        if self.kind == "contextual":
            return {"launch_mean": (dl,), "launch_scale": (dl,), "theta": (dl + 1,)}
        m = _int_param(self.params, "n_train", 3, 10**6)
        return {"sa_features": (m, dl), "sa_close_times_s": (m,)}

    def _check_arrays(self) -> None:
        want = self.expected_shapes()
        if set(self.arrays) != set(want):
            raise LearnedRuleError(
                f"{self.kind} rule arrays {sorted(self.arrays)}: expected exactly {sorted(want)}"
            )
        for name, shape in want.items():
            got = self.arrays[name].shape
            if got != shape:
                raise LearnedRuleError(
                    f"{self.kind} rule array {name!r} has shape {got}; expected {shape}"
                )
            if not np.all(np.isfinite(self.arrays[name])):
                raise LearnedRuleError(f"{self.kind} rule array {name!r} holds non-finite values")

    def _build(self) -> None:
        a, p = self.arrays, self.params
        self.model: SuccessModel | None = None
        self._sa: Any = None
        if self.kind in ("threshold", "lsm"):
            width = _float_param(p, "width_s", 1e-9, 1e6)
            self.model = SuccessModel(
                a["mean"],
                a["scale"],
                a["centres_s"],
                width,
                a["coef"],
                float(a["intercept"][0]),
                _float_param(p, "C", 0.0, 1e12),
            )
            if np.any(a["scale"] <= 0):
                raise LearnedRuleError(f"{self.kind} rule array 'scale' must be positive")
            if self.kind == "threshold":
                _float_param(p, "threshold", 0.0, 1.0)
        elif self.kind == "contextual":
            if np.any(a["launch_scale"] <= 0):
                raise LearnedRuleError("contextual rule array 'launch_scale' must be positive")
        else:
            from surrogates.scenario_aware import ScenarioAwareCloseTime

            lo, hi = float(self.close_times_s[0]), float(self.close_times_s[-1])
            try:
                sa = ScenarioAwareCloseTime(
                    (lo, hi) if hi > lo else (lo, lo + 1e-9),
                    feature_labels=DEFAULT_FEATURES,
                    n_restarts_optimizer=0,
                    random_state=int(p.get("random_state", 0)),
                    alpha=_float_param(p, "alpha", 1e-15, 1.0),
                    deadline_s=_float_param(p, "deadline_s", hi, 1e4),
                )
                sa._set_fitted(a["sa_features"], a["sa_close_times_s"], dict(p["kernel"]))
            except (KeyError, TypeError, ValueError, AttributeError) as err:
                raise LearnedRuleError(
                    f"scenario-aware rule: its GP cannot be rebuilt ({err})"
                ) from None
            self._sa = sa

    def check(self, config: Any) -> LearnedClosingRule:
        """This rule on a capture model (:class:`capture.config.CaptureConfig`): every grid
        time must be a decision instant of it and before its closing deadline (else the rule
        could not close where its table says).  Returns ``self``.

        :raises LearnedRuleError: naming the first grid time that is not.
        """
        control = float(config.sim.control_interval_s)
        deadline = float(config.closing.close_deadline_s)
        for t in self.close_times_s:
            k = round(float(t) / control)
            if abs(k * control - t) > _TIME_TOL_S or not 0.0 <= t < deadline:
                raise LearnedRuleError(
                    f"grid time {float(t)!r} s is not a decision instant (every {control:g} s) "
                    f"in [0, {deadline:g}) s of this capture model"
                )
        return self

    # ---- deciding -----------------------------------------------------------------------
    def grid_index(self, t_s: float) -> int | None:
        """The grid index of a decision time (within 1e-6 s), or None between grid times."""
        j = int(np.searchsorted(self.close_times_s, t_s - _TIME_TOL_S))
        if j < self.close_times_s.size and abs(self.close_times_s[j] - t_s) <= _TIME_TOL_S:
            return j
        return None

    def _snap(self, t_s: float) -> int:
        """The grid index nearest a close time (clipped to the grid; halves round up)."""
        g = self.close_times_s
        if g.size == 1:
            return 0
        step = float(g[1] - g[0])
        return int(min(max(math.floor((t_s - g[0]) / step + 0.5), 0), g.size - 1))

    def close_time_for_launch(self, launch: FloatArray) -> float:
        """Unsnapped close time (s) of a contextual or scenario-aware rule for a launch
        observation (26,)."""
        f = launch_features(launch)
        if self.kind == "contextual":
            a = self.arrays
            z = (f - a["launch_mean"]) / a["launch_scale"]
            theta = a["theta"]
            return float(theta[0] + np.sum(theta[1:] * z))
        if self.kind == "scenario-aware":
            return float(self._sa.predict_close_time_s(f))
        raise LearnedRuleError(f"a {self.kind} rule has no launch-time close time")

    def target_index(self, launch: FloatArray) -> int | None:
        """The grid index a contextual or scenario-aware rule closes at (None: other kinds)."""
        if self.kind in ("contextual", "scenario-aware"):
            return self._snap(self.close_time_for_launch(launch))
        return None

    def decide_at(self, j: int, row: FloatArray, launch: FloatArray, target: int | None) -> bool:
        """Whether to close at grid instant ``j`` given its (26,) observation ``row``, the
        launch observation and :meth:`target_index`."""
        last = self.close_times_s.size - 1
        if j >= last:
            return True
        if target is not None:
            return j >= target
        assert self.model is not None
        feats = instant_features(
            np.asarray(row, dtype=np.float64).reshape(1, OBSERVATION_WIDTH), launch
        )
        p = float(self.model.predict(feats)[0])
        if self.kind == "threshold":
            return p >= float(self.params["threshold"])
        z = self.model.standardise(feats)
        c = float(
            _sigmoid(_rowdot(z, self.arrays["cont_coef"][j]) + self.arrays["cont_intercept"][j])[0]
        )
        return p >= c

    def new_episode(self, seed: int = 0, sample_index: int = 0) -> Callable[[Observation], bool]:
        """A fresh per-run decision function (the rule draws no random numbers)."""
        return _Episode(self)

    def close_indices(self, flights: TrainingFlights) -> IntArray:
        """(N,) the grid index each flight closes at, by the same decisions the live rule
        takes (a flight that ended before the rule closed: the first instant it is missing,
        where the run, like the table's fixed time there, has failed)."""
        self._check_grid(flights)
        out = np.empty(flights.n_flights, dtype=np.int64)
        avail = flights.available
        for i in range(flights.n_flights):
            launch = flights.launch[i]
            target = self.target_index(launch)
            for j in range(self.close_times_s.size):
                if not avail[i, j] or self.decide_at(j, flights.observations[i, j], launch, target):
                    out[i] = j
                    break
        return out

    def close_times_on(self, flights: TrainingFlights) -> FloatArray:
        """(N,) each flight's close time (s) on the grid."""
        return self.close_times_s[self.close_indices(flights)]

    def successes_on(self, flights: TrainingFlights) -> NDArray[np.bool_]:
        """(N,) each flight's outcome under this rule: a table lookup."""
        idx = self.close_indices(flights)
        return flights.table.success[np.arange(flights.n_flights), idx]

    def _check_grid(self, flights: TrainingFlights) -> None:
        g = flights.close_times_s
        if g.shape != self.close_times_s.shape or np.any(
            np.abs(g - self.close_times_s) > _TIME_TOL_S
        ):
            raise LearnedRuleError(
                f"the table's grid {g.tolist()} s is not the rule's {self.close_times_s.tolist()} s"
            )

    # ---- identity and files -------------------------------------------------------------
    def _npz_bytes(self) -> bytes:
        import io

        buf = io.BytesIO()
        # fixed order, uncompressed: the same rule always gives the same bytes
        np.savez(buf, **{k: self.arrays[k] for k in sorted(self.arrays)})  # type: ignore[arg-type]
        return buf.getvalue()

    def _document(self, weights_name: str, digest: str) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "kind": self.kind,
            "close_times_s": [float(t) for t in self.close_times_s],
            "feature_names": list(FEATURE_NAMES),
            "params": self.params,
            "arrays": {k: list(v.shape) for k, v in sorted(self.arrays.items())},
            "weights_file": weights_name,
            "weights_sha256": digest,
            "training": self.training,
            "fit": self.fit,
        }

    @property
    def rule_id(self) -> str:
        """``"learned:<12 hex>"``: SHA-256 of the rule's JSON document (which holds the
        weights' SHA-256), as :meth:`save` writes it."""
        if self._rule_id is None:
            digest = hashlib.sha256(self._npz_bytes()).hexdigest()
            self._rule_id = "learned:" + _doc_hash(self._document("", digest))
        return self._rule_id

    def save(self, path: str | Path) -> Path:
        """Write ``NAME.json`` and ``NAME.npz`` (``path`` either, or the stem); returns the
        JSON's path."""
        p = Path(path)
        stem = p.with_suffix("") if p.suffix in (".json", ".npz") else p
        npz = stem.with_name(stem.name + ".npz")
        blob = self._npz_bytes()
        digest = hashlib.sha256(blob).hexdigest()
        doc = self._document(npz.name, digest)
        doc["rule_id"] = self.rule_id
        npz.write_bytes(blob)
        js = stem.with_name(stem.name + ".json")
        js.write_text(
            json.dumps(doc, indent=2, sort_keys=True, allow_nan=False) + "\n", encoding="utf-8"
        )
        return js

    def __repr__(self) -> str:
        return f"LearnedClosingRule(kind={self.kind!r}, rule_id={self.rule_id!r})"


def _doc_hash(doc: dict[str, Any]) -> str:
    body = {k: v for k, v in doc.items() if k not in ("rule_id", "weights_file")}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


def _int_param(params: dict[str, Any], name: str, lo: int, hi: int) -> int:
    v = params.get(name)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise LearnedRuleError(f"params.{name} = {v!r}: expected an integer in [{lo}, {hi}]")
    return v


def _float_param(params: dict[str, Any], name: str, lo: float, hi: float) -> float:
    v = params.get(name)
    if (
        isinstance(v, bool)
        or not isinstance(v, int | float)
        or not math.isfinite(v)
        or not lo <= v <= hi
    ):
        raise LearnedRuleError(f"params.{name} = {v!r}: expected a number in [{lo:g}, {hi:g}]")
    return float(v)


def load_learned_rule(path: str | Path) -> LearnedClosingRule:
    """Load a rule written by :meth:`LearnedClosingRule.save` (``NAME.json`` or
    ``NAME.npz``), checking everything before building anything; nothing is unpickled.

    :raises LearnedRuleError: one line, for an unreadable file, another format or version, a
        weights file whose SHA-256 is not the one recorded, an array of the wrong name, shape
        or with non-finite values, or a recorded ``rule_id`` the content does not give.
    """
    p = Path(path)
    js = p.with_suffix(".json") if p.suffix == ".npz" else p
    try:
        if js.stat().st_size > _MAX_JSON_BYTES:
            raise LearnedRuleError(f"{js}: {js.stat().st_size} bytes is too large for a rule file")
        doc = json.loads(js.read_text(encoding="utf-8"))
    except OSError as err:
        raise LearnedRuleError(f"cannot read learned rule {js}: {err.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise LearnedRuleError(f"{js} is not valid JSON: {err}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise LearnedRuleError(f"{js} is not a learned closing rule (format != {FORMAT!r})")
    if doc.get("format_version") != FORMAT_VERSION:
        raise LearnedRuleError(
            f"{js}: format_version = {doc.get('format_version')!r}; this version reads "
            f"{FORMAT_VERSION}"
        )
    name = doc.get("weights_file")
    if not isinstance(name, str) or Path(name).name != name or not name.endswith(".npz"):
        raise LearnedRuleError(f"{js}: weights_file = {name!r} must be a .npz file name beside it")
    npz = js.with_name(name)
    try:
        blob = npz.read_bytes()
    except OSError as err:
        raise LearnedRuleError(f"cannot read the weights {npz}: {err.strerror}") from None
    digest = hashlib.sha256(blob).hexdigest()
    if digest != doc.get("weights_sha256"):
        raise LearnedRuleError(
            f"{npz}: SHA-256 {digest[:12]}... is not the recorded "
            f"{str(doc.get('weights_sha256'))[:12]}... (the weights were changed); refused"
        )
    import io

    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as archive:
            arrays = {k: np.asarray(archive[k]) for k in archive.files}
    except (ValueError, OSError, EOFError, KeyError) as err:
        raise LearnedRuleError(f"{npz} is not a readable npz of arrays ({err})") from None
    recorded = doc.get("arrays")
    if not isinstance(recorded, dict) or {k: tuple(v.shape) for k, v in arrays.items()} != {
        k: tuple(v) for k, v in recorded.items() if isinstance(v, list)
    }:
        raise LearnedRuleError(f"{npz}: the arrays' shapes are not the ones {js.name} records")
    for k, v in arrays.items():
        if v.dtype != np.float64:
            raise LearnedRuleError(f"{npz}: array {k!r} has dtype {v.dtype}; expected float64")
    params, training, fit = doc.get("params"), doc.get("training", {}), doc.get("fit", {})
    if not isinstance(params, dict) or not isinstance(training, dict) or not isinstance(fit, dict):
        raise LearnedRuleError(f"{js}: params, training and fit must be JSON objects")
    times = doc.get("close_times_s")
    if not isinstance(times, list) or not all(
        isinstance(t, int | float) and not isinstance(t, bool) for t in times
    ):
        raise LearnedRuleError(f"{js}: close_times_s must be a list of seconds")
    rule = LearnedClosingRule(str(doc.get("kind")), times, arrays, params, training, fit)
    if doc.get("rule_id") != rule.rule_id:
        raise LearnedRuleError(
            f"{js}: recorded rule_id {doc.get('rule_id')!r} is not its content's "
            f"{rule.rule_id!r}; refused"
        )
    return rule


# --------------------------------------------------------------------- fitting the rules
def _model_arrays(model: SuccessModel) -> tuple[dict[str, FloatArray], dict[str, Any]]:
    arrays = {
        "mean": model.mean,
        "scale": model.scale,
        "centres_s": model.centres_s,
        "coef": model.coef,
        "intercept": np.array([model.intercept]),
    }
    return arrays, {"n_basis": int(model.centres_s.size), "width_s": model.width_s, "C": model.C}


def fit_threshold_rule(
    flights: TrainingFlights,
    *,
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS,
    Cs: Sequence[float] = DEFAULT_CS,
    n_basis: int = 5,
    n_folds: int = 5,
    seed: int = 0,
) -> LearnedClosingRule:
    """The threshold rule (a): close at the first grid instant with predicted success ≥ τ.

    The penalty C is chosen first (:func:`fit_success_model`); then for every fold of flights
    (``n_folds``, a seeded permutation) the model is refitted on the other flights and each τ
    of ``thresholds`` is scored by the held-out flights it captures (a lookup).  The τ with the
    most held-out captures wins (ties: lower held-out mean CQI, then the lower τ); the final
    model is fitted on every flight.  ``fit["cv"]`` records every τ's held-out captures.
    """
    taus = np.array(sorted({float(t) for t in thresholds}))
    if taus.size == 0 or np.any((taus < 0) | (taus > 1)):
        raise LearnedRuleError(f"thresholds = {list(thresholds)!r} must be numbers in [0, 1]")
    model, cinfo = fit_success_model(flights, Cs=Cs, n_basis=n_basis, n_folds=n_folds, seed=seed)
    feats, avail, succ = flights.features(), flights.available, flights.table.success
    times = flights.close_times_s
    wins = np.zeros(taus.size, dtype=np.int64)
    cqi_sum = np.zeros(taus.size)
    for test in _folds(flights.n_flights, n_folds, seed):
        train = np.setdiff1d(np.arange(flights.n_flights), test)
        m = _model_with(
            feats[train][avail[train]], succ[train][avail[train]], times, model.C, n_basis
        )
        sub = flights.subset(test)
        p = np.zeros((test.size, times.size))
        ok = sub.available
        p[ok] = m.predict(sub.features()[ok])
        for a, tau in enumerate(taus):
            k, c = _lookup(sub, _first_at_least(p, ok, np.full_like(p, tau)))
            wins[a] += k
            cqi_sum[a] += c * test.size
    best = min(range(taus.size), key=lambda a: (-wins[a], cqi_sum[a], taus[a]))
    arrays, params = _model_arrays(model)
    params["threshold"] = float(taus[best])
    fit = {
        "success_model": cinfo,
        "cv": {
            "n_folds": len(_folds(flights.n_flights, n_folds, seed)),
            "thresholds": taus.tolist(),
            "held_out_successes": wins.tolist(),
            "held_out_mean_cqi": (cqi_sum / flights.n_flights).tolist(),
            "chosen": float(taus[best]),
        },
    }
    return LearnedClosingRule("threshold", times, arrays, params, flights.provenance, fit)


def fit_lsm_rule(
    flights: TrainingFlights,
    *,
    Cs: Sequence[float] = DEFAULT_CS,
    n_basis: int = 5,
    n_folds: int = 5,
    seed: int = 0,
) -> LearnedClosingRule:
    """The backward-induction rule (b), Longstaff–Schwartz on the table's flights.

    With p̂ the success model (:func:`fit_success_model`), the value of the last grid time is
    its realised success (a forced close).  For j = T-2 … 0: the continuation value ĉ_j is a
    logistic regression (penalty C, on the standardised features of instant j) of the
    realised success of the rule from j+1 on, over the flights available at j; the rule closes
    at j where p̂_j ≥ ĉ_j, and each flight's realised value becomes its success at j where it
    closes.
    """
    model, cinfo = fit_success_model(flights, Cs=Cs, n_basis=n_basis, n_folds=n_folds, seed=seed)
    feats, avail, succ = flights.features(), flights.available, flights.table.success
    n, t = succ.shape
    d = _N_FEATURES
    cont_coef = np.zeros((max(t - 1, 0), d))
    cont_b = np.zeros(max(t - 1, 0))
    value = succ[:, -1].copy()
    for j in range(t - 2, -1, -1):
        ok = avail[:, j]
        z = model.standardise(feats[ok, j])
        w, b = _fit_logistic(z, value[ok], model.C)
        cont_coef[j], cont_b[j] = w, b
        p = np.zeros(n)
        c = np.zeros(n)
        p[ok] = model.predict(feats[ok, j])
        c[ok] = _sigmoid(_rowdot(z, w) + b)
        stop = ~ok | (p >= c)
        value = np.where(stop, succ[:, j], value)
    arrays, params = _model_arrays(model)
    arrays.update({"cont_coef": cont_coef, "cont_intercept": cont_b})
    fit = {"success_model": cinfo, "in_sample_successes": int(value.sum())}
    return LearnedClosingRule("lsm", flights.close_times_s, arrays, params, flights.provenance, fit)


# ------------------------------------------------------------------ the contextual rule
@dataclass(frozen=True)
class ContextualFit:
    """A BoTorch optimisation of the contextual rule's parameters.

    :ivar theta: (5,) intercept (s) and slopes (s per standard deviation of each launch
        feature).
    :ivar successes: training flights it captures; ``n_evaluations`` lookups made.
    """

    theta: FloatArray
    successes: int
    mean_cqi: float
    n_evaluations: int


def _contextual_indices(theta: FloatArray, z: FloatArray, times: FloatArray) -> IntArray:
    t = theta[0] + _rowdot(z, np.broadcast_to(theta[1:], z.shape))
    if times.size == 1:
        return np.zeros(z.shape[0], dtype=np.int64)
    step = float(times[1] - times[0])
    return np.clip(np.floor((t - times[0]) / step + 0.5), 0, times.size - 1).astype(np.int64)


def _optimise_contextual(
    flights: TrainingFlights, z: FloatArray, budget: int, n_init: int, seed: int
) -> ContextualFit:
    """BoTorch over θ in a box (unit cube inside).  The GP models a *smoothed* objective:
    each flight's success averaged over the grid times with Gaussian weights (σ one grid step)
    around its unrounded close time, since the captures themselves are piecewise constant in
    θ; the winner is the evaluated θ with the most captures (ties: the smoothed score),
    polished by a pattern search (each coordinate ±step while it improves, step 1/16 of the
    box halved down to 1/256)."""
    import torch
    from botorch.acquisition.logei import qLogExpectedImprovement
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from botorch.models.transforms.outcome import Standardize
    from botorch.optim import optimize_acqf
    from gpytorch.mlls import ExactMarginalLogLikelihood
    from scipy.stats import qmc

    times = flights.close_times_s
    lo_t, hi_t = float(times[0]), float(times[-1])
    half = max(0.5 * (hi_t - lo_t), 1e-9)
    step = float(times[1] - times[0]) if times.size > 1 else 1.0
    dim = z.shape[1] + 1
    lower = np.array([lo_t] + [-half] * (dim - 1))
    upper = np.array([hi_t] + [half] * (dim - 1))
    succ = flights.table.success.astype(np.float64)

    def params_of(u: FloatArray) -> FloatArray:
        out: FloatArray = lower + u * (upper - lower)
        return out

    def score(u: FloatArray) -> tuple[int, float, float]:
        theta = params_of(u)
        k, c = _lookup(flights, _contextual_indices(theta, z, times))
        t = np.clip(theta[0] + _rowdot(z, np.broadcast_to(theta[1:], z.shape)), lo_t, hi_t)
        w = np.exp(-0.5 * ((t[:, None] - times[None, :]) / step) ** 2)
        smooth = float(np.mean(np.sum(w * succ, axis=1) / np.sum(w, axis=1)))
        return k, smooth, c

    # every fixed grid time (slopes 0) first, so the rule is never worse on its training
    # flights than the best fixed time; then a scrambled Sobol design
    xs: list[FloatArray] = []
    for t0 in times:
        u = np.full(dim, 0.5)
        u[0] = (t0 - lo_t) / (hi_t - lo_t) if hi_t > lo_t else 0.5
        xs.append(u)
    sobol = qmc.Sobol(dim, scramble=True, seed=_seed_rng(seed, 2))
    n_sobol = max(0, min(n_init, budget - len(xs)))
    if n_sobol:
        m = max(0, math.ceil(math.log2(n_sobol)))
        xs.extend(np.asarray(u, dtype=np.float64) for u in sobol.random_base2(m)[:n_sobol])
    ys = [score(u) for u in xs]
    torch.manual_seed(int(_seed_rng(seed, 3).integers(2**31)))
    bounds = torch.stack([torch.zeros(dim), torch.ones(dim)]).double()
    extra = qmc.Sobol(dim, scramble=True, seed=_seed_rng(seed, 5)).random_base2(6)
    while len(xs) < budget:
        tx = torch.tensor(np.array(xs), dtype=torch.float64)
        ty = torch.tensor([[y[1]] for y in ys], dtype=torch.float64)
        if float(ty.std()) < 1e-12:
            u = np.asarray(extra[len(xs) % extra.shape[0]], dtype=np.float64)
        else:
            gp = SingleTaskGP(tx, ty, outcome_transform=Standardize(m=1))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                fit_gpytorch_mll(ExactMarginalLogLikelihood(gp.likelihood, gp))
                acq = qLogExpectedImprovement(gp, best_f=ty.max())
                cand, _ = optimize_acqf(acq, bounds, q=1, num_restarts=2, raw_samples=64)
            u = cand.detach().numpy()[0].astype(np.float64)
            if not np.all(np.isfinite(u)):  # a failed GP fit: a space-filling point instead
                u = np.asarray(extra[len(xs) % extra.shape[0]], dtype=np.float64)
        u = np.clip(u, 0.0, 1.0)
        xs.append(u)
        ys.append(score(u))
    best = min(range(len(xs)), key=lambda i: (-ys[i][0], -ys[i][1], i))
    # polish: a deterministic pattern search from the BO's best (lookups cost nothing), each
    # coordinate moved by ±step while (captures, smoothed score) improves, step halved to 1/256
    u, y = xs[best].copy(), ys[best]
    n_polish, delta = 0, 1.0 / 16
    while delta >= 1.0 / 256:
        moved = False
        for c in range(dim):
            for sign in (1.0, -1.0):
                v = u.copy()
                v[c] = min(1.0, max(0.0, v[c] + sign * delta))
                if v[c] == u[c]:
                    continue
                yv = score(v)
                n_polish += 1
                if (yv[0], yv[1]) > (y[0], y[1]):
                    u, y, moved = v, yv, True
        if not moved:
            delta /= 2
    return ContextualFit(params_of(u), y[0], y[2], len(xs) + n_polish)


def fit_contextual_rule(
    flights: TrainingFlights,
    *,
    budget: int = 80,
    n_init: int = 16,
    n_bootstrap: int = 0,
    bootstrap_budget: int = 45,
    seed: int = 0,
) -> LearnedClosingRule:
    """The contextual rule: close time = θ0 + Σ θ_i z_i (z the standardised launch features,
    :data:`~surrogates.flight_data.LAUNCH_FEATURE_NAMES`), rounded to the nearest grid time.

    θ0 is searched in the grid's range and each slope in ±half of it per standard deviation, by
    BoTorch (SingleTaskGP, qLogExpectedImprovement) over ``budget`` evaluations: first every
    fixed grid time (slopes 0), then ``n_init`` points of a scrambled Sobol design, then the
    acquisition's choices.  Each evaluation is a lookup of the training flights' captures; the
    GP models a smoothed version of it (see :func:`_optimise_contextual`); a deterministic
    pattern search then polishes the best point (free lookups).  With
    ``n_bootstrap`` > 0 the optimisation is repeated on flights resampled with replacement
    (``bootstrap_budget`` evaluations each): ``fit["bootstrap"]`` holds each parameter's
    2.5–97.5 % percentile interval (θ0 is the close time at the training flights' mean
    launch scenario).
    """
    for name, v, lo in (
        ("budget", budget, 2),
        ("n_init", n_init, 1),
        ("n_bootstrap", n_bootstrap, 0),
    ):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise LearnedRuleError(f"{name} = {v!r} must be an integer >= {lo}")
    lf = flights.launch_features()
    mean = lf.mean(axis=0)
    scale = lf.std(axis=0)
    scale = np.where(scale > 1e-12, scale, 1.0)
    z = (lf - mean) / scale
    import torch
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small GPs: threads only contend
    try:
        with threadpool_limits(limits=1):
            return _fit_contextual(
                flights, z, mean, scale, budget, n_init, n_bootstrap, bootstrap_budget, seed
            )
    finally:
        torch.set_num_threads(threads)


def _fit_contextual(
    flights: TrainingFlights,
    z: FloatArray,
    mean: FloatArray,
    scale: FloatArray,
    budget: int,
    n_init: int,
    n_bootstrap: int,
    bootstrap_budget: int,
    seed: int,
) -> LearnedClosingRule:
    best = _optimise_contextual(flights, z, budget, n_init, seed)
    fit: dict[str, Any] = {
        "in_sample_successes": best.successes,
        "in_sample_mean_cqi": best.mean_cqi,
        "n_evaluations": best.n_evaluations,
        "optimiser": "BoTorch SingleTaskGP + qLogExpectedImprovement over a Sobol start",
    }
    if n_bootstrap:
        rng = _seed_rng(seed, 4)
        thetas = []
        for b in range(n_bootstrap):
            rows = rng.integers(0, flights.n_flights, flights.n_flights)
            sub = flights.subset(rows, resample=True)
            zb = z[rows]
            thetas.append(
                _optimise_contextual(
                    sub, zb, bootstrap_budget, min(n_init, bootstrap_budget), seed + 1 + b
                ).theta
            )
        th = np.array(thetas)
        lo, hi = np.quantile(th, [0.025, 0.975], axis=0)
        fit["bootstrap"] = {
            "n": n_bootstrap,
            "budget": bootstrap_budget,
            "theta_interval": [[float(a), float(c)] for a, c in zip(lo, hi, strict=True)],
            "theta_samples": th.tolist(),
        }
    arrays = {"launch_mean": mean, "launch_scale": scale, "theta": best.theta}
    params = {"parameters": ["intercept_s", *[f"slope_{n}_s_per_sd" for n in LAUNCH_FEATURE_NAMES]]}
    return LearnedClosingRule(
        "contextual", flights.close_times_s, arrays, params, flights.provenance, fit
    )


# -------------------------------------------------------------- the scenario-aware refit
def _neighbour_targets(
    z: FloatArray, success: NDArray[np.bool_], bandwidth: float, leave_out: bool
) -> IntArray:
    d2 = np.sum((z[:, None, :] - z[None, :, :]) ** 2, axis=2)
    w = np.exp(-0.5 * d2 / bandwidth**2)
    if leave_out:
        np.fill_diagonal(w, 0.0)
    score = w @ success.astype(np.float64)
    return np.argmax(score, axis=1).astype(np.int64)  # ties: the earliest time


def fit_scenario_aware_rule(
    flights: TrainingFlights,
    *,
    bandwidths: Sequence[float] = (0.25, 0.5, 1.0, 2.0, 4.0, 1e3),
    n_restarts_optimizer: int = 2,
    seed: int = 0,
) -> LearnedClosingRule:
    """:class:`~surrogates.scenario_aware.ScenarioAwareCloseTime` refitted on the table.

    Each flight's target close time is the grid time with the most successes among the
    flights weighted by a Gaussian kernel in standardised launch-feature space (so every
    flight's outcome at every grid time counts); the kernel width is the one of
    ``bandwidths`` (in standard deviations; 1e3 is one fixed time for all) whose
    leave-one-flight-out targets capture the most left-out flights (ties: the wider).  The GP
    then maps each flight's *observed* launch features to its target; the rule rounds its
    prediction to the nearest grid time.
    """
    from surrogates.scenario_aware import ScenarioAwareCloseTime

    if flights.n_flights < 3:
        raise LearnedRuleError(f"n_flights = {flights.n_flights}: the GP needs at least 3")
    lf = flights.launch_features()
    scale = lf.std(axis=0)
    z = (lf - lf.mean(axis=0)) / np.where(scale > 1e-12, scale, 1.0)
    succ = flights.table.success
    rows = np.arange(flights.n_flights)
    scores = {}
    for h in bandwidths:
        if not (math.isfinite(float(h)) and float(h) > 0):
            raise LearnedRuleError(f"bandwidth {h!r} must be a positive number")
        scores[float(h)] = int(succ[rows, _neighbour_targets(z, succ, float(h), True)].sum())
    h_best = max(scores, key=lambda h: (scores[h], h))
    targets = flights.close_times_s[_neighbour_targets(z, succ, h_best, False)]
    lo, hi = float(flights.close_times_s[0]), float(flights.close_times_s[-1])
    sa = ScenarioAwareCloseTime(
        (lo, hi) if hi > lo else (lo, lo + 1e-9),
        feature_labels=DEFAULT_FEATURES,
        n_restarts_optimizer=n_restarts_optimizer,
        random_state=seed,
        deadline_s=max(60.0, hi),
    ).fit(lf, targets)
    arrays = {"sa_features": lf, "sa_close_times_s": targets}
    params = {
        "n_train": int(flights.n_flights),
        "kernel": sa.kernel_params_,
        "alpha": sa.alpha,
        "random_state": int(seed),
        "deadline_s": sa.deadline_s,
        "bandwidth_sd": h_best,
    }
    fit = {
        "loo_successes_by_bandwidth": {repr(h): k for h, k in scores.items()},
        "gp_rule_id": sa.rule_id,
    }
    return LearnedClosingRule(
        "scenario-aware", flights.close_times_s, arrays, params, flights.provenance, fit
    )
