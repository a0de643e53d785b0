"""The multi-fidelity GP of P[success] over (design, fidelity) (issue 15; BoTorch).

:class:`MultiFidelitySuccessGP`: BoTorch's ``SingleTaskMultiFidelityGP`` on (unit-cube design,
fidelity ``s``) with ``s = 1`` (:data:`TARGET_S`) the target fidelity and ``s = 0``
(:data:`LOW_S`) the cheap one.  Its default linear-truncated fidelity kernel is ``k_0(x, x') +
(1-s)(1-s') (1+ss')^p k_1(x, x')``, i.e. at two fidelities: low = target + an independent
smooth bias GP, which is how the small net relates to the full one (biased, correlated).  The
observation noise is binomial and known, as in :class:`~surrogates.models.SuccessGP`:
``p~ = (k + 1/2) / (n + 1)``, ``train_Yvar = p~ (1 - p~) / n``.

:func:`surrogates.design_results.fit_design_gp` fits it to a search's evaluated points.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray

from surrogates.models import (
    DTYPE,
    observation_noise,
    quiet_gp_fit,
    smoothed_proportion,
    torch_threads,
)

__all__ = ["LOW_S", "TARGET_S", "MultiFidelitySuccessGP"]

#: Fidelity input of the GP: the target fidelity and the cheap one.
TARGET_S = 1.0
LOW_S = 0.0


class MultiFidelitySuccessGP:
    """GP of P[success] over (unit-cube design, fidelity), from Monte Carlo proportions.

    ``SingleTaskMultiFidelityGP(train_X, train_Y, train_Yvar, data_fidelities=[dim])`` with
    ``train_X`` = ``m x (dim + 1)`` (design in [0, 1]^dim, then the fidelity ``s``),
    ``train_Y`` the smoothed proportions and ``train_Yvar`` their binomial variances
    (:func:`~surrogates.models.smoothed_proportion`), outputs standardised.  With one
    fidelity only it is the same model restricted to ``s = 1`` (the fidelity kernel's bias
    term then carries no data).

    :param dim: number of design variables.
    :param confidence_level: of the intervals of :meth:`predict` (default 0.95).
    """

    def __init__(self, dim: int, confidence_level: float = 0.95) -> None:
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise ValueError(f"dim = {dim!r} must be an int >= 1")
        self.dim = dim
        self.confidence_level = float(confidence_level)
        self.model_: Any = None

    def fit(
        self, x_unit: ArrayLike, s: ArrayLike, k: ArrayLike, n: ArrayLike
    ) -> MultiFidelitySuccessGP:
        """Fit to ``k[i]`` successes in ``n[i]`` runs of design ``x_unit[i]`` (m, dim) at
        fidelity ``s[i]`` (m,) in [0, 1]."""
        from botorch.fit import fit_gpytorch_mll
        from botorch.models import SingleTaskMultiFidelityGP
        from gpytorch.mlls import ExactMarginalLogLikelihood

        x = np.asarray(x_unit, dtype=float).reshape(-1, self.dim)
        s_arr = np.asarray(s, dtype=float).reshape(-1)
        k_arr, n_arr = np.asarray(k, dtype=float), np.asarray(n, dtype=float)
        if not (x.shape[0] == s_arr.size == k_arr.size == n_arr.size) or x.shape[0] == 0:
            raise ValueError(
                f"x_unit, s, k and n must have the same non-zero length, got {x.shape[0]}, "
                f"{s_arr.size}, {k_arr.size}, {n_arr.size}"
            )
        if np.any(n_arr < 1) or np.any(k_arr < 0) or np.any(k_arr > n_arr):
            raise ValueError(f"need 0 <= k <= n and n >= 1, got k = {k_arr}, n = {n_arr}")
        p, var = smoothed_proportion(k_arr, n_arr)
        train_x = torch.tensor(np.column_stack([x, s_arr]), dtype=DTYPE)
        train_y = torch.tensor(p, dtype=DTYPE).unsqueeze(-1)
        train_yvar = observation_noise(p, var)
        with quiet_gp_fit():
            model = SingleTaskMultiFidelityGP(
                train_x, train_y, train_yvar, data_fidelities=[self.dim]
            )
            fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
        model.eval()
        self.model_ = model
        self.train_x_, self.train_s_, self.train_y_, self.train_yvar_ = x, s_arr, p, var
        return self

    def _check(self) -> Any:
        if self.model_ is None:
            raise RuntimeError("MultiFidelitySuccessGP is not fitted; call fit() first")
        return self.model_

    def posterior_mean_std(
        self, x_unit: ArrayLike, s: float = TARGET_S
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Latent mean and standard deviation at designs ``x_unit`` (q, dim), fidelity ``s``."""
        model = self._check()
        x = np.asarray(x_unit, dtype=float).reshape(-1, self.dim)
        xs = torch.tensor(np.column_stack([x, np.full(x.shape[0], s)]), dtype=DTYPE)
        with torch.no_grad(), torch_threads(1):
            post = model.posterior(xs)
            mean = post.mean.squeeze(-1).numpy().astype(float)
            std = post.variance.clamp_min(0.0).sqrt().squeeze(-1).numpy().astype(float)
        return mean, std

    def predict(
        self, x_unit: ArrayLike, s: float = TARGET_S
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Posterior mean and ``confidence_level`` interval of P[success], clipped to [0, 1]."""
        from scipy.stats import norm

        mean, std = self.posterior_mean_std(x_unit, s)
        z = float(norm.ppf(0.5 + self.confidence_level / 2.0))
        return tuple(np.clip(v, 0.0, 1.0) for v in (mean, mean - z * std, mean + z * std))  # type: ignore[return-value]

    def feasibility(
        self, x_unit: ArrayLike, target: float, s: float = TARGET_S
    ) -> NDArray[np.float64]:
        """Posterior probability ``P[P(x) >= target]`` at the designs (q,)."""
        from scipy.stats import norm

        mean, std = self.posterior_mean_std(x_unit, s)
        return np.asarray(norm.cdf((mean - target) / np.maximum(std, 1e-12)), dtype=float)
