"""studies: the tethernet command line and the studies that compose the other packages.

- :mod:`studies.compare`: ``tethernet report``; :func:`studies.compare.run` runs the policy
  comparison study end to end and writes the report.
- :mod:`studies.baseline`: ``tethernet baseline``; :func:`studies.baseline.run_baseline`.
- :mod:`studies.report`: the report's rendering (one builder per section).
- :mod:`studies.cli`: the ``tethernet`` console script (:func:`studies.cli.main`), one module
  per command.
- :mod:`studies.runner`, :mod:`studies.outputs`, :mod:`studies.seed_reference`: the shared
  ``[runner]`` settings, strict JSON and output folders, the seed's reference numbers.
- :mod:`studies.fidelity`, :mod:`studies.calibration`: the model's fidelity and calibration
  studies (``python -m studies.fidelity``, ``python -m studies.calibration``).

The submodules are imported on first attribute access (``import studies;
studies.compare.run(...)``), so ``import studies`` itself imports nothing heavy.
"""

from __future__ import annotations

import importlib
from types import ModuleType

_SUBMODULES = (
    "baseline",
    "calibration",
    "cli",
    "compare",
    "baseline_plots",
    "fidelity",
    "defaults",
    "outputs",
    "report",
    "runner",
    "seed_reference",
)


def __getattr__(name: str) -> ModuleType:
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_SUBMODULES])


__all__ = ["baseline", "cli", "compare"]
