"""Table cells of the report: p-hat with its interval and k/n, mean CQI, close times."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, SupportsFloat, TypeAlias

if TYPE_CHECKING:
    from reliability import SuccessEstimate
    from studies.compare.records import CellEstimate
    from studies.compare.result import CloseTimeStats

__all__ = [
    "SECTION_TITLES",
    "Proportion",
    "ci_text",
    "close_cell",
    "cqi_cell",
    "interval_cell",
    "number",
    "p_cell",
    "proportion_cell",
    "signed",
]

#: Titles of the two evaluation sections.
SECTION_TITLES = {
    "scenario": "(a) on the baseline's own scenario",
    "doe": "(b) over the seed Table 4 DoE",
}


#: Successes of a rule's runs (``n``, ``k``, ``p_hat``, ``ci_exact``): a
#: :class:`reliability.SuccessEstimate`, or a DoE region's
#: :class:`~studies.compare.records.CellEstimate`.
Proportion: TypeAlias = "SuccessEstimate | CellEstimate"


#: A number of a table cell (None, NaN: "n/a").
Number = float | int | None


def _finite(x: object) -> float | None:
    """``x`` as a float (None: None or not finite); a ``TypeError`` for a non-number."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return None
    if not isinstance(x, SupportsFloat | str):
        raise TypeError(f"{x!r} is not a number")
    return float(x)


def number(x: object, digits: int = 3) -> str:
    """``x`` with ``digits`` decimals (``n/a``: None or not finite)."""
    v = _finite(x)
    return "n/a" if v is None else f"{v:.{digits}f}"


def signed(x: object, digits: int = 3) -> str:
    """``x`` with its sign and ``digits`` decimals (``n/a``: None or not finite)."""
    v = _finite(x)
    return "n/a" if v is None else f"{v:+.{digits}f}"


def ci_text(ci: Sequence[Number] | None, digits: int = 3, signed: bool = False) -> str:
    if ci is None:
        return "[n/a]"
    lo, hi = ci[0], ci[1]
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return "[n/a]"
    fmt = f"{{:+.{digits}f}}" if signed else f"{{:.{digits}f}}"
    return f"[{fmt.format(float(lo))}, {fmt.format(float(hi))}]"


def interval_cell(x: object, ci: Sequence[Number] | None, *, sign: bool = False) -> str:
    """``x`` with its interval, ``1.783 [1.751, 1.815]`` (``sign``: a difference,
    ``+0.035 [-0.014, +0.084]``)."""
    return f"{signed(x) if sign else number(x)} {ci_text(ci, signed=sign)}"


def proportion_cell(p_hat: object, ci: Sequence[Number] | None, k: int, n: int) -> str:
    """``0.900 [0.555, 0.997] (9/10)``: p-hat, its interval, k/n."""
    return f"{interval_cell(p_hat, ci)} ({k}/{n})"


def p_cell(est: Proportion) -> str:
    """``0.900 [0.555, 0.997] (9/10)``: p-hat, 95% Clopper–Pearson interval, k/n."""
    return proportion_cell(est.p_hat, est.ci_exact, est.k, est.n)


def cqi_cell(est: SuccessEstimate) -> str:
    """Mean CQI with its 95% bootstrap interval."""
    m = est.cqi["mean"]
    return interval_cell(m.value, [m.low, m.high])


def close_cell(stats: CloseTimeStats) -> str:
    """Mean close time with its range and the runs that never closed."""
    t = stats.mean_close_time_s
    if t is None:
        return "never closed"
    lo, hi = stats.min_close_time_s, stats.max_close_time_s
    spread = "" if lo == hi else f" ({number(lo, 1)}–{number(hi, 1)})"
    never = stats.n_never_closed
    return f"{number(t, 2)} s{spread}" + (f"; {never} never closed" if never else "")
