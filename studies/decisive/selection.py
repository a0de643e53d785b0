"""PPO_seed's and PPO_rel's checkpoint and action mode, chosen on the selection flights, and
whether a further training block is due (protocol §4, Additions 2–3).

The selection table (``docs/results/selection/``, seed 33000) is flown with the PPO rules of
its ``rules.toml`` at their own close instants, so every choice here is read from its stores
(nothing simulated):

- a rule is a *candidate* of its objective when its checkpoint has at least
  :data:`MIN_STEPS` steps (the protocol's 120k for the seed objective; the same simulated
  experience, 15,360 steps of 0.5 s, for the reliability objective); earlier checkpoints are
  the learning curves' points only;
- :func:`choose` takes the candidate with the highest P[success], then the lower mean CQI,
  then the later checkpoint (protocol §4);
- :func:`block_decision` says whether another training block is due: the first block after
  the full reference's run (:data:`FIRST_END`) always is; a later one only while the block
  just trained raised the objective's best P[success] by at least :data:`MIN_GAIN`, up to
  :data:`MAX_STEPS`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from capture.validation import InputError
from reliability.controls import median_close_time
from studies.decisive.primary import SELECTION_SEED

__all__ = [
    "BLOCK_STEPS",
    "FIRST_END",
    "MAX_STEPS",
    "MIN_GAIN",
    "MIN_STEPS",
    "SELECTION_SEED",
    "BlockDecision",
    "PolicyPoint",
    "block_decision",
    "choose",
    "read_policy_points",
]

#: The least training of a candidate (steps), by objective (protocol §4; Additions 3).
MIN_STEPS: dict[str, int] = {"seed": 120_000, "reliability": 15_360}
#: Where the full reference's runs ended (steps): further blocks start there.
FIRST_END: dict[str, int] = {"seed": 160_000, "reliability": 20_480}
#: Steps of one further training block (protocol §4: 40k; Additions 3: its experience).
BLOCK_STEPS: dict[str, int] = {"seed": 40_000, "reliability": 5_120}
#: The most training (protocol §4: 480k; the same experience for the reliability objective).
MAX_STEPS: dict[str, int] = {"seed": 480_000, "reliability": 61_440}
#: A block is followed by another only while it raised the best P[success] by at least this.
MIN_GAIN = 0.02


@dataclass(frozen=True)
class PolicyPoint:
    """One PPO rule of the selection table, with its outcome on the selection flights.

    :ivar key: its ``[[rules]]`` key; ``rule_id`` the id its outcomes are stored under.
    :ivar objective: ``"seed"`` or ``"reliability"`` (the policy's training objective).
    :ivar run: the training run's folder (the checkpoint's ``checkpoints/`` parent).
    :ivar global_step: its checkpoint's training steps; ``actions`` its action mode.
    :ivar successes: selection flights it captures, of ``n``; ``p`` their share, ``ci`` its
        Clopper–Pearson interval; ``mean_cqi`` over the runs with a CQI.
    :ivar median_close_time_s: its median close instant (NaN: it never closed).
    :ivar decision_interval_s: the policy's decision interval (s).
    """

    key: str
    rule_id: str
    objective: str
    run: str
    global_step: int
    actions: str
    successes: int
    n: int
    p: float
    ci: tuple[float, float]
    mean_cqi: float
    median_close_time_s: float
    decision_interval_s: float = 0.1

    @property
    def candidate(self) -> bool:
        """Whether it is trained enough to be chosen (:data:`MIN_STEPS`)."""
        return self.global_step >= MIN_STEPS[self.objective]

    def to_json(self) -> dict[str, object]:
        """Its fields, ``run`` relative to the working folder when under it (a committed
        choice names no machine's paths), and whether it is a candidate."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        run = Path(self.run)
        if run.is_absolute() and run.is_relative_to(Path.cwd()):
            out["run"] = run.relative_to(Path.cwd()).as_posix()
        return {**out, "candidate": self.candidate}


def read_policy_points(
    rules_file: str | Path,
    stores: Sequence[str | Path],
    *,
    seed: int = SELECTION_SEED,
    n: int = 200,
) -> list[PolicyPoint]:
    """Every policy rule of ``rules_file`` with its outcome on runs ``0 .. n-1`` of ``seed``,
    read from the selection table's block stores.

    :raises InputError: on a bad rules file, or a rule lacking any of the n flights.
    """
    from policy.rule import PolicyClosingRule
    from studies.compare.settings import load_rules_file, settings_rule
    from studies.decisive.analysis import read_flights

    rules = {}
    for entry in load_rules_file(rules_file).rules:
        rule = settings_rule(entry)
        if isinstance(rule.closing, PolicyClosingRule):
            rules[str(entry["key"])] = rule
    if not rules:
        raise InputError(f"{rules_file}: no policy rule to choose among")
    data = read_flights(
        stores, {k: r.rule_id for k, r in rules.items()}, seed=seed, n=n, n_bootstrap=0
    )
    points = []
    for key, rule in rules.items():
        policy = rule.closing
        assert isinstance(policy, PolicyClosingRule)
        est = data.estimates[key]
        closed = [float(r["close_time_s"]) for r in est.records if r["close_time_s"] is not None]
        points.append(
            PolicyPoint(
                key,
                rule.rule_id,
                str(policy.meta["env"]["objective"]),
                policy.model_path.parent.parent.as_posix(),
                int(policy.meta.get("global_step", 0)),
                policy.actions,
                est.k,
                est.n,
                est.p_hat,
                est.ci_exact,
                est.cqi["mean"].value,  # over the runs with a CQI (NaN: none)
                median_close_time(closed) if closed else math.nan,
                float(policy.meta["env"].get("decision_interval_s", 0.1)),
            )
        )
    return points


def _rank(p: PolicyPoint) -> tuple[float, float, int]:
    cqi = p.mean_cqi if math.isfinite(p.mean_cqi) else math.inf
    return (p.p, -cqi, p.global_step)


def choose(points: Sequence[PolicyPoint], objective: str) -> PolicyPoint:
    """The objective's candidate with the highest P[success], then the lower mean CQI, then the
    later checkpoint (protocol §4).

    :raises InputError: when the objective has no candidate.
    """
    cands = [p for p in points if p.objective == objective and p.candidate]
    if not cands:
        raise InputError(
            f"no {objective}-objective checkpoint with at least {MIN_STEPS[objective]} steps "
            "among the selection table's rules"
        )
    return max(cands, key=_rank)


@dataclass(frozen=True)
class BlockDecision:
    """Whether the objective's training goes on (protocol §4).

    :ivar objective: ``"seed"`` or ``"reliability"``.
    :ivar trained_to: the latest candidate checkpoint's steps.
    :ivar best_before: best P[success] of the candidates up to the last block's start (NaN:
        no block trained after the full reference's run yet).
    :ivar best_now: best P[success] of all its candidates.
    :ivar train_next: whether to train the next block (to ``trained_to + BLOCK_STEPS``).
    :ivar reason: why, in words.
    """

    objective: str
    trained_to: int
    best_before: float
    best_now: float
    train_next: bool
    reason: str

    def to_json(self) -> dict[str, object]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def block_decision(points: Sequence[PolicyPoint], objective: str) -> BlockDecision:
    """Whether another block of :data:`BLOCK_STEPS` is due for ``objective``."""
    cands = [p for p in points if p.objective == objective and p.candidate]
    best_now = choose(points, objective).p
    trained_to = max(p.global_step for p in cands)
    block = BLOCK_STEPS[objective]
    if trained_to + block > MAX_STEPS[objective]:
        return BlockDecision(
            objective, trained_to, math.nan, best_now, False, "the most training is reached"
        )
    if trained_to < FIRST_END[objective] + block:
        return BlockDecision(
            objective,
            trained_to,
            math.nan,
            best_now,
            True,
            "the first block after the full reference's run is always trained",
        )
    start = trained_to - block  # the last block trained covers (start, trained_to]
    best_before = max(p.p for p in cands if p.global_step <= start)
    gain = best_now - best_before
    go = gain >= MIN_GAIN - 1e-12
    return BlockDecision(
        objective,
        trained_to,
        best_before,
        best_now,
        go,
        f"the block to {trained_to} steps raised the best P by {gain:+.3f} "
        f"({'at least' if go else 'less than'} {MIN_GAIN})",
    )
