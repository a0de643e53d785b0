"""Report rendering of ``tethernet report`` (:mod:`studies.compare`).

:func:`write_report` renders a :class:`studies.compare.CompareResult` (the typed result; its
``summary.json`` is its serialisation, and :meth:`~studies.compare.CompareResult.read` parses
one back) into

- ``figures/*.png``: headline P[success], training curve (seed Fig. 4), CQI distributions with
  the threshold, success maps over the DoE (scikit-learn classifier, raw runs overlaid),
  closing-time distributions, sensitivity indices, a frame strip of one capture;
- ``report.md``: the report with the figures as files next to it;
- ``report.html``: the same, self-contained (figures embedded as base64 PNG), with a small
  script that counts loaded and broken images into ``#image-check`` (``data-loaded``,
  ``data-broken``) so a headless browser can check the page.

Every number in the tables is read from the typed result (the SuccessEstimate / Comparison
objects of :mod:`reliability` and the study's records); nothing is recomputed here.

Pieces: :mod:`studies.report.sections` (one builder per report section),
:mod:`studies.report.figures`, :mod:`studies.report.format` (table cells),
:mod:`studies.report.page` (blocks -> HTML / Markdown).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from studies.outputs import write_text
from studies.report.figures import Filmstrip, fallback_filmstrip, success_map_model
from studies.report.page import Block, html_page, markdown_page
from studies.report.sections import build

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from studies.compare.result import CompareResult

__all__ = ["Block", "Filmstrip", "fallback_filmstrip", "success_map_model", "write_report"]


def write_report(
    result: CompareResult,
    *,
    training: list[dict[str, float]] | None,
    config: CaptureConfig | None = None,
) -> dict[str, Path]:
    """Write ``figures/``, ``report.md`` and ``report.html`` for a CompareResult.

    :param result: :class:`studies.compare.CompareResult` (its ``summary.json`` already
        written).
    :param training: rows of the policy's ``progress.csv`` (None: no training log).
    :param config: the capture config of the runs, for the CQI threshold (None: the threshold
        the estimates were made with).
    :return: name -> path of each file written.
    """
    out = Path(result.out_dir)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    blocks = build(result, training, config, fig_dir)
    md = out / "report.md"
    write_text(md, markdown_page(blocks, bool(result.reduced)))
    page = out / "report.html"
    write_text(page, html_page(blocks, fig_dir, bool(result.reduced)))
    return {"report.md": md, "report.html": page, "figures": fig_dir}
