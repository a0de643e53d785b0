"""What the studies' figures share: matplotlib on the Agg backend (files, no display), one way
to save a figure, and what every figure reads of a study's settings."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["ReportSettings", "save_figure", "use_agg"]


class ReportSettings(Protocol):
    """What every figure reads of a study's settings (a protocol, so that a figure module does
    not import the study that imports it)."""

    @property
    def reduced(self) -> bool:
        """A cut-down run (``--quick`` or a small net): the figure's title says REDUCED."""
        ...


def use_agg() -> None:
    """Select matplotlib's Agg backend (before ``matplotlib.pyplot`` is imported): figures are
    written to files, never shown."""
    import matplotlib

    matplotlib.use("Agg")


def save_figure(fig: Figure, path: Path) -> None:
    """Lay ``fig`` out tightly, write it to ``path`` (PNG or SVG by its suffix, 120 dpi) and
    close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
