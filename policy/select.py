"""Checkpoint selection as the seed did it, then a fresh confirmation (no winner's curse).

:func:`select_checkpoint` evaluates every checkpoint of a training run on one Monte Carlo set
over the DoE with the seed's noise (``n_eval`` runs, study seed ``eval_seed``, the same runs
for every checkpoint: common random numbers; each run is flown once for all the checkpoints,
:mod:`reliability.rule_flights`), picks the best by P[success] (ties: lower mean CQI, then
the later checkpoint), and confirms it on a *fresh* set of ``n_confirm`` runs (study seed
``confirm_seed``), none of which took part in the selection.  The chosen model is copied to
``run_dir/best_model.safetensors`` (with its ``best_model.json``) and everything is written
to ``run_dir/selection.json``.  Runs are stored in ``run_dir/evaluation.sqlite`` keyed by
the model's ``rule_id``, so an interrupted selection resumes without rerunning anything.

Evaluation seeds default to 1,000,000 and 2,000,000: training episodes use study seeds
``train.seed + i`` (small integers), so the evaluation scenarios and noise draws are never
ones the policy trained on.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from capture.config import CaptureConfig
from capture.outputs import resolve_inside, write_text
from capture.scenario import DoESampler, Scenario
from capture.validation import check_int
from policy.config import PolicyConfigError
from policy.rule import PolicyClosingRule
from policy.serialization import copy_model, model_files
from reliability.context import MonteCarlo
from reliability.estimate import SuccessEstimate, estimate
from reliability.rule_flights import estimate_rules
from reliability.runners import Runner

__all__ = [
    "DEFAULT_CONFIRM_SEED",
    "DEFAULT_EVAL_SEED",
    "RUN_FOLDER_WRITES",
    "CheckpointSelection",
    "check_run_folder_writes",
    "select_checkpoint",
]

DEFAULT_EVAL_SEED = 1_000_000
DEFAULT_CONFIRM_SEED = 2_000_000

#: What an evaluation writes into a run folder: the selection, the chosen model, the store
#: (with SQLite's side files) and the temporary files of atomic writes.
RUN_FOLDER_WRITES: tuple[str, ...] = tuple(
    name + tmp
    for base in ("selection.json", "best_model.safetensors", "best_model.json", "best_model.zip")
    for name in (base,)
    for tmp in ("", ".tmp")
) + tuple("evaluation.sqlite" + side for side in ("", "-wal", "-shm", "-journal"))


def check_run_folder_writes(root: Path, names: tuple[str, ...] = RUN_FOLDER_WRITES) -> None:
    """Refuse, before any run, a run folder where a file an evaluation writes (``names``) is
    a symbolic link or resolves outside the folder (a folder someone else made may plant one
    pointing at a file of yours).

    :raises PolicyConfigError: naming the link.
    """
    for name in names:
        try:
            resolve_inside(root, root / name)
        except ValueError as err:
            raise PolicyConfigError(f"{root}: {err}") from None


@dataclass(frozen=True)
class CheckpointSelection:
    """Result of :func:`select_checkpoint`.

    :ivar checkpoints: ``(model file, selection-set estimate)`` per checkpoint, step order.
    :ivar best: the chosen model file (its copy is ``run_dir/best_model.safetensors``).
    :ivar confirmation: the chosen model's estimate on the fresh confirmation set.
    """

    checkpoints: tuple[tuple[Path, SuccessEstimate], ...]
    best: Path
    confirmation: SuccessEstimate

    def to_dict(self) -> dict[str, Any]:
        """What ``selection.json`` holds: each checkpoint's summary, the best one's name and
        the confirmation with its run records (what a multi-seed report re-reads), less each
        record's final-window series.  Every run, series included, stays in the run
        directory's ``evaluation.sqlite``; with the series and the selection runs' records a
        100-run selection file was 9.6 MB, without them 0.16 MB."""
        confirmation = self.confirmation.to_dict()
        confirmation["records"] = [
            {key: value for key, value in record.items() if key != "window"}
            for record in confirmation["records"]
        ]
        return {
            "checkpoints": [
                {"file": p.name, "estimate": e.to_dict(include_records=False)}
                for p, e in self.checkpoints
            ],
            "best": self.best.name,
            "confirmation": confirmation,
        }


def _step_of(path: Path) -> int:
    """Environment steps of a checkpoint file ``step_<steps>.<suffix>``."""
    return int(path.stem.split("_")[1])


def _key(item: tuple[int, SuccessEstimate]) -> tuple[float, float, int]:
    step, est = item
    mean = est.cqi.get("mean")
    cqi = mean.value if mean is not None and math.isfinite(mean.value) else math.inf
    return (-est.p_hat, cqi, -step)


def select_checkpoint(
    run_dir: str | Path,
    *,
    n_eval: int = 50,
    n_confirm: int = 100,
    eval_seed: int = DEFAULT_EVAL_SEED,
    confirm_seed: int = DEFAULT_CONFIRM_SEED,
    runner: Runner | None = None,
    scenarios: Scenario | DoESampler | None = None,
    actions: str = "deterministic",
    progress: bool = False,
    min_step: int = 0,
) -> CheckpointSelection:
    """Pick the best checkpoint of a run by P[success] over the DoE and confirm it (also
    exported as ``policy.select_checkpoint``).

    :param run_dir: a training run directory (:func:`policy.train.train`).
    :param n_eval: runs per checkpoint in the selection set.
    :param n_confirm: runs of the confirmation set (seed: 100 validation episodes).
    :param eval_seed: study seed of the selection set.
    :param confirm_seed: study seed of the confirmation set (must differ from ``eval_seed``).
    :param runner: how runs are executed (default serial).
    :param scenarios: where to evaluate (default the seed Table 4 DoE, uniform).
    :param actions: ``"deterministic"``, ``"stochastic"`` or ``"median"`` policy actions
        (:class:`~policy.rule.PolicyClosingRule`).
    :param progress: draw progress bars.
    :param min_step: only checkpoints at or after this many environment steps are candidates
        (earlier ones, e.g. an untrained policy's, are not simulated).
    :return: a :class:`CheckpointSelection`; the chosen model is copied to
        ``run_dir/best_model.safetensors``.
    :raises PolicyConfigError: if the run has no checkpoints at or after ``min_step`` or the
        seeds coincide.
    """
    root = Path(run_dir)
    min_step = check_int("min_step", min_step, minimum=0)
    every = model_files(root / "checkpoints")
    files = [p for p in every if _step_of(p) >= min_step]
    if not files:
        have = ", ".join(str(_step_of(p)) for p in every) or "none"
        raise PolicyConfigError(
            f"{root} has no checkpoints (checkpoints/step_*.safetensors) at or after step "
            f"{min_step} to select (its checkpoints' steps: {have})"
        )
    # Every file it writes is checked (no link, inside the run folder) before any run: a run
    # folder someone else made may hold links pointing elsewhere.
    check_run_folder_writes(root)
    # Every checkpoint is checked (a legacy one refused) before any run.
    rules = {path: PolicyClosingRule(path, actions) for path in files}
    if eval_seed == confirm_seed:
        raise PolicyConfigError(
            f"confirm_seed = {confirm_seed} must differ from eval_seed (a fresh set)"
        )
    store = root / "evaluation.sqlite"
    doe = scenarios if scenarios is not None else DoESampler("uniform")
    where = "doe" if isinstance(doe, DoESampler) else "scenario:" + json.dumps(doe.to_dict())

    def mc_for(config: CaptureConfig, study: str, seed: int) -> MonteCarlo:
        return MonteCarlo(
            config=config, runner=runner, store=store, study=f"{study}:{seed}:{where}"
        )

    # Every checkpoint on the same selection runs, each run flown once for all the checkpoints
    # of one capture model (reliability.rule_flights): the outcomes, and the runs stored, are
    # each checkpoint's own estimate's.
    by_config: dict[CaptureConfig, list[Path]] = {}
    for path in files:
        by_config.setdefault(rules[path].capture_config, []).append(path)
    selected: dict[Path, SuccessEstimate] = {}
    for config, paths in by_config.items():
        estimates = estimate_rules(
            [rules[p] for p in paths],
            doe,
            n=n_eval,
            seed=eval_seed,
            mc=mc_for(config, "select", eval_seed),
            progress=progress,
        )
        selected.update(zip(paths, estimates, strict=True))
    results = [(path, selected[path]) for path in files]
    steps = [_step_of(p) for p, _ in results]
    best_i = min(range(len(results)), key=lambda i: _key((steps[i], results[i][1])))
    best = results[best_i][0]
    confirmation = estimate(
        rules[best],
        doe,
        n=n_confirm,
        seed=confirm_seed,
        mc=mc_for(rules[best].capture_config, "confirm", confirm_seed),
        progress=progress,
    )
    kept = copy_model(best, root / "best_model")
    for stale in (root / "best_model.safetensors", root / "best_model.zip"):
        if stale != kept:
            stale.unlink(missing_ok=True)
    selection = CheckpointSelection(tuple(results), best, confirmation)
    out = selection.to_dict()
    out.update(
        n_eval=n_eval,
        n_confirm=n_confirm,
        eval_seed=eval_seed,
        confirm_seed=confirm_seed,
        actions=actions,
    )
    write_text(root / "selection.json", json.dumps(out, indent=2), inside=root)
    return selection
