"""``docs/results/learned/``: closing rules learned from flights and their learning curves
(issue 33, item 5).

Reads a training table and a held-out table (dense close-time tables of DoE flights of two
seeds, :func:`reliability.flights.build_table`; read only, nothing is flown): under the
decisive protocol (``docs/results/decisive/protocol.md`` §3) the training seed is 32000 and
the held-out table of the learning curves is the *selection* seed 33000; the decisive
held-out seed 34000 is not for this script.  Then

1. trains every rule kind (:data:`surrogates.learned_rules.KINDS`) on the first k training
   flights for each k of ``--sizes`` and evaluates it on the held-out flights by lookups
   (:func:`surrogates.learning_curve.learning_curve`);
2. writes to ``--out``: each rule trained on the most flights (``rules/KIND.json`` +
   ``.npz``, loadable by :func:`surrogates.learned_rules.load_learned_rule`), every rule of
   the curve (``rules/KIND-kK.*``), ``learning_curve.json``, ``learning_curve.png`` and
   ``README.md`` (the table of P[success] with intervals, ΔP against the reference fixed
   time with Newcombe's interval and the exact McNemar p, the gap fraction) and
   ``best_rule.json`` (L* of the protocol §4, chosen on these flights).

Usage (once the held-out table exists; see ``docs/learned_rules.md``)::

    python -m studies.learned_rules \\
        --train docs/results/flights/runs-000-015.sqlite ... --train-seed 32000 --n-train 200 \\
        --held-out SELECTION.sqlite --held-out-seed 33000 --n-held-out 200 \\
        --out docs/results/learned
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from studies.cli.options import UserError, add_model_options, load_model
from studies.outputs import json_ready
from surrogates.flight_data import TrainingFlights
from surrogates.learned_rules import KINDS, LearnedClosingRule
from surrogates.learning_curve import FITTERS, LearningCurve, choose_best_rule, learning_curve

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.records import ClosingRule
    from capture.uncertainty import UncertaintyModel
    from policy.rule import PolicyClosingRule
    from studies.decisive.selection import PolicyPoint
    from studies.outputs import JSONObject

__all__ = [
    "PPOCurvePoint",
    "checkpoint_points",
    "evaluate_on_flights",
    "main",
    "ppo_checkpoints",
    "ppo_curve",
    "write_results",
]

DEFAULT_GRID = [float(t) for t in range(12, 37)]


def _fmt_ci(ci: Sequence[float]) -> str:
    return f"[{ci[0]:.3f}, {ci[1]:.3f}]"


def _markdown(curve: LearningCurve) -> str:
    ref = curve.reference
    lines = [
        "# Closing rules learned from flights: learning curves on held-out flights",
        "",
        f"Training table: seed {curve.training.get('seed')}, "
        f"{len(curve.training.get('sample_indices', []))} flights; held-out table: seed "
        f"{curve.held_out.get('seed')}, {len(curve.held_out.get('sample_indices', []))} flights.",
        "",
        f"Reference fixed time {curve.reference_time_s:g} s (best on the whole training table): "
        f"P = {ref['p']:.3f} {_fmt_ci(ref['ci'])} on the held-out flights. Held-out best fixed "
        f"time (optimistic) {curve.held_out_best_fixed['close_time_s']:g} s: P = "
        f"{curve.held_out_best_fixed['p']:.3f}. Hindsight bound: P = "
        f"{curve.hindsight_bound['p']:.3f} {_fmt_ci(curve.hindsight_bound['ci'])}.",
        "",
        "| rule | k | P[success] | 95% CI | ΔP vs fixed | Newcombe CI | McNemar p | gap fraction |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in curve.points:
        v = p.vs_reference
        gap = v["gap_fraction"]
        lines.append(
            f"| {p.kind} | {p.k} | {p.p:.3f} | {_fmt_ci(p.ci)} | {v['delta_p']:+.3f} | "
            f"{_fmt_ci(v['delta_p_ci_newcombe'])} | {v['mcnemar_exact_p']:.3g} | "
            f"{'n/a' if math.isnan(gap) else f'{gap:+.2f}'} |"
        )
    beaten = [
        p
        for p in curve.points
        if p.vs_reference["mcnemar_exact_p"] < 0.05 and p.vs_reference["delta_p"] > 0
    ]
    lines += [
        "",
        "Plainly: "
        + (
            "no rule beats the reference fixed time (exact McNemar p < 0.05) on these flights."
            if not beaten
            else "rules that beat the reference fixed time (exact McNemar p < 0.05, unadjusted): "
            + ", ".join(f"{p.kind} (k={p.k})" for p in beaten)
            + "."
        ),
        "",
    ]
    return "\n".join(lines)


def _first_reaching(costs: Sequence[tuple[str, float, float]]) -> str:
    """The least training (of ``(label, simulated_s, p)``, any order) whose held-out P is at
    least that of the most-trained entry: what the learner needed to reach its final P."""
    ordered = sorted(costs, key=lambda c: c[1])
    final_p = ordered[-1][2]
    label, sim_s, _ = next(c for c in ordered if c[2] >= final_p)
    return f"{label} ({sim_s:,.0f} s)"


def _cost_table(curve: LearningCurve, ppo: Sequence[PPOCurvePoint]) -> str:
    """Each learner's final P on the held-out flights beside what its training simulated, and
    the least training (on its own curve) at which its held-out P first reached that P."""
    rows = [
        "",
        "## What each learner's training cost",
        "",
        "Final P is the most-trained point's; *first reached* is the least training on the same "
        "learner's curve whose held-out P is at least that (same held-out flights).",
        "",
        "| learner | trained on | P[success] | 95% CI | simulated seconds of training "
        "| first reached that P at |",
        "|---|---|---|---|---|---|",
    ]
    for kind in sorted({p.kind for p in curve.points}):
        own = [p for p in curve.points if p.kind == kind]
        last = max(own, key=lambda p: p.k)
        first = _first_reaching([(f"{p.k} flights", p.training_simulated_s, p.p) for p in own])
        rows.append(
            f"| {kind} (learned) | {last.k} flights ({last.training_captures} captures) | "
            f"{last.p:.3f} | {_fmt_ci(last.ci)} | {last.training_simulated_s:,.0f} | {first} |"
        )
    median = [q for q in ppo if q.point.actions == "median"]
    for q in sorted(median, key=lambda q: (q.point.objective, q.seed_name, q.point.global_step)):
        so_far = [
            (f"{r.point.global_step:,} steps", r.training_simulated_s, r.point.p)
            for r in median
            if (r.point.objective, r.seed_name) == (q.point.objective, q.seed_name)
            and r.training_simulated_s <= q.training_simulated_s
        ]
        rows.append(
            f"| PPO {q.point.objective} ({q.seed_name}, median) | "
            f"{q.point.global_step:,} steps | {q.point.p:.3f} | {_fmt_ci(q.point.ci)} | "
            f"{q.training_simulated_s:,.0f} | {_first_reaching(so_far)} |"
        )
    return "\n".join(rows) + "\n"


@dataclass(frozen=True)
class PPOCurvePoint:
    """A PPO checkpoint on the learning curves' held-out flights, at its training cost.

    :ivar point: its outcome there (:class:`studies.decisive.selection.PolicyPoint`).
    :ivar training_simulated_s: simulated seconds of the episodes its run had trained on
        (:func:`policy.train.training_simulated_s`).
    """

    point: PolicyPoint
    training_simulated_s: float

    @property
    def seed_name(self) -> str:
        """The training seed's folder (``seed_0``): one run's checkpoints, also where a copy of
        the run was resumed in another folder (``docs/results/decisive/ppo_seed``)."""
        return Path(self.point.run).name

    def to_json(self) -> JSONObject:
        out: JSONObject = json_ready(self.point.to_json())
        out["training_simulated_s"] = self.training_simulated_s
        return out


def _figure(curve: LearningCurve, path: Path, ppo: Sequence[PPOCurvePoint] = ()) -> None:
    """P[success] on the held-out flights against the simulated seconds of training: each
    learned rule at its k training flights' cost, and each PPO run's checkpoints (median
    action mode) at the simulated seconds of the episodes it had trained on."""
    from studies.plots import save_figure, use_agg

    use_agg()
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10.5, 4.8))
    for kind in sorted({p.kind for p in curve.points}):
        pts = [p for p in curve.points if p.kind == kind]
        x = [p.training_simulated_s for p in pts]
        y = [p.p for p in pts]
        err = [[p.p - p.ci[0] for p in pts], [p.ci[1] - p.p for p in pts]]
        ax.errorbar(x, y, yerr=err, marker="o", capsize=3, label=f"{kind} (learned)")
    median = [q for q in ppo if q.point.actions == "median"]
    for objective, name in sorted({(q.point.objective, q.seed_name) for q in median}):
        run_pts = sorted(
            (q for q in median if (q.point.objective, q.seed_name) == (objective, name)),
            key=lambda q: q.training_simulated_s,
        )
        ax.errorbar(
            [q.training_simulated_s for q in run_pts],
            [q.point.p for q in run_pts],
            yerr=[
                [q.point.p - q.point.ci[0] for q in run_pts],
                [q.point.ci[1] - q.point.p for q in run_pts],
            ],
            marker="s",
            ls="--",
            capsize=3,
            label=f"PPO, {objective} objective ({name}, median action)",
        )
    ax.axhline(
        curve.reference["p"], color="k", ls="--", label=f"fixed {curve.reference_time_s:g} s"
    )
    ax.axhline(curve.hindsight_bound["p"], color="grey", ls=":", label="hindsight bound")
    ax.set_xscale("log")
    ax.set_xlabel("simulated seconds of training")
    ax.set_ylabel("P[success] on held-out flights")
    # outside the axes: inside, it hides the early PPO checkpoints' low points
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_figure(fig, path)


def ppo_curve(
    rules_file: str | Path,
    stores: Sequence[str | Path],
    *,
    seed: int,
    n: int,
    capture_window_s: float = 20.0,
) -> list[PPOCurvePoint]:
    """The PPO side of the learning curves, read from a table flown with the policy rules of
    ``rules_file`` (:func:`studies.decisive.selection.read_policy_points`; nothing flown):
    each checkpoint and action mode's P[success] on runs ``0 .. n-1`` of ``seed`` with its
    interval, at the simulated seconds of the episodes its run had trained on by then
    (:func:`policy.train.training_simulated_s`)."""
    from policy.train import training_simulated_s
    from studies.decisive.selection import read_policy_points

    return [
        PPOCurvePoint(
            point,
            training_simulated_s(
                point.run, point.global_step, point.decision_interval_s, capture_window_s
            ),
        )
        for point in read_policy_points(rules_file, stores, seed=seed, n=n)
    ]


def write_results(
    train: TrainingFlights,
    held_out: TrainingFlights,
    out: Path,
    *,
    sizes: Sequence[int] = (25, 50, 100, 200),
    kinds: Sequence[str] = KINDS,
    seed: int = 0,
    figure: bool = True,
    contextual_bootstrap: int = 20,
    fitters: dict[str, Callable[..., LearnedClosingRule]] | None = None,
    reference_time_s: float | None = None,
    capture_window_s: float = 20.0,
    confidence_level: float = 0.95,
    ppo: Sequence[PPOCurvePoint] = (),
) -> LearningCurve:
    """Run the learning curve and write every file of the module docstring under ``out``.

    ``sizes``, ``kinds``, ``seed``, ``reference_time_s`` (s), ``capture_window_s`` (s) and
    ``confidence_level`` are :func:`surrogates.learning_curve.learning_curve`'s.

    :param contextual_bootstrap: bootstrap resamples of the contextual rule's parameters for
        the rule trained on the most flights (its uncertainty, in its file's ``fit``).
    :param fitters: kind -> fit function (default
        :data:`surrogates.learning_curve.FITTERS`).
    :param ppo: PPO checkpoints on the same held-out flights (:func:`ppo_curve`), drawn on
        the figure at their training cost and tabled beside the learned rules' costs.
    """
    rules_dir = out / "rules"
    rules_dir.mkdir(parents=True, exist_ok=True)
    largest = (
        max(k for k in sizes if k <= train.n_flights)
        if any(k <= train.n_flights for k in sizes)
        else 0
    )

    final: list[LearnedClosingRule] = []

    def save(rule: LearnedClosingRule, k: int) -> None:
        rule.save(rules_dir / f"{rule.kind}-k{k}")
        if k == largest:
            rule.save(rules_dir / rule.kind)
            final.append(rule)

    fitters = dict(FITTERS if fitters is None else fitters)
    plain = fitters["contextual"]

    def contextual(sub: TrainingFlights, **kw: object) -> LearnedClosingRule:
        if sub.n_flights == largest and contextual_bootstrap:
            kw = dict(kw, n_bootstrap=contextual_bootstrap)
        return plain(sub, **kw)

    fitters["contextual"] = contextual
    curve = learning_curve(
        train,
        held_out,
        sizes=sizes,
        kinds=kinds,
        seed=seed,
        on_rule=save,
        fitters=fitters,
        reference_time_s=reference_time_s,
        capture_window_s=capture_window_s,
        confidence_level=confidence_level,
    )
    (out / "learning_curve.json").write_text(
        json.dumps({**curve.to_dict(), "ppo": [q.to_json() for q in ppo]}, indent=2, allow_nan=True)
        + "\n",
        encoding="utf-8",
    )
    best, scores = choose_best_rule(final, held_out)
    choice = {
        "rule": "L* of docs/results/decisive/protocol.md section 4 (most successes on these "
        "flights, then lower mean CQI, then the protocol's order)",
        "chosen": {"kind": best.kind, "rule_id": best.rule_id, "file": f"rules/{best.kind}.json"},
        "candidates": scores,
        "flights": dict(held_out.provenance),
    }
    (out / "best_rule.json").write_text(json.dumps(choice, indent=2) + "\n", encoding="utf-8")
    (out / "README.md").write_text(
        _markdown(curve)
        + _cost_table(curve, ppo)
        + f"\nL* (protocol section 4) on these flights: {best.kind} "
        f"({best.rule_id}, rules/{best.kind}.json). It is chosen on the same flights its P "
        "is read from, as the PPO checkpoints on the curve are, so those P's are selection "
        "estimates (optimistic for the chosen); only flights that shaped no choice judge "
        "them.\n",
        encoding="utf-8",
    )
    if figure:
        _figure(curve, out / "learning_curve.png", ppo)
    return curve


def evaluate_on_flights(
    rules: Sequence[ClosingRule],
    flights: TrainingFlights,
    seed: int,
    *,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Successes (R, N) and close times (R, N; NaN: never) of any closing rules (a PPO
    policy deciding every 0.1 s, a control) on a table's flights, through counterfactual
    flights: each flight ``(seed, sample index)`` is flown again once
    (:class:`capture.flights.FlightRecord`) and every rule's outcome taken from it
    (:func:`capture.flights.evaluate_rules`, bit-identical to ``capture.simulate``).  Not a
    lookup: rules that close off the grid need their own captures.  Cost: a flight to the
    latest close plus a capture window per distinct close instant."""
    from capture.config import CaptureConfig
    from capture.flights import FlightRecord, evaluate_rules
    from capture.scenario import DoESampler

    config = config if config is not None else CaptureConfig()
    sampler = DoESampler()
    succ = np.zeros((len(rules), flights.n_flights), dtype=bool)
    times = np.full((len(rules), flights.n_flights), np.nan)
    for col, i in enumerate(flights.table.sample_indices.tolist()):
        flight = FlightRecord(
            sampler.scenario_for_run(seed, i), seed, i, config=config, uncertainty=uncertainty
        )
        for row, out in enumerate(evaluate_rules(flight, list(rules))):
            succ[row, col] = bool(out.success)
            t = out.close_time_s
            times[row, col] = np.nan if t is None else float(t)
    return succ, times


def ppo_checkpoints(
    run_dir: str | Path, actions: str = "deterministic"
) -> list[tuple[PolicyClosingRule, int]]:
    """Every saved checkpoint of a PPO training run (``run_dir/checkpoints/step_*``) as
    ``(closing rule, global step)``, in step order (:func:`policy.rule.load_rule`: safetensors
    + JSON, nothing unpickled)."""
    from policy.rule import load_rule
    from policy.serialization import model_files

    out = []
    for path in model_files(Path(run_dir) / "checkpoints"):
        rule = load_rule(path, actions)
        out.append((rule, int(rule.meta.get("global_step", 0))))
    return out


def checkpoint_points(
    checkpoints: Sequence[tuple[ClosingRule, int]],
    flights: TrainingFlights,
    seed: int,
    *,
    reference_time_s: float,
    decision_interval_s: float = 0.1,
    confidence_level: float = 0.95,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
) -> list[JSONObject]:
    """The PPO side of the learning-curve figure: each checkpoint's P[success] on the held-out
    flights (:func:`evaluate_on_flights`) with its Clopper–Pearson interval, paired against the
    fixed ``reference_time_s`` (a grid time: its outcomes are the table's), and its training
    cost as ``global_step`` decisions.  ``training_flight_s = global_step ×
    decision_interval_s`` is the simulated flight time PPO's decisions covered, a lower bound
    of its simulated seconds (each episode's capture window comes on top)."""
    from reliability.estimate import binomial_intervals
    from surrogates.learning_curve import paired_vs_fixed

    g = flights.close_times_s
    j = int(np.argmin(np.abs(g - reference_time_s)))
    if abs(g[j] - reference_time_s) > 1e-6:
        raise ValueError(f"reference_time_s = {reference_time_s!r} is not on the grid {g.tolist()}")
    ref = flights.table.success[:, j]
    bound = flights.table.hindsight_bound(confidence_level).p
    succ, times = evaluate_on_flights(
        [r for r, _ in checkpoints], flights, seed, config=config, uncertainty=uncertainty
    )
    points: list[JSONObject] = []
    for (rule, step), s, t in zip(checkpoints, succ, times, strict=True):
        ci, _ = binomial_intervals(int(s.sum()), s.size, confidence_level)
        points.append(
            {
                "rule_id": str(getattr(rule, "rule_id", repr(rule))),
                "global_step": int(step),
                "training_flight_s": float(step * decision_interval_s),
                "successes": int(s.sum()),
                "n": int(s.size),
                "p": float(s.mean()),
                "ci": ci,
                "median_close_time_s": float(np.nanmedian(t)) if np.isfinite(t).any() else None,
                "vs_reference": paired_vs_fixed(s, ref, bound, confidence_level),
            }
        )
    return points


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m studies.learned_rules", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("--train", nargs="+", required=True, help="training table stores (read only)")
    ap.add_argument(
        "--train-seed", type=int, required=True, help="study seed of the training table's flights"
    )
    ap.add_argument(
        "--n-train",
        type=int,
        required=True,
        help="training flights used: DoE runs 0 .. N-1 of the training seed (all must be stored)",
    )
    ap.add_argument("--held-out", nargs="+", required=True, help="held-out table stores")
    ap.add_argument(
        "--held-out-seed",
        type=int,
        required=True,
        help="study seed of the held-out flights; must differ from --train-seed",
    )
    ap.add_argument(
        "--n-held-out",
        type=int,
        required=True,
        help="held-out flights evaluated: DoE runs 0 .. N-1 of the held-out seed",
    )
    ap.add_argument(
        "--grid",
        type=float,
        nargs="+",
        default=DEFAULT_GRID,
        help="grid close times (s) both tables were flown at (default 12, 13, ..., 36)",
    )
    ap.add_argument(
        "--sizes",
        type=int,
        nargs="+",
        default=[25, 50, 100, 200],
        help="training-set sizes of the learning curves (flights 0 .. size-1 of the training "
        "table; default 25 50 100 200)",
    )
    ap.add_argument(
        "--kinds",
        nargs="+",
        default=list(KINDS),
        choices=list(KINDS),
        help="learned rules to fit: threshold (close when predicted success reaches a "
        "cross-validated level), lsm (regression-based backward induction), contextual (close "
        "time affine in the observed scenario, BoTorch), scenario-aware (refitted GP); default all",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the fits (folds, Sobol, BO)")
    ap.add_argument(
        "--out",
        type=Path,
        default=Path("docs/results/learned"),
        help="output folder: rules/KIND.json + .npz, learning_curve.json/.png, README.md, "
        "best_rule.json (default docs/results/learned)",
    )
    ap.add_argument("--no-figure", action="store_true", help="write no learning_curve.png")
    ap.add_argument(
        "--ppo-rules",
        type=Path,
        help="the policy rules the held-out table was flown with ([[rules]] file, e.g. "
        "docs/results/selection/rules.toml): their outcomes there, read from the held-out "
        "stores, are PPO's learning curve",
    )
    add_model_options(ap)
    args = ap.parse_args(argv)
    if args.train_seed == args.held_out_seed:
        ap.error("--held-out-seed must differ from --train-seed (held-out flights are fresh)")
    from capture.validation import InputError
    from surrogates.learned_rules import LearnedRuleError

    try:
        config, uncertainty = load_model(args)

        def table(stores: Sequence[str], seed: int, n: int) -> TrainingFlights:
            """The flights ``0 .. n-1`` of ``seed`` on the grid, read from ``stores``."""
            return TrainingFlights.from_stores(
                stores, seed, args.grid, n, config=config, uncertainty=uncertainty
            )

        train = table(args.train, args.train_seed, args.n_train)
        held = table(args.held_out, args.held_out_seed, args.n_held_out)
        ppo = (
            []
            if args.ppo_rules is None
            else ppo_curve(
                args.ppo_rules, args.held_out, seed=args.held_out_seed, n=args.n_held_out
            )
        )
        curve = write_results(
            train,
            held,
            args.out,
            sizes=args.sizes,
            kinds=args.kinds,
            seed=args.seed,
            figure=not args.no_figure,
            ppo=ppo,
        )
    except (InputError, LearnedRuleError, UserError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(_markdown(curve))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
