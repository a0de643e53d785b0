"""Several training seeds of one configuration, selected per seed, and their spread.

One PPO run is one draw of a noisy training process: its confirmed P[success] says little about
what the configuration learns.  :func:`train_seeds` trains ``k`` independent seeds of one
config, each in its own run directory::

    run_dir/
      seed_<s>/     a complete training run (policy.train) with train.seed = s

for ``s = train.seed, train.seed + 1, …`` (so the seeds' environments and initial weights
differ), one after another or in ``workers`` processes (joblib/loky, one seed each).  With
``resume=True`` a seed whose directory holds a resume point continues and the others start,
so an interrupted ``--seeds`` run continues.
:func:`select_seeds` selects each seed's best checkpoint as :func:`policy.select_checkpoint`
does (the same selection and fresh confirmation sets for every seed), and
:func:`summarise_seeds` reports each seed's confirmed P[success] and mean CQI with their
mean, standard deviation and range over the seeds.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from policy.config import PolicyConfig, PolicyConfigError

__all__ = [
    "SeedOutcome",
    "SeedSummary",
    "seed_dirs",
    "select_seeds",
    "summarise_seeds",
    "train_seeds",
]


def _seed_dir(root: Path, seed: int) -> Path:
    return root / f"seed_{seed}"


def seed_dirs(run_dir: str | Path) -> dict[int, Path]:
    """The ``seed_<s>`` run directories of a multi-seed run, by seed (ascending)."""
    root = Path(run_dir)
    out = {}
    for p in root.glob("seed_*"):
        tail = p.name.removeprefix("seed_")
        if p.is_dir() and tail.isdigit():
            out[int(tail)] = p
    return dict(sorted(out.items()))


def _train_one(
    cfg: PolicyConfig | None,
    path: Path,
    resume: bool,
    total_steps: int | None,
    progress_bar: bool,
    torch_threads: int,
) -> Any:
    from policy.train import train

    return train(
        cfg,
        path,
        total_steps=total_steps if resume else None,
        resume=resume,
        progress_bar=progress_bar,
        torch_threads=torch_threads,
    )


def train_seeds(
    config: PolicyConfig | str | Path | None,
    run_dir: str | Path,
    n_seeds: int,
    *,
    total_steps: int | None = None,
    n_envs: int | None = None,
    workers: int = 1,
    resume: bool = False,
    progress_bar: bool = False,
    torch_threads: int = 1,
) -> tuple[Any, ...]:
    """Train ``n_seeds`` independent seeds of one config (see the module docstring).

    :param config: a :class:`PolicyConfig`, a TOML path or None (the defaults); its
        ``train.seed`` is the first seed.
    :param run_dir: parent directory; seed ``s`` trains in ``run_dir/seed_<s>``.
    :param n_seeds: k >= 1.
    :param total_steps: overrides ``train.total_steps`` of every seed.
    :param n_envs: overrides ``train.n_envs``.
    :param workers: seeds trained at once, each in its own process (1: one after another).
    :param resume: continue the seeds that have a resume point (with their stored configs)
        and start the others; with ``config=None`` the new seeds take the stored config of
        the lowest existing seed, so ``k`` can grow after the first seeds are done.
    :param progress_bar: a progress bar per seed (sequential only).
    :param torch_threads: torch threads per seed.
    :return: one :class:`policy.train.TrainResult` per seed, in seed order.
    :raises PolicyConfigError: for ``n_seeds`` or ``workers`` < 1 or a bad config.
    """
    from policy.serialization import LEGACY_SUFFIX, RESUME_JSON
    from policy.train import _resolve_config

    for name, v in (("n_seeds", n_seeds), ("workers", workers)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise PolicyConfigError(f"{name} = {v!r} must be an int >= 1")
    root = Path(run_dir)
    if config is None and resume:
        # Growing a multi-seed run (``--resume RUN_DIR --seeds K``): a new seed takes the stored
        # config of the first seed, not the package default.
        config = _stored_first_config(root)
        if config is None:
            raise PolicyConfigError(
                f"{root} holds no seed_<s> training run to resume; start one with "
                "--out RUN_DIR --seeds K (or give --config)"
            )
    base = _resolve_config(config, total_steps, n_envs)
    root.mkdir(parents=True, exist_ok=True)
    jobs: list[tuple[PolicyConfig | None, Path, bool]] = []
    for k in range(n_seeds):
        s = base.train.seed + k
        cfg = PolicyConfig.from_dict({"train": {"seed": s}}, base=base)
        path = _seed_dir(root, s)
        # an old pickled resume point counts, so that resuming it is refused in one line
        points = (path / RESUME_JSON, path / f"resume{LEGACY_SUFFIX}")
        again = resume and (path / "state.json").exists() and any(p.exists() for p in points)
        jobs.append((None if again else cfg, path, again))
    if workers == 1 or n_seeds == 1:
        return tuple(
            _train_one(c, p, r, total_steps, progress_bar, torch_threads) for c, p, r in jobs
        )
    from joblib import Parallel, delayed

    out = Parallel(n_jobs=min(workers, n_seeds), backend="loky")(
        delayed(_train_one)(c, p, r, total_steps, False, torch_threads) for c, p, r in jobs
    )
    return tuple(out)


def _stored_first_config(root: Path) -> PolicyConfig | None:
    """The ``config.toml`` of the lowest ``seed_<s>`` run in ``root`` (None if there is none)."""
    for path in seed_dirs(root).values():
        if (path / "config.toml").is_file():
            return PolicyConfig.from_toml(path / "config.toml")
    return None


def select_seeds(run_dir: str | Path, **select_kwargs: Any) -> dict[int, Any]:
    """:func:`policy.select.select_checkpoint` on every ``seed_<s>`` run of ``run_dir``, with
    the same keyword arguments (so the same selection and confirmation runs for every seed).

    :return: ``{seed: CheckpointSelection}``.
    :raises PolicyConfigError: if ``run_dir`` holds no ``seed_<s>`` runs.
    """
    from policy.select import select_checkpoint

    dirs = seed_dirs(run_dir)
    if not dirs:
        raise PolicyConfigError(f"{run_dir} holds no seed_<s> training runs (train --seeds K)")
    return {s: select_checkpoint(p, **select_kwargs) for s, p in dirs.items()}


@dataclass(frozen=True)
class SeedOutcome:
    """One seed's confirmed result.

    :ivar seed: the training seed.
    :ivar n: confirmation runs.
    :ivar p_success: confirmed P[success].
    :ivar p_success_ci: its Clopper–Pearson interval.
    :ivar mean_cqi: confirmed mean CQI (NaN: no valid CQI).
    """

    seed: int
    n: int
    p_success: float
    p_success_ci: tuple[float, float]
    mean_cqi: float


@dataclass(frozen=True)
class SeedSummary:
    """The seeds' confirmed results and their spread (:func:`summarise_seeds`).

    :ivar seeds: one :class:`SeedOutcome` per seed, in seed order.
    :ivar p_success_mean: mean over the seeds of the confirmed P[success].
    :ivar p_success_sd: its standard deviation over the seeds (NaN for one seed).
    :ivar p_success_range: (min, max) over the seeds.
    :ivar mean_cqi_mean: mean over the seeds of the confirmed mean CQI.
    :ivar mean_cqi_sd: its standard deviation over the seeds.
    :ivar mean_cqi_range: (min, max).
    """

    seeds: tuple[SeedOutcome, ...]
    p_success_mean: float
    p_success_sd: float
    p_success_range: tuple[float, float]
    mean_cqi_mean: float
    mean_cqi_sd: float
    mean_cqi_range: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        """Plain, JSON-ready dict (NaN -> None)."""

        def f(x: float) -> float | None:
            return x if math.isfinite(x) else None

        return {
            "seeds": [
                {
                    "seed": o.seed,
                    "n": o.n,
                    "p_success": o.p_success,
                    "p_success_ci": list(o.p_success_ci),
                    "mean_cqi": f(o.mean_cqi),
                }
                for o in self.seeds
            ],
            "p_success_mean": self.p_success_mean,
            "p_success_sd": f(self.p_success_sd),
            "p_success_range": list(self.p_success_range),
            "mean_cqi_mean": f(self.mean_cqi_mean),
            "mean_cqi_sd": f(self.mean_cqi_sd),
            "mean_cqi_range": [f(x) for x in self.mean_cqi_range],
        }

    def __str__(self) -> str:
        lines = [f"{len(self.seeds)} training seeds (confirmed on fresh runs):"]
        for o in self.seeds:
            lo, hi = o.p_success_ci
            lines.append(
                f"  seed {o.seed}: P[success] = {o.p_success:.3f} [{lo:.3f}, {hi:.3f}] "
                f"(n = {o.n}), mean CQI = {o.mean_cqi:.3f}"
            )
        lines.append(
            f"  over seeds: P[success] {self.p_success_mean:.3f} ± {self.p_success_sd:.3f} "
            f"(range {self.p_success_range[0]:.3f}-{self.p_success_range[1]:.3f}); mean CQI "
            f"{self.mean_cqi_mean:.3f} ± {self.mean_cqi_sd:.3f}"
        )
        return "\n".join(lines)


def _spread(values: Sequence[float]) -> tuple[float, float, tuple[float, float]]:
    v = [x for x in values if math.isfinite(x)]
    if not v:
        return math.nan, math.nan, (math.nan, math.nan)
    sd = statistics.stdev(v) if len(v) > 1 else math.nan
    return statistics.fmean(v), sd, (min(v), max(v))


def summarise_seeds(results: Mapping[int, Any]) -> SeedSummary:
    """Each seed's confirmed P[success] and mean CQI, and their spread over the seeds.

    :param results: ``{seed: CheckpointSelection}`` (its ``confirmation`` is used, as from
        :func:`select_seeds`) or ``{seed: SuccessEstimate}``.
    :raises ValueError: for no seeds.
    """
    if not results:
        raise ValueError("summarise_seeds needs at least one seed's result")
    outs = []
    for seed, r in sorted(results.items()):
        est = getattr(r, "confirmation", r)
        mean = est.cqi.get("mean")
        cqi = float(mean.value) if mean is not None else math.nan
        outs.append(
            SeedOutcome(
                int(seed),
                int(est.n),
                float(est.p_hat),
                (float(est.ci_exact[0]), float(est.ci_exact[1])),
                cqi,
            )
        )
    p_mean, p_sd, p_range = _spread([o.p_success for o in outs])
    c_mean, c_sd, c_range = _spread([o.mean_cqi for o in outs])
    return SeedSummary(tuple(outs), p_mean, p_sd, p_range, c_mean, c_sd, c_range)
