"""GP surrogates of capture reliability versus the close time (BoTorch ``SingleTaskGP``).

Two small scikit-learn-style wrappers around a 1-D ``botorch.models.SingleTaskGP`` with
*known, per-point* observation noise (``train_Yvar``), inputs normalised over the search
bounds (``Normalize``), outputs standardised (``Standardize``) and hyperparameters fitted by
``fit_gpytorch_mll`` (BoTorch defaults: RBF kernel with a dimension-scaled log-normal
lengthscale prior):

- :class:`SuccessGP` — P[success] vs close time from Monte Carlo proportions ``k / n``;
- :class:`CQIGP` — mean CQI vs close time from per-point sample means and their variance.

**Why a Gaussian likelihood on smoothed proportions, not a latent GP with a Bernoulli
likelihood.**  The optimiser evaluates each close time with ``n`` runs (tens to a hundred),
so each point is a binomial proportion whose sampling distribution is close to normal with a
variance we *know*, ``p(1 - p) / n``.  Giving that variance to an exact GP
(``SingleTaskGP(train_X, train_Y, train_Yvar)``) keeps inference closed-form (one Cholesky of
an ``m x m`` matrix for ``m`` close times, not ``sum(n)`` runs), its hyperparameters are fitted
by the exact marginal likelihood, and the model plugs straight into BoTorch's
``qLogNoisyExpectedImprovement``.  A latent Bernoulli GP is the exact model of single runs but
needs an approximate posterior (variational or Laplace) over one latent value per run, is
slower by orders of magnitude at our data sizes, and its acquisition values are themselves
approximations.  The price of the normal approximation is at the edges: at ``k = 0`` or
``k = n`` the raw variance would be 0 and the GP would interpolate an extreme proportion
exactly.  So proportions are smoothed away from 0 and 1 first::

    p~ = (k + 1/2) / (n + 1)          (Jeffreys-like add-half; p~ in (0, 1) for all k)
    var = p~ (1 - p~) / n             (never 0)

which shrinks extreme points slightly towards 1/2 and gives them a non-zero noise.  The GP is
on the probability scale (its mean is directly the objective), so its Gaussian intervals can
spill outside [0, 1]; :meth:`SuccessGP.predict` clips them for reporting.  Coverage of the
95% intervals on synthetic proportions is tested (``tests/surrogates/test_models.py``).

Two caveats, both documented where they matter: with common random numbers the noises at
different close times are positively correlated (the same runs), which the GP treats as
independent — it then over-states the noise of *differences* between close times, i.e. errs
on the cautious side; and evaluating the same close time twice with the same seed repeats the
same runs, so the optimiser never does that.

Shapes (BoTorch conventions): the GP's ``train_X`` is ``m x 1`` (close time in s), ``train_Y``
and ``train_Yvar`` are ``m x 1``; :meth:`predict` takes ``x`` of shape ``(q,)`` and returns
three ``(q,)`` numpy arrays.

Example::

    gp = SuccessGP(bounds_s=(8.0, 24.0)).fit([10.0, 14.0, 18.0, 22.0], k=[3, 15, 18, 6],
                                               n=[20, 20, 20, 20])
    mean, lower, upper = gp.predict(np.linspace(8.0, 24.0, 50))
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from scipy.stats import norm

__all__ = [
    "CQIGP",
    "SuccessGP",
    "observation_noise",
    "quiet_gp_fit",
    "smoothed_proportion",
    "torch_threads",
]

FloatArray = NDArray[np.float64]
DTYPE = torch.float64


@contextlib.contextmanager
def torch_threads(n: int | None = 1) -> Iterator[None]:
    """Run the block with ``torch.set_num_threads(n)``, restoring the old value after.

    These GPs are tiny (tens of points): torch's intra-op threads only add overhead, and on a
    machine whose cores are busy with simulations they made fitting ~4x slower.  None leaves
    the setting alone.  (The thread count is process-global: don't use this while another
    thread runs heavy torch work.)
    """
    old = torch.get_num_threads()
    if n is not None and n != old:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if n is not None and n != old:
            torch.set_num_threads(old)


def smoothed_proportion(k: ArrayLike, n: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Smoothed proportion ``(k + 1/2) / (n + 1)`` and its variance ``p~(1 - p~) / n``.

    :param k: successes, shape ``(m,)``, integers in [0, n].
    :param n: runs, shape ``(m,)``, integers >= 1.
    :return: ``(p_tilde, variance)``, each ``(m,)``.
    """
    k_arr = np.asarray(k, dtype=float)
    n_arr = np.asarray(n, dtype=float)
    p = (k_arr + 0.5) / (n_arr + 1.0)
    return p, p * (1.0 - p) / n_arr


def observation_noise(y: FloatArray, var: FloatArray) -> torch.Tensor:
    """Fixed observation-noise variances ``var`` (m,) as a ``(m, 1)`` tensor, floored relative
    to the scale of the observations ``y`` (m,): Standardize divides the variances by var(y),
    and an exactly-constant y would make both zero."""
    floor = 1e-10 * max(1.0, float(np.var(y)))
    return torch.tensor(np.maximum(var, floor), dtype=DTYPE).unsqueeze(-1)


@contextlib.contextmanager
def quiet_gp_fit() -> Iterator[None]:
    """Build and fit a GP on one torch thread without BoTorch's input-data warnings.

    Constant observations (e.g. every point k = 0) are legitimate data: Standardize then keeps
    unit scale, and BoTorch's "not standardized" warning (and the fit's RuntimeWarnings) are
    noise here.
    """
    from botorch.exceptions.warnings import InputDataWarning

    with warnings.catch_warnings(), torch_threads(1):
        warnings.simplefilter("ignore", category=InputDataWarning)
        warnings.simplefilter("ignore", category=RuntimeWarning)
        yield


def _check_bounds(bounds_s: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(b) for b in bounds_s)
    except (TypeError, ValueError) as err:
        raise ValueError(f"bounds_s = {bounds_s!r} must be two numbers (t_lo, t_hi) in s") from err
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"bounds_s = {bounds_s!r} must be finite with t_lo < t_hi (s)")
    return lo, hi


def _as_1d(name: str, values: ArrayLike) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D sequence, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _same_length_1d(**values: ArrayLike) -> list[FloatArray]:
    """Each of ``values`` as by :func:`_as_1d`, in order; all must have the same length."""
    arrays = [_as_1d(name, v) for name, v in values.items()]
    if len({a.size for a in arrays}) > 1:
        *first, last = values
        raise ValueError(
            f"{', '.join(first)} and {last} must have the same length, got "
            f"{', '.join(str(a.size) for a in arrays)}"
        )
    return arrays


class _FixedNoiseGP1D:
    """A 1-D ``SingleTaskGP`` with known per-point noise; subclasses map data to (y, var)."""

    #: Intervals of :meth:`predict` are clipped to this range (None: not clipped).
    clip: tuple[float, float] | None = None

    def __init__(self, bounds_s: Sequence[float], confidence_level: float = 0.95) -> None:
        self.bounds_s = _check_bounds(bounds_s)
        c = float(confidence_level)
        if not (math.isfinite(c) and 0.0 < c < 1.0):
            raise ValueError(f"confidence_level = {confidence_level!r} must be in (0, 1)")
        self.confidence_level = c
        self.model_: Any = None

    def _fit_xyv(self, x: FloatArray, y: FloatArray, var: FloatArray) -> None:
        """Fit on close times ``x`` (m,), observations ``y`` (m,) with noise variances ``var``."""
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskGP
        from botorch.models.transforms.input import Normalize
        from botorch.models.transforms.outcome import Standardize
        from gpytorch.mlls import ExactMarginalLogLikelihood

        lo, hi = self.bounds_s
        if np.any(x < lo) or np.any(x > hi):
            raise ValueError(
                f"close_times_s {x.tolist()} must lie within bounds_s = [{lo:g}, {hi:g}] s"
            )
        train_x = torch.tensor(x, dtype=DTYPE).unsqueeze(-1)  # m x 1
        train_y = torch.tensor(y, dtype=DTYPE).unsqueeze(-1)  # m x 1
        train_yvar = observation_noise(y, var)
        with quiet_gp_fit():
            model = SingleTaskGP(
                train_x,
                train_y,
                train_yvar,
                input_transform=Normalize(d=1, bounds=torch.tensor([[lo], [hi]], dtype=DTYPE)),
                outcome_transform=Standardize(m=1),
            )
            mll = ExactMarginalLogLikelihood(model.likelihood, model)
            fit_gpytorch_mll(mll)
        model.eval()
        self.model_ = model
        self.train_x_, self.train_y_, self.train_yvar_ = x, y, var

    def _check_fitted(self) -> Any:
        if self.model_ is None:
            raise RuntimeError(f"{type(self).__name__} is not fitted; call fit() first")
        return self.model_

    def posterior_mean_std(self, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Posterior mean and standard deviation of the latent function (no observation
        noise) at close times ``x`` (s), shape ``(q,)`` -> two ``(q,)`` arrays."""
        model = self._check_fitted()
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        with torch.no_grad(), torch_threads(1):
            post = model.posterior(torch.tensor(xs, dtype=DTYPE).unsqueeze(-1))  # q x 1
            mean = post.mean.squeeze(-1).numpy().astype(float)
            std = post.variance.clamp_min(0.0).sqrt().squeeze(-1).numpy().astype(float)
        return mean, std

    def predict(self, x: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Posterior mean and two-sided ``confidence_level`` interval of the latent function.

        :param x: close times (s), shape ``(q,)`` (a scalar is treated as ``(1,)``).
        :return: ``(mean, lower, upper)``, each ``(q,)``; for :class:`SuccessGP` clipped to
            [0, 1].
        """
        mean, std = self.posterior_mean_std(x)
        z = float(norm.ppf(0.5 + self.confidence_level / 2.0))
        lower, upper = mean - z * std, mean + z * std
        if self.clip is not None:
            a, b = self.clip
            mean, lower, upper = (np.clip(v, a, b) for v in (mean, lower, upper))
        return mean, lower, upper


class SuccessGP(_FixedNoiseGP1D):
    """GP of capture success probability versus close time, from Monte Carlo proportions.

    Fits ``SingleTaskGP(train_X, train_Y, train_Yvar)`` with ``train_Y`` the smoothed
    proportions ``(k + 1/2) / (n + 1)`` and ``train_Yvar = p~(1 - p~) / n`` (see the module
    docstring for why, versus a latent Bernoulli GP).

    :param bounds_s: ``(t_lo, t_hi)`` search bounds in s; inputs are normalised to [0, 1] over
        them (``Normalize``).
    :param confidence_level: of the intervals :meth:`predict` returns (default 0.95).

    Learned attributes: ``model_`` (the fitted ``SingleTaskGP``), ``train_x_`` (m,) close
    times, ``train_y_`` (m,) smoothed proportions, ``train_yvar_`` (m,) their variances.
    """

    clip = (0.0, 1.0)

    def __init__(
        self, bounds_s: Sequence[float] = (0.0, 60.0), confidence_level: float = 0.95
    ) -> None:
        super().__init__(bounds_s, confidence_level)

    def fit(self, close_times_s: ArrayLike, k: ArrayLike, n: ArrayLike) -> SuccessGP:
        """Fit to ``k[i]`` successes in ``n[i]`` runs at ``close_times_s[i]`` (s).

        :param close_times_s: shape ``(m,)``, within ``bounds_s``.
        :param k: shape ``(m,)``, integers in [0, n].
        :param n: shape ``(m,)``, integers >= 1.
        :return: self.
        """
        x, k_arr, n_arr = _same_length_1d(close_times_s=close_times_s, k=k, n=n)
        if np.any(n_arr < 1) or np.any(k_arr < 0) or np.any(k_arr > n_arr):
            raise ValueError(
                f"need 0 <= k <= n and n >= 1, got k = {k_arr.tolist()}, n = {n_arr.tolist()}"
            )
        if np.any(k_arr != np.round(k_arr)) or np.any(n_arr != np.round(n_arr)):
            raise ValueError(
                f"k and n must be integers, got k = {k_arr.tolist()}, n = {n_arr.tolist()}"
            )
        p, var = smoothed_proportion(k_arr, n_arr)
        self._fit_xyv(x, p, var)
        return self


class CQIGP(_FixedNoiseGP1D):
    """GP of the mean Capture Quality Index versus close time.

    Each point's noise is the variance of its sample mean, ``s^2 / n`` (``s^2`` the sample
    variance of the CQI over the point's non-diverged runs).  Intervals are not clipped.

    :param bounds_s: ``(t_lo, t_hi)`` search bounds in s (``Normalize`` over them).
    :param confidence_level: of the intervals :meth:`predict` returns (default 0.95).
    """

    def __init__(
        self, bounds_s: Sequence[float] = (0.0, 60.0), confidence_level: float = 0.95
    ) -> None:
        super().__init__(bounds_s, confidence_level)

    def fit(self, close_times_s: ArrayLike, mean_cqi: ArrayLike, var_of_mean: ArrayLike) -> CQIGP:
        """Fit to sample means ``mean_cqi[i]`` with variances ``var_of_mean[i]`` (= s^2 / n).

        :param close_times_s: shape ``(m,)`` (s), within ``bounds_s``.
        :param mean_cqi: shape ``(m,)``.
        :param var_of_mean: shape ``(m,)``, >= 0.
        :return: self.
        """
        x, y, v = _same_length_1d(
            close_times_s=close_times_s, mean_cqi=mean_cqi, var_of_mean=var_of_mean
        )
        if np.any(v < 0):
            raise ValueError(f"var_of_mean must be >= 0, got {v.tolist()}")
        self._fit_xyv(x, y, v)
        return self

    @staticmethod
    def mean_and_variance(cqi: ArrayLike) -> tuple[float, float]:
        """Sample mean and variance of the mean (``s^2 / n``) of CQI values, NaNs dropped
        (NaN, NaN when fewer than 2 remain)."""
        arr = np.asarray(cqi, dtype=float)
        arr = arr[np.isfinite(arr)]
        if arr.size < 2:
            return float("nan"), float("nan")
        return float(arr.mean()), float(arr.var(ddof=1) / arr.size)
