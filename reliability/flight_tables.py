"""What a dense close-time table answers with no new simulation (issue 32, item 4).

A :class:`CloseTimeTable` holds, for N flights (runs of a study) and a grid of T close times,
whether closing that flight at that time captures the target (and its CQI): the outcome of
every fixed close time on every flight, built from counterfactual flights
(:mod:`capture.flights`, :mod:`capture.branching`). From it:

- :meth:`~CloseTimeTable.success_curve`: P[success] against close time over the flights, each
  point with its Clopper–Pearson interval;
- :meth:`~CloseTimeTable.best_fixed_time`: the grid time with the most successes (the
  *DoE-optimal fixed time* when the flights are DoE runs), with its P and a bootstrap interval
  of where the optimum lies.  Chosen on these flights, its P is optimistic for them: judge it on
  flights of another seed;
- :meth:`~CloseTimeTable.hindsight_bound`: the share of flights that *some* grid time captures.
  No closing rule that closes on the grid can capture more of these flights;
- :meth:`~CloseTimeTable.success_windows`: each flight's successful close times (first, last,
  width) and :meth:`~CloseTimeTable.window_centre_r2`, how much of the window's centre a linear
  function of the scenario explains;
- :meth:`~CloseTimeTable.successes_at`: the outcome of any rule that closes on the grid (per
  flight, its close time), to pair with the fixed times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reliability.estimate import binomial_intervals

__all__ = ["BestFixedTime", "CloseTimeTable", "CurvePoint", "SuccessWindow"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class CurvePoint:
    """P[success] of one fixed close time over a table's flights."""

    close_time_s: float
    successes: int
    n: int
    p: float
    ci: tuple[float, float]  # Clopper–Pearson


@dataclass(frozen=True)
class BestFixedTime(CurvePoint):
    """The fixed close time with the most successes over a table's flights: its point of the
    success curve, with how well the flights pin it down.

    :ivar close_time_s: the grid time (ties: the lower mean CQI, then the earlier time).
    :ivar successes, n, p, ci: its successes over the flights and Clopper–Pearson interval;
        optimistic for these flights, which chose it.
    :ivar time_interval_s: percentile interval of the optimum's time over bootstrap resamples
        of the flights (how well the flights pin the optimum down).
    :ivar n_bootstrap: the resamples.
    """

    time_interval_s: tuple[float, float]
    n_bootstrap: int


@dataclass(frozen=True)
class SuccessWindow:
    """One flight's successful grid close times (NaN and 0 when none succeeds).

    :ivar width_s: number of successful grid times × the grid spacing (s).
    :ivar contiguous: whether the successful times form one unbroken run of the grid.
    """

    first_s: float
    last_s: float
    width_s: float
    contiguous: bool

    @property
    def centre_s(self) -> float:
        return 0.5 * (self.first_s + self.last_s)


def _as_matrix(name: str, value: ArrayLike, shape: tuple[int, int], dtype: type) -> NDArray[Any]:
    arr: NDArray[Any] = np.asarray(value, dtype=dtype)
    if arr.shape != shape:
        raise ValueError(
            f"{name} has shape {arr.shape}; it must be (flights, close times) = {shape}"
        )
    return arr


@dataclass(frozen=True)
class CloseTimeTable:
    """Outcomes of closing each of N flights at each of T grid close times.

    :param close_times_s: (T,) strictly increasing, evenly spaced close times (s).
    :param success: (N, T) booleans: flight i captured when closed at ``close_times_s[j]``.
    :param cqi: (N, T) CQI of each outcome (NaN where the run diverged).
    :param sample_indices: (N,) the flights' sample indices in their study.
    :param scenarios: (N, d) the flights' scenario features (for example
        ``Scenario.as_vector()``), or None.
    """

    close_times_s: FloatArray
    success: BoolArray
    cqi: FloatArray
    sample_indices: NDArray[np.int64]
    scenarios: FloatArray | None = None

    def __post_init__(self) -> None:
        times = np.asarray(self.close_times_s, dtype=float)
        if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)):
            raise ValueError("close_times_s must be a non-empty 1-D array of finite seconds")
        if times.size > 1:
            steps = np.diff(times)
            if np.any(steps <= 0) or not np.allclose(steps, steps[0], rtol=1e-9, atol=1e-9):
                raise ValueError("close_times_s must be strictly increasing and evenly spaced")
        success = np.asarray(self.success)
        if success.ndim != 2 or success.shape[1] != times.size or success.shape[0] == 0:
            raise ValueError(
                f"success has shape {success.shape}; it must be (flights >= 1, {times.size})"
            )
        shape = (success.shape[0], times.size)
        object.__setattr__(self, "close_times_s", times)
        object.__setattr__(self, "success", _as_matrix("success", success, shape, bool))
        object.__setattr__(self, "cqi", _as_matrix("cqi", self.cqi, shape, float))
        idx = np.asarray(self.sample_indices, dtype=np.int64)
        if idx.shape != (shape[0],) or len(set(idx.tolist())) != idx.size:
            raise ValueError(f"sample_indices must be {shape[0]} distinct indices, one a flight")
        object.__setattr__(self, "sample_indices", idx)
        if self.scenarios is not None:
            sc = np.asarray(self.scenarios, dtype=float)
            if sc.ndim != 2 or sc.shape[0] != shape[0]:
                raise ValueError(f"scenarios has shape {sc.shape}; it must be ({shape[0]}, d)")
            object.__setattr__(self, "scenarios", sc)

    @property
    def n_flights(self) -> int:
        return int(self.success.shape[0])

    @property
    def spacing_s(self) -> float:
        """Grid spacing (s); 0 for a one-time grid."""
        t = self.close_times_s
        return float(t[1] - t[0]) if t.size > 1 else 0.0

    def success_curve(self, confidence_level: float = 0.95) -> list[CurvePoint]:
        """P[success] at every grid time, with Clopper–Pearson intervals."""
        n = self.n_flights
        points = []
        for j, t in enumerate(self.close_times_s):
            k = int(self.success[:, j].sum())
            ci, _ = binomial_intervals(k, n, confidence_level)
            points.append(CurvePoint(float(t), k, n, k / n, ci))
        return points

    def _best_column(self, rows: NDArray[np.int64]) -> int:
        counts = self.success[rows].sum(axis=0)
        best = np.flatnonzero(counts == counts.max())
        if best.size == 1:
            return int(best[0])
        with np.errstate(all="ignore"):
            mean_cqi = np.nanmean(self.cqi[np.ix_(rows, best)], axis=0)
        mean_cqi = np.where(np.isnan(mean_cqi), np.inf, mean_cqi)
        return int(best[int(np.argmin(mean_cqi))])  # argmin takes the earliest of equals

    def best_fixed_time(
        self, confidence_level: float = 0.95, n_bootstrap: int = 2000, seed: int = 0
    ) -> BestFixedTime:
        """The grid time with the most successes, with where the optimum lies (bootstrap over
        flights, seeded by ``seed``)."""
        all_rows = np.arange(self.n_flights)
        j = self._best_column(all_rows)
        k = int(self.success[:, j].sum())
        ci, _ = binomial_intervals(k, self.n_flights, confidence_level)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        chosen = np.array(
            [
                self.close_times_s[
                    self._best_column(rng.integers(0, self.n_flights, self.n_flights))
                ]
                for _ in range(n_bootstrap)
            ]
        )
        alpha = (1.0 - confidence_level) / 2.0
        if n_bootstrap:
            lo, hi = np.quantile(chosen, [alpha, 1.0 - alpha], method="inverted_cdf")
        else:
            lo = hi = math.nan
        return BestFixedTime(
            float(self.close_times_s[j]),
            k,
            self.n_flights,
            k / self.n_flights,
            ci,
            (float(lo), float(hi)),
            n_bootstrap,
        )

    def hindsight_bound(self, confidence_level: float = 0.95) -> CurvePoint:
        """The share of flights that some grid time captures (``close_time_s`` is NaN): the
        most any rule closing on this grid can capture of these flights, with its
        Clopper–Pearson interval as an estimate of the DoE's bound."""
        k = int(self.success.any(axis=1).sum())
        ci, _ = binomial_intervals(k, self.n_flights, confidence_level)
        return CurvePoint(math.nan, k, self.n_flights, k / self.n_flights, ci)

    def success_windows(self) -> list[SuccessWindow]:
        """Each flight's successful close times."""
        out = []
        for row in self.success:
            hits = np.flatnonzero(row)
            if hits.size == 0:
                out.append(SuccessWindow(math.nan, math.nan, 0.0, False))
                continue
            first, last = self.close_times_s[hits[0]], self.close_times_s[hits[-1]]
            contiguous = bool(hits[-1] - hits[0] + 1 == hits.size)
            width = hits.size * self.spacing_s
            out.append(SuccessWindow(float(first), float(last), float(width), contiguous))
        return out

    def mean_window_width_s(self) -> float:
        """Mean success-window width over all flights (s; a flight with none counts 0)."""
        return float(np.mean([w.width_s for w in self.success_windows()]))

    def window_centre_r2(self, columns: Sequence[int] | None = None) -> float:
        """R² of the least-squares affine fit of the window centre on the scenario features
        ``columns`` (default all non-constant ones), over flights with a window.

        :raises ValueError: without scenarios, or with fewer flights with a window than
            parameters + 1.
        """
        if self.scenarios is None:
            raise ValueError("this table has no scenarios to explain the window with")
        centres = np.array([w.centre_s for w in self.success_windows()])
        keep = np.isfinite(centres)
        x = self.scenarios[keep]
        if columns is None:
            columns = [c for c in range(x.shape[1]) if np.ptp(x[:, c]) > 0] if x.size else []
        x = x[:, list(columns)]
        y = centres[keep]
        if y.size < x.shape[1] + 2:
            raise ValueError(
                f"{y.size} flights with a success window are too few to fit {x.shape[1]} "
                "features and an intercept"
            )
        design = np.column_stack([np.ones(y.size), x])
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        resid = y - design @ coef
        total = float(np.sum((y - y.mean()) ** 2))
        return 1.0 - float(np.sum(resid**2)) / total if total > 0 else math.nan

    def successes_at(self, close_times_s: ArrayLike) -> BoolArray:
        """(N,) the outcome of closing flight i at ``close_times_s[i]``, a grid time.

        :raises ValueError: for a time not on the grid (to within 1e-9 s).
        """
        times = np.asarray(close_times_s, dtype=float)
        if times.shape != (self.n_flights,):
            raise ValueError(f"close_times_s must hold one time per flight ({self.n_flights})")
        j = np.searchsorted(self.close_times_s, times - 1e-9)
        j = np.clip(j, 0, self.close_times_s.size - 1)
        off = np.abs(self.close_times_s[j] - times) > 1e-9
        if np.any(off):
            bad = times[off][0]
            raise ValueError(f"close time {bad!r} s is not on the table's grid")
        return self.success[np.arange(self.n_flights), j]

    def summary(
        self,
        confidence_level: float = 0.95,
        n_bootstrap: int = 2000,
        seed: int = 0,
        feature_names: Sequence[str] | None = None,
    ) -> dict[str, Any]:
        """Everything the table answers, as JSON-ready data: the curve, the best fixed time,
        the hindsight bound, the windows and (with scenarios) the window centre's R²."""
        best = self.best_fixed_time(confidence_level, n_bootstrap, seed)
        bound = self.hindsight_bound(confidence_level)
        windows = self.success_windows()
        out: dict[str, Any] = {
            "n_flights": self.n_flights,
            "close_times_s": self.close_times_s.tolist(),
            "confidence_level": confidence_level,
            "success_curve": [
                {"close_time_s": p.close_time_s, "successes": p.successes, "p": p.p, "ci": p.ci}
                for p in self.success_curve(confidence_level)
            ],
            "best_fixed_time": {
                "close_time_s": best.close_time_s,
                "successes": best.successes,
                "p": best.p,
                "ci": best.ci,
                "time_interval_s": best.time_interval_s,
                "n_bootstrap": best.n_bootstrap,
                "note": "chosen on these flights: its P is optimistic for them",
            },
            "hindsight_bound": {"successes": bound.successes, "p": bound.p, "ci": bound.ci},
            "mean_window_width_s": self.mean_window_width_s(),
            "flights_without_window": int(sum(w.width_s == 0 for w in windows)),
            "flights_with_broken_window": int(
                sum(w.width_s > 0 and not w.contiguous for w in windows)
            ),
        }
        if self.scenarios is not None:
            try:
                out["window_centre_r2"] = self.window_centre_r2()
            except ValueError as err:
                out["window_centre_r2"] = None
                out["window_centre_r2_note"] = str(err)
            if feature_names is not None:
                out["scenario_features"] = list(feature_names)
        return out
