"""Scenario-aware baseline: pick the fixed close time from the scenario the sensors see at launch.

The seed's baseline is one close time optimised for one scenario.  A stronger baseline, and the
honest test of whether a learned policy adds anything beyond "pick the time from the scenario",
is a *map* from the launch-time scenario estimate to a close time (issue 4 item 6):

1. :func:`fit_scenario_aware` draws ``scenarios_n`` training scenarios by Latin hypercube over
   the seed Table 4 DoE (:class:`~capture.scenario.DoESampler` ``"lhs"``), runs
   :func:`~surrogates.optimise.optimise_close_time` for each with a reduced budget, and fits
   the map from each scenario's features to its best close time;
2. :class:`ScenarioAwareCloseTime` is that map as a closing rule
   (:class:`~capture.sim.EpisodicClosingRule`): at the first observation of a run (t = 0, the
   launch-time estimate with seed Table 5 noise) it computes the *estimated* scenario features,
   predicts the close time, clips it to the optimiser's bounds and closes at the first decision
   with ``obs.time_s >=`` that time.

**Features** (:data:`DEFAULT_FEATURES`, the dimensions the DoE varies, from
:meth:`~capture.scenario.DoEBounds.free_labels`): ``distance_m`` (observed: the Euclidean norm
of the estimated target position; the chaser sits at the origin and the target on +z at
``(0, 0, distance_m)``, see :mod:`capture.scenario`), ``orientation_rad[0]`` (observed Euler
angle, scipy ``"xyz"``), ``angular_velocity_rad_s[1]`` and ``[2]`` (observed world-frame angular
velocity).  Fixed DoE dimensions carry no information and are left out.

**Trained on true scenarios, applied to estimated ones.**  The training features are the true
scenarios the optimiser ran (their noise-free description); in flight the rule only has the
estimate.  Seed Table 5's noise is small against the DoE ranges for distance (sigma 0.125 m on a
10 m range) and orientation (sigma pi/72 ~ 0.044 rad on pi/2), but not negligible for the
angular velocity (sigma pi/72 rad/s on a range of pi/9 rad/s, 1/8 of it): a close time that
depends steeply on the spin would be blurred by that noise, and the DoE-wide evaluation (which
uses the noisy estimate) measures the rule as the chaser would fly it.

Example::

    from reliability import MonteCarlo
    from surrogates import BOSettings, fit_scenario_aware, ScenarioAwareCloseTime

    bo = BOSettings(bounds_s=(10.0, 25.0), budget_runs=160, runs_per_point=20, seed=2, confirm_n=0)
    fit = fit_scenario_aware(12, bo, mc=MonteCarlo(store="sa.sqlite"))
    rule = fit.rule
    print(rule.rule_id, rule.cross_validated_error())
    rule.save("scenario_aware.json")
    est = reliability.estimate(ScenarioAwareCloseTime.load("scenario_aware.json"),
                               DoESampler(), n=100, seed=0)
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from capture.config import CaptureConfig
from capture.scenario import DOE_BOUNDS, DoEBounds, DoESampler, Scenario
from capture.sim import Observation
from capture.validation import check_int
from reliability._progress import progress_bar
from reliability.context import MonteCarlo, monte_carlo_or_default, settings_or_default
from surrogates.features import (
    DEFAULT_FEATURES,
    _feature_indices,
    observation_features,
    scenario_features,
)
from surrogates.optimise import (
    Acquisition,
    BOSettings,
    OptimisationResult,
    optimise_close_time,
    validate_bounds,
)

__all__ = [
    "DEFAULT_FEATURES",
    "FORMAT_VERSION",
    "LeaveOneOutError",
    "ScenarioAwareCloseTime",
    "ScenarioAwareFit",
    "fit_scenario_aware",
    "observation_features",
    "scenario_features",
]

log = logging.getLogger(__name__)

#: Version of the JSON layout written by :meth:`ScenarioAwareCloseTime.save`.
FORMAT_VERSION = 1

#: A decision at ``obs.time_s >= close_time_s - TIME_TOLERANCE_S`` closes: a decision time is
#: ``step * dt`` in floating point (``dt = 1/600 s``), so 16 s may read 15.999999999999998.
TIME_TOLERANCE_S = 1e-9

FloatArray = NDArray[np.float64]


# ------------------------------------------------------------------------------ the rule
@dataclass(frozen=True)
class LeaveOneOutError:
    """Leave-one-out cross-validated error of the close-time map.

    Every fold refits the whole pipeline (standardisation and GP hyperparameters) on the other
    points, so the error is honest for the fitting procedure, not only for one kernel.

    :ivar n: training points (folds).
    :ivar rmse_s: root-mean-square error of the LOO predictions, clipped to the bounds (s).
    :ivar mae_s: mean absolute error (s).
    :ivar mean_predictor_rmse_s: RMSE of the trivial rule "predict the mean of the other
        points" (one fixed time for every scenario), LOO as well (s).
    :ivar predictions_s: the (n,) LOO predictions (s), in training order.
    :ivar targets_s: the (n,) optimised close times (s).
    """

    n: int
    rmse_s: float
    mae_s: float
    mean_predictor_rmse_s: float
    predictions_s: tuple[float, ...]
    targets_s: tuple[float, ...]

    @property
    def rmse_ratio(self) -> float:
        """``rmse_s / mean_predictor_rmse_s`` (< 1: the map beats one fixed time; NaN if 0/0)."""
        if self.mean_predictor_rmse_s == 0.0:
            return float("nan")
        return self.rmse_s / self.mean_predictor_rmse_s

    def to_dict(self) -> dict[str, Any]:
        ratio = self.rmse_ratio
        return {
            "n": self.n,
            "method": "leave-one-out (sklearn LeaveOneOut + cross_val_predict), refit per fold",
            "rmse_s": self.rmse_s,
            "mae_s": self.mae_s,
            "mean_predictor_rmse_s": self.mean_predictor_rmse_s,
            "rmse_ratio": ratio if math.isfinite(ratio) else None,
            "predictions_s": list(self.predictions_s),
            "targets_s": list(self.targets_s),
        }


def _kernel(n_features: int, params: dict[str, Any] | None = None) -> Any:
    """``ConstantKernel * RBF(anisotropic) + WhiteKernel``; ``params`` sets the values."""
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    p = params or {}
    length = p.get("length_scale", [1.0] * n_features)
    return ConstantKernel(
        constant_value=float(p.get("constant_value", 1.0)), constant_value_bounds=(1e-3, 1e3)
    ) * RBF(length_scale=[float(x) for x in length], length_scale_bounds=(1e-2, 1e3)) + WhiteKernel(
        noise_level=float(p.get("noise_level", 0.1)), noise_level_bounds=(1e-6, 1e1)
    )


def _kernel_params(kernel: Any) -> dict[str, Any]:
    """The fitted values of a :func:`_kernel` (JSON-able floats, exact)."""
    return {
        "constant_value": float(kernel.k1.k1.constant_value),
        "length_scale": [float(x) for x in np.atleast_1d(kernel.k1.k2.length_scale)],
        "noise_level": float(kernel.k2.noise_level),
    }


def _pipeline(
    kernel: Any, *, optimise: bool, n_restarts: int, random_state: int, alpha: float
) -> Any:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    gp = GaussianProcessRegressor(
        kernel=kernel,
        alpha=alpha,
        normalize_y=True,
        optimizer="fmin_l_bfgs_b" if optimise else None,
        n_restarts_optimizer=n_restarts if optimise else 0,
        random_state=random_state,
    )
    return Pipeline([("scale", StandardScaler()), ("gp", gp)])


def _quiet_fit(model: Any, x: FloatArray, y: FloatArray) -> Any:
    """Fit, logging (not printing) sklearn's convergence warnings (hyperparameters at bounds
    are expected with few points: an irrelevant feature's length scale runs to its bound)."""
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        model.fit(x, y)
    for w in caught:
        if issubclass(w.category, ConvergenceWarning):
            log.info("scenario-aware GP fit: %s", w.message)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return model


def _canonical_hash(payload: dict[str, Any]) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]


class _Episode:
    """One run's state: the close time fixed at the first observation."""

    __slots__ = ("_rule", "close_time_s")

    def __init__(self, rule: ScenarioAwareCloseTime) -> None:
        self._rule = rule
        self.close_time_s: float | None = None

    def __call__(self, obs: Observation) -> bool:
        if self.close_time_s is None:
            self.close_time_s = self._rule.close_time_for(obs)
        return bool(obs.time_s >= self.close_time_s - TIME_TOLERANCE_S)


class ScenarioAwareCloseTime:
    """A closing rule that picks its close time from the launch-time scenario estimate.

    A :class:`sklearn.gaussian_process.GaussianProcessRegressor` maps the scenario features
    (:data:`DEFAULT_FEATURES`, standardised by a ``StandardScaler``) to the optimised close time
    (s), with kernel ``ConstantKernel * RBF(anisotropic length scales) + WhiteKernel`` and
    ``normalize_y=True``.  Why a GP: the training set is small (8-16 scenarios, each costing a
    Bayesian optimisation), the map is expected to be smooth (flight time grows smoothly with
    distance; spin and attitude shift the best moment gradually), a GP with ARD length scales
    interpolates smoothly, switches off features that do not matter (their length scale grows)
    and needs no architecture choices; the WhiteKernel absorbs the noise of each scenario's
    optimum (a reduced-budget BO result); and it gives its own predictive uncertainty.

    Use it anywhere a closing rule goes (``reliability.estimate(rule, DoESampler(), ...)``):
    each run calls :meth:`new_episode` once, and the returned callable fixes the close time at
    its first observation, predicts it, clips it to ``bounds_s`` and closes at the first
    decision with ``obs.time_s >= close time``.  Runs never share state, so one rule serves
    batch and process runners; the object pickles (loky) and its :attr:`rule_id` keys its runs
    in a result store.

    :param bounds_s: ``(t_lo, t_hi)`` close-time bounds (s) the predictions are clipped to (the
        optimiser's search bounds), within ``[0, deadline_s]``.
    :param feature_labels: which :data:`~capture.scenario.SCENARIO_VECTOR_LABELS` entries are
        features (default: the free DoE dimensions).
    :param n_restarts_optimizer: restarts of the GP hyperparameter optimisation.
    :param random_state: seed of those restarts (the fit is deterministic).
    :param alpha: jitter added to the kernel diagonal (sklearn's ``alpha``).
    :param deadline_s: the closing deadline the bounds must respect (s).

    Fitted attributes (after :meth:`fit` or :meth:`load`): ``features_`` (m, d) training
    inputs, ``close_times_s_`` (m,) targets (s), ``kernel_params_`` (fitted hyperparameters)
    and ``model_`` (the sklearn pipeline refitted with ``optimizer=None`` on those
    hyperparameters, so a loaded rule predicts bit for bit as the saved one did).

    Example::

        rule = ScenarioAwareCloseTime((10.0, 25.0)).fit(features, best_times_s)
        rule.predict_close_time_s([30.0, 0.0, 0.0, 0.0])
        estimate(rule, DoESampler(), n=100, seed=0, mc=MonteCarlo(store="runs.sqlite"))
    """

    def __init__(
        self,
        bounds_s: tuple[float, float] = (10.0, 25.0),
        *,
        feature_labels: Sequence[str] = DEFAULT_FEATURES,
        n_restarts_optimizer: int = 5,
        random_state: int = 0,
        alpha: float = 1e-10,
        deadline_s: float = 60.0,
    ) -> None:
        self.bounds_s = validate_bounds(bounds_s, deadline_s)
        self.feature_labels = tuple(feature_labels)
        _feature_indices(self.feature_labels)
        if (
            isinstance(n_restarts_optimizer, bool)
            or not isinstance(n_restarts_optimizer, int)
            or n_restarts_optimizer < 0
        ):
            raise ValueError(f"n_restarts_optimizer = {n_restarts_optimizer!r} must be an int >= 0")
        self.n_restarts_optimizer = n_restarts_optimizer
        self.random_state = int(random_state)
        if not (math.isfinite(float(alpha)) and float(alpha) > 0.0):
            raise ValueError(f"alpha = {alpha!r} must be a positive number")
        self.alpha = float(alpha)
        self.deadline_s = float(deadline_s)
        self.provenance: dict[str, Any] = {}
        self.features_: FloatArray | None = None
        self.close_times_s_: FloatArray | None = None
        self.kernel_params_: dict[str, Any] | None = None
        self.model_: Any = None
        self._rule_id: str | None = None

    # ---- fitting ------------------------------------------------------------------------
    def _check_training(
        self, features: ArrayLike, close_times_s: ArrayLike
    ) -> tuple[FloatArray, FloatArray]:
        x = np.asarray(features, dtype=float)
        y = np.asarray(close_times_s, dtype=float)
        d = len(self.feature_labels)
        if x.ndim != 2 or x.shape[1] != d:
            raise ValueError(
                f"features must have shape (m, {d}) ({', '.join(self.feature_labels)}), got "
                f"{x.shape}"
            )
        if y.shape != (x.shape[0],):
            raise ValueError(
                f"close_times_s must have shape ({x.shape[0]},) to match features, got {y.shape}"
            )
        if x.shape[0] < 3:
            raise ValueError(
                f"need at least 3 training points (scenarios) to fit the GP, got {x.shape[0]}"
            )
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError("features and close_times_s must be finite")
        return x, y

    def fit(self, features: ArrayLike, close_times_s: ArrayLike) -> ScenarioAwareCloseTime:
        """Fit the map from (m, d) scenario ``features`` to (m,) best ``close_times_s`` (s).

        Hyperparameters maximise the log marginal likelihood (L-BFGS-B with
        ``n_restarts_optimizer`` seeded restarts); the rule then refits with ``optimizer=None``
        on the fitted kernel, the same path :meth:`load` takes.  Returns ``self``.

        :raises ValueError: on fewer than 3 points, wrong shapes or non-finite values.
        """
        x, y = self._check_training(features, close_times_s)
        search = self._search_pipeline(x.shape[1])
        _quiet_fit(search, x, y)
        return self._set_fitted(x, y, _kernel_params(search.named_steps["gp"].kernel_))

    def _search_pipeline(self, n_features: int) -> Any:
        """The unfitted pipeline whose fit searches the kernel hyperparameters (the rule's
        restarts, random state and noise)."""
        return _pipeline(
            _kernel(n_features),
            optimise=True,
            n_restarts=self.n_restarts_optimizer,
            random_state=self.random_state,
            alpha=self.alpha,
        )

    def _set_fitted(
        self, x: FloatArray, y: FloatArray, params: dict[str, Any]
    ) -> ScenarioAwareCloseTime:
        model = _pipeline(
            _kernel(x.shape[1], params),
            optimise=False,
            n_restarts=0,
            random_state=self.random_state,
            alpha=self.alpha,
        )
        _quiet_fit(model, x, y)
        self.features_, self.close_times_s_, self.kernel_params_, self.model_ = x, y, params, model
        self._rule_id = "scenario-aware:" + _canonical_hash(self._fitted_payload())
        return self

    def _require_fitted(self) -> None:
        if self.model_ is None:
            raise RuntimeError("ScenarioAwareCloseTime is not fitted: call fit() or load() first")

    # ---- identity and persistence -------------------------------------------------------
    def _fitted_payload(self) -> dict[str, Any]:
        assert self.features_ is not None and self.close_times_s_ is not None
        return {
            "format_version": FORMAT_VERSION,
            "regressor": "sklearn GaussianProcessRegressor, StandardScaler features, "
            "normalize_y=True, ConstantKernel*RBF(ARD)+WhiteKernel",
            "feature_labels": list(self.feature_labels),
            "bounds_s": list(self.bounds_s),
            "deadline_s": self.deadline_s,
            "alpha": self.alpha,
            "n_restarts_optimizer": self.n_restarts_optimizer,
            "random_state": self.random_state,
            "features": self.features_.tolist(),
            "close_times_s": self.close_times_s_.tolist(),
            "kernel": self.kernel_params_,
        }

    @property
    def rule_id(self) -> str:
        """``"scenario-aware:<12 hex>"``: a hash of the fitted data (training inputs, targets,
        kernel hyperparameters, bounds, features), so equal rules share stored runs."""
        self._require_fitted()
        assert self._rule_id is not None
        return self._rule_id

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description: everything :meth:`from_dict` needs, plus provenance."""
        self._require_fitted()
        return {"rule_id": self.rule_id, **self._fitted_payload(), "provenance": self.provenance}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ScenarioAwareCloseTime:
        """Rebuild a fitted rule (refit with ``optimizer=None`` on the stored kernel).

        :raises ValueError: on another format version, missing keys, or a stored ``rule_id``
            that does not match the data (a corrupted or hand-edited file).
        """
        version = data.get("format_version")
        if version != FORMAT_VERSION:
            raise ValueError(
                f"scenario-aware rule format_version = {version!r}; this version reads "
                f"{FORMAT_VERSION}"
            )
        try:
            rule = cls(
                tuple(data["bounds_s"]),
                feature_labels=tuple(data["feature_labels"]),
                n_restarts_optimizer=int(data["n_restarts_optimizer"]),
                random_state=int(data["random_state"]),
                alpha=float(data["alpha"]),
                deadline_s=float(data["deadline_s"]),
            )
            x, y = rule._check_training(data["features"], data["close_times_s"])
            params = dict(data["kernel"])
        except KeyError as err:
            raise ValueError(f"scenario-aware rule data lacks key {err.args[0]!r}") from err
        rule._set_fitted(x, y, params)
        rule.provenance = dict(data.get("provenance", {}))
        stored = data.get("rule_id")
        if stored is not None and stored != rule.rule_id:
            raise ValueError(
                f"scenario-aware rule: stored rule_id {stored!r} does not match its data "
                f"({rule.rule_id!r}); the file was changed"
            )
        return rule

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON to ``path``; returns the path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8")
        return p

    @classmethod
    def load(cls, path: str | Path) -> ScenarioAwareCloseTime:
        """Read a rule written by :meth:`save` (predictions identical bit for bit)."""
        p = Path(path)
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except OSError as err:
            raise ValueError(f"cannot read scenario-aware rule {p}: {err.strerror}") from err
        except json.JSONDecodeError as err:
            raise ValueError(f"{p} is not valid JSON: {err}") from err
        return cls.from_dict(data)

    # ---- prediction ---------------------------------------------------------------------
    def predict_close_time_s(self, features: ArrayLike, return_std: bool = False) -> Any:
        """Predicted close time (s), clipped to ``bounds_s``.

        :param features: (d,) one scenario or (m, d) many, in :attr:`feature_labels` order
            (see :func:`scenario_features` / :func:`observation_features`).
        :param return_std: also return the GP's predictive standard deviation (s, unclipped;
            it includes the WhiteKernel noise level).
        :return: a float for (d,) input, an (m,) array for (m, d); with ``return_std`` a pair.
        """
        self._require_fitted()
        x = np.asarray(features, dtype=float)
        single = x.ndim == 1
        x2 = np.atleast_2d(x)
        d = len(self.feature_labels)
        if x2.ndim != 2 or x2.shape[1] != d:
            raise ValueError(f"features must have shape ({d},) or (m, {d}), got {x.shape}")
        if return_std:
            mean, std = self.model_.predict(x2, return_std=True)
        else:
            mean, std = self.model_.predict(x2), None
        t = np.clip(np.asarray(mean, dtype=float), self.bounds_s[0], self.bounds_s[1])
        out: Any = float(t[0]) if single else t
        if return_std:
            s = np.asarray(std, dtype=float)
            return out, (float(s[0]) if single else s)
        return out

    def close_time_for(self, obs: Observation) -> float:
        """Close time (s) for a run whose launch observation is ``obs``."""
        return float(self.predict_close_time_s(observation_features(obs, self.feature_labels)))

    def close_time_for_scenario(self, scenario: Scenario) -> float:
        """Close time (s) the rule would pick if it saw ``scenario`` without noise."""
        return float(self.predict_close_time_s(scenario_features(scenario, self.feature_labels)))

    def new_episode(self, seed: int = 0, sample_index: int = 0) -> Callable[[Observation], bool]:
        """A fresh per-run decision function (:class:`~capture.sim.EpisodicClosingRule`); the
        run's identity is not needed (the rule draws no random numbers)."""
        self._require_fitted()
        return _Episode(self)

    # ---- validation ---------------------------------------------------------------------
    def cross_validated_error(self) -> LeaveOneOutError:
        """Leave-one-out error of the fitting procedure on the training data (s).

        ``sklearn.model_selection.cross_val_predict`` with ``LeaveOneOut``: each fold refits
        the scaler and re-optimises the GP hyperparameters on the other ``m - 1`` points;
        predictions are clipped to the bounds as the rule clips them.  The same is done for a
        ``DummyRegressor(strategy="mean")`` (one fixed time for all scenarios) for comparison.
        """
        self._require_fitted()
        from sklearn.dummy import DummyRegressor
        from sklearn.model_selection import LeaveOneOut, cross_val_predict

        assert self.features_ is not None and self.close_times_s_ is not None
        x, y = self.features_, self.close_times_s_
        model = self._search_pipeline(x.shape[1])
        from sklearn.exceptions import ConvergenceWarning

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            pred = cross_val_predict(model, x, y, cv=LeaveOneOut())
        pred = np.clip(np.asarray(pred, dtype=float), self.bounds_s[0], self.bounds_s[1])
        dummy = cross_val_predict(DummyRegressor(strategy="mean"), x, y, cv=LeaveOneOut())
        err = pred - y
        return LeaveOneOutError(
            n=int(y.size),
            rmse_s=float(np.sqrt(np.mean(err**2))),
            mae_s=float(np.mean(np.abs(err))),
            mean_predictor_rmse_s=float(np.sqrt(np.mean((np.asarray(dummy) - y) ** 2))),
            predictions_s=tuple(float(v) for v in pred),
            targets_s=tuple(float(v) for v in y),
        )

    def __repr__(self) -> str:
        if self.close_times_s_ is None:
            state = "unfitted"
        else:
            state = f"rule_id={self._rule_id!r}, m={len(self.close_times_s_)}"
        return f"ScenarioAwareCloseTime(bounds_s={self.bounds_s}, {state})"


# ------------------------------------------------------------------------------ training
@dataclass(frozen=True, eq=False)
class ScenarioAwareFit:
    """What :func:`fit_scenario_aware` produced.

    :ivar rule: the fitted :class:`ScenarioAwareCloseTime`.
    :ivar scenarios: the training scenarios (Latin hypercube over the DoE).
    :ivar results: one :class:`~surrogates.optimise.OptimisationResult` per scenario.
    :ivar runs_used: Monte Carlo runs over all scenarios (search runs; confirmations extra).
    :ivar settings: the arguments that fix the training (JSON-able).
    """

    rule: ScenarioAwareCloseTime
    scenarios: tuple[Scenario, ...]
    results: tuple[OptimisationResult, ...] = field(repr=False)
    runs_used: int
    settings: dict[str, Any]

    @property
    def best_close_times_s(self) -> tuple[float, ...]:
        """Each scenario's optimised close time (s), the training targets."""
        return tuple(r.best_close_time_s for r in self.results)

    def on_bound(self, tolerance_s: float | None = None) -> tuple[bool, ...]:
        """Whether each scenario's optimum lies on a search bound, within ``tolerance_s``
        (default 1% of the search range, at least 0.01 s): then the true optimum may lie
        outside the bounds, and the rule's clipping hides it."""
        lo, hi = self.rule.bounds_s
        tol = max(0.01, 0.01 * (hi - lo)) if tolerance_s is None else float(tolerance_s)
        return tuple(
            bool(min(abs(t - lo), abs(t - hi)) <= tol + 1e-9) for t in self.best_close_times_s
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (per-scenario optimum, runs, stop reason; no models)."""
        bound = self.on_bound()
        return {
            "rule_id": self.rule.rule_id,
            "runs_used": self.runs_used,
            "settings": self.settings,
            "scenarios": [
                {
                    "scenario": s.to_dict(),
                    "features": scenario_features(s, self.rule.feature_labels).tolist(),
                    "best_close_time_s": r.best_close_time_s,
                    "best_posterior_mean": r.best_posterior[0],
                    "best_on_bound": b,
                    "runs_used": r.runs_used,
                    "stop_reason": r.stop_reason,
                    "study": r.settings.get("study"),
                }
                for s, r, b in zip(self.scenarios, self.results, bound, strict=True)
            ],
        }


def _scenario_study(prefix: str, i: int, scenario: Scenario) -> str:
    digest = _canonical_hash(scenario.to_dict())[:8]
    return f"{prefix}:{i:02d}:{digest}"


def _checked_training(
    scenarios_n: Any, bo: BOSettings, design_seed: Any, config: CaptureConfig
) -> tuple[int, BOSettings]:
    """``scenarios_n`` and the per-scenario BO settings of :func:`fit_scenario_aware`,
    checked (bounds, budgets, seeds) and with ``n_initial`` filled in."""
    if isinstance(scenarios_n, bool) or not isinstance(scenarios_n, int | np.integer):
        raise ValueError(f"scenarios_n = {scenarios_n!r} must be an int >= 3")
    if int(scenarios_n) < 3:
        raise ValueError(
            f"scenarios_n = {scenarios_n} must be an int >= 3 (the GP needs at least 3 training "
            "scenarios; 8-16 are suggested)"
        )
    scenarios_n = int(scenarios_n)
    bounds = validate_bounds(bo.bounds_s, config.closing.close_deadline_s)
    budget_runs_per_scenario, runs_per_point = bo.budget_runs, bo.runs_per_point
    for name, value, minimum in (
        ("budget_runs_per_scenario", budget_runs_per_scenario, 1),
        ("runs_per_point", runs_per_point, 1),
        ("batch_size", bo.batch_size, 1),
        ("seed", bo.seed, 0),
        ("design_seed", design_seed, 0),
        ("confirm_n", bo.confirm_n, 0),
    ):
        check_int(name, value, minimum=minimum)
    n_init = max(4, 2 * bo.batch_size) if bo.n_initial is None else int(bo.n_initial)
    if budget_runs_per_scenario < n_init * runs_per_point:
        raise ValueError(
            f"budget_runs_per_scenario = {budget_runs_per_scenario} is smaller than one BO's "
            f"initial design: n_initial * runs_per_point = {n_init} * {runs_per_point} = "
            f"{n_init * runs_per_point}"
        )
    per_scenario = bo.replace(
        bounds_s=bounds,
        budget_runs=int(budget_runs_per_scenario),
        runs_per_point=int(runs_per_point),
        batch_size=int(bo.batch_size),
        seed=int(bo.seed),
        n_initial=n_init,
        confirm_n=int(bo.confirm_n),
    )
    return scenarios_n, per_scenario


#: The per-scenario BO settings of :func:`fit_scenario_aware` unless given.
SCENARIO_AWARE_BO = BOSettings(budget_runs=160, runs_per_point=20, seed=2, confirm_n=0)


def fit_scenario_aware(
    scenarios_n: int,
    bo: BOSettings | None = None,
    *,
    mc: MonteCarlo | None = None,
    design_seed: int = 0,
    doe_bounds: DoEBounds = DOE_BOUNDS,
    feature_labels: Sequence[str] = DEFAULT_FEATURES,
    n_restarts_optimizer: int = 5,
    acquisition: Acquisition | None = None,
    progress: bool = False,
    on_scenario: Callable[[int, Scenario, OptimisationResult], None] | None = None,
) -> ScenarioAwareFit:
    """Optimise the close time for a Latin hypercube of scenarios and fit the scenario-aware rule.

    1. ``DoESampler("lhs", seed=design_seed, bounds=doe_bounds).sample(scenarios_n)``;
    2. for scenario ``i``: :func:`~surrogates.optimise.optimise_close_time` with
       ``bo.budget_runs`` runs, ``bo.runs_per_point`` runs per close time and study seed
       ``bo.seed`` (every scenario uses the same noise draws by sample index, so differences in
       the optimum between scenarios are not blurred by different noise), stored in study
       ``"<study>:<i>:<scenario hash>"`` so an interrupted training resumes scenario by
       scenario;
    3. fit :class:`ScenarioAwareCloseTime` on the *true* scenarios' features -> best close
       times.  The rule is applied to *estimated* scenarios (what the chaser has at launch);
       seed Table 5's noise is small against the DoE ranges (see the module docstring).

    Use a ``seed`` different from the one the rule will be evaluated with, so no evaluation run
    shares its noise draws with a training run.

    :param scenarios_n: training scenarios, >= 3 (the issue suggests 8-16).
    :param bo: each scenario's BO (:class:`~surrogates.optimise.BOSettings`; default
        :data:`SCENARIO_AWARE_BO`: budget 160 runs, 20 runs per close time, seed 2, no
        confirmation, since the targets only need the optimum, not its reliability); its
        ``bounds_s`` are also the rule's clipping bounds, its ``seed`` the training runs'.
    :param mc: where the runs go (:class:`reliability.MonteCarlo`; the store makes training
        resumable; its study name, default ``"scenario-aware"``, prefixes the per-scenario
        study names; tests use a synthetic simulator).
    :param design_seed: seed of the Latin hypercube of scenarios.
    :param doe_bounds: the scenario box (default seed Table 4).
    :param feature_labels: the rule's features.
    :param n_restarts_optimizer: GP hyperparameter restarts of the rule.
    :param acquisition: each BO's acquisition (see :func:`~surrogates.optimise_close_time`).
    :param progress: draw a progress bar (runs, with ETA) on stderr.
    :param on_scenario: called after each scenario's optimisation with ``(i, scenario, result)``.
    :raises ValueError: on ``scenarios_n < 3``, empty/inverted bounds, a budget below the BO's
        initial design, or other invalid values (the message names the field and the range),
        before any run.
    """
    bo = settings_or_default(BOSettings, bo, caller="fit_scenario_aware", default=SCENARIO_AWARE_BO)
    mc = monte_carlo_or_default(mc)
    study = mc.study_name("scenario-aware")
    config = mc.capture_config
    scenarios_n, bo = _checked_training(scenarios_n, bo, design_seed, config)
    bounds = bo.bounds_s
    rule = ScenarioAwareCloseTime(
        bounds,
        feature_labels=feature_labels,
        n_restarts_optimizer=n_restarts_optimizer,
        deadline_s=config.closing.close_deadline_s,
    )
    scenarios = DoESampler("lhs", seed=int(design_seed), bounds=doe_bounds).sample(scenarios_n)
    settings: dict[str, Any] = {
        "scenarios_n": scenarios_n,
        "design": f"DoESampler('lhs', seed={int(design_seed)})",
        "doe_bounds": {
            "lower": doe_bounds.lower_vector().tolist(),
            "upper": doe_bounds.upper_vector().tolist(),
        },
        "bounds_s": list(bounds),
        "budget_runs_per_scenario": bo.budget_runs,
        "runs_per_point": bo.runs_per_point,
        "batch_size": bo.batch_size,
        "n_initial": bo.n_initial,
        "seed": bo.seed,
        "tolerance": bo.tolerance,
        "confirm_n": bo.confirm_n,
        "rng_seed": bo.rng_seed,
        "study": study,
        "trained_on": "true scenarios (features from Scenario.as_vector)",
        "applied_to": "estimated scenarios (features from the t = 0 Observation)",
    }
    results: list[OptimisationResult] = []
    with mc.replace(config=config).opened() as ctx:
        total = scenarios_n * bo.budget_runs
        with progress_bar(total, "scenario-aware BO", progress) as bar:
            for i, scenario in enumerate(scenarios):
                done_before = bar.completed

                def advance(it: Any, base: int = done_before) -> None:
                    bar.advance(max(0, base + it.runs_used - bar.completed))

                res = optimise_close_time(
                    scenario,
                    bo,
                    mc=ctx.replace(study=_scenario_study(study, i, scenario)),
                    acquisition=acquisition,
                    on_iteration=advance,
                )
                bar.advance(max(0, done_before + res.runs_used - bar.completed))
                results.append(res)
                log.info(
                    "scenario-aware/scenario=%d distance_m=%.2f best_close_time_s=%g runs=%d",
                    i,
                    scenario.distance_m,
                    res.best_close_time_s,
                    res.runs_used,
                )
                if on_scenario is not None:
                    on_scenario(i, scenario, res)
    features = np.array([scenario_features(s, rule.feature_labels) for s in scenarios])
    rule.fit(features, [r.best_close_time_s for r in results])
    rule.provenance = {"training": settings}
    return ScenarioAwareFit(
        rule=rule,
        scenarios=tuple(scenarios),
        results=tuple(results),
        runs_used=sum(r.runs_used for r in results),
        settings=settings,
    )
