"""``tethernet flights``: a dense close-time table from counterfactual flights (issue 32)."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from studies.cli import options
from studies.cli.options import UserError

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.uncertainty import UncertaintyModel
    from reliability.rules import Rule
    from reliability.store import ResultStore

__all__ = ["COMMAND"]


#: Most grid points a table may have (a capture window each per flight).
MAX_GRID = 1000


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet flights``."""
    options.add_runs_option(p, 200, "number of DoE flights")
    p.add_argument(
        "--start",
        type=int,
        default=0,
        help="index of the first DoE run: the table is runs START .. START+N-1, "
        "so a long table can be built in blocks, one store a block",
    )
    options.add_seed_option(p)
    p.add_argument("--grid-start-s", type=float, default=12.0, help="first close time, s")
    p.add_argument("--grid-stop-s", type=float, default=36.0, help="last close time, s")
    p.add_argument("--grid-step-s", type=float, default=1.0, help="grid spacing, s")
    p.add_argument(
        "--store",
        type=Path,
        required=True,
        metavar="FILE.sqlite",
        help="SQLite result store: flights stored as they finish; a re-run resumes",
    )
    p.add_argument(
        "--read-store",
        type=Path,
        action="append",
        default=[],
        metavar="FILE.sqlite",
        help="a store of another block of this table, read only (repeatable): flights it "
        "holds are taken from it, not flown again; with them, --n/--start may span every block",
    )
    p.add_argument(
        "--rules",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="closing rules also evaluated on every flight, each at its own close instant and "
        "stored under its rule id: the file's [[rules]] tables, as in a compare settings file "
        "(key, kind, label, parameters; docs/rules.md); a flight is complete only with them",
    )
    p.add_argument("--study", default="default", help="study name in the store")
    p.add_argument("--workers", type=int, default=1, help="processes flying in parallel")
    p.add_argument(
        "--summary",
        type=Path,
        default=None,
        metavar="FILE.json",
        help="also write the table's answers to this JSON file",
    )
    p.add_argument(
        "--figures",
        type=Path,
        default=None,
        metavar="DIR",
        help="also draw the table into DIR: success_curve.png (P[success] against the close "
        "time, the best fixed time and the hindsight bound) and windows.png (each flight's "
        "success window against the scenario)",
    )
    p.add_argument(
        "--mark-s",
        type=float,
        action="append",
        default=[],
        metavar="T",
        help="a close time (s) to mark on success_curve.png (repeatable), e.g. the nominal "
        "BO's 24.15",
    )
    p.add_argument(
        "--blind",
        action="store_true",
        help="fly and store only, and say how many flights are stored and how many outcomes "
        "diverged, nothing about successes (a held-out table under a protocol with no "
        "interim look); --summary, --json and --figures are refused with it",
    )
    options.add_model_options(p)
    p.add_argument("--json", action="store_true", help="print the table's answers as JSON")
    options.add_progress_option(p)


def grid(start_s: float, stop_s: float, step_s: float) -> list[float]:
    """The close times ``start, start + step, ..., stop`` (s), refused with one line when not
    a finite, increasing grid of at most :data:`MAX_GRID` points."""
    for name, value in (("--grid-start-s", start_s), ("--grid-stop-s", stop_s)):
        if not math.isfinite(value) or value < 0:
            raise UserError(f"{name} = {value} must be a finite time >= 0 s")
    if not (math.isfinite(step_s) and step_s > 0):
        raise UserError(f"--grid-step-s = {step_s} must be a finite time > 0 s")
    if stop_s < start_s:
        raise UserError(f"--grid-stop-s = {stop_s} is before --grid-start-s = {start_s}")
    n = math.floor((stop_s - start_s) / step_s + 1e-9) + 1
    if n > MAX_GRID:
        raise UserError(f"the grid has {n} close times; the allowed range is 1 to {MAX_GRID}")
    return [round(start_s + k * step_s, 9) for k in range(n)]


def _rules(path: Path | None) -> list[Rule]:
    """The closing rules of ``--rules FILE`` (none without it)."""
    if path is None:
        return []
    from studies.compare.settings import load_rules_file, settings_rule

    return [settings_rule(entry) for entry in load_rules_file(path).rules]


def _rule_outcomes(
    dbs: list[ResultStore],
    args: argparse.Namespace,
    rules: list[Rule],
    summary: dict[str, Any],
    config: CaptureConfig,
    uncertainty: UncertaintyModel,
) -> dict[str, Any]:
    """Each rule's P[success] on the table's flights, paired against the table's best fixed
    time (exact McNemar, Newcombe's ΔP interval; read from the open stores, nothing flown)."""
    from reliability.compare import compare
    from reliability.estimate import rule_id_for
    from reliability.flights import rule_estimates

    best_s = float(summary["best_fixed_time"]["close_time_s"])
    ids = {rule.key: rule.rule_id for rule in rules}
    ests, _ = rule_estimates(
        dbs,
        {**ids, "_best": rule_id_for(best_s, None, required=True)},
        seed=args.seed,
        n=args.n,
        start=args.start,
        config=config,
        uncertainty=uncertainty,
        study=args.study,
    )
    out: dict[str, Any] = {}
    for key, rid in ids.items():
        est = ests[key]
        vs = compare(est, ests["_best"], n_bootstrap=0)
        out[key] = {
            "rule_id": rid,
            "successes": est.k,
            "n": est.n,
            "p": est.p_hat,
            "ci": list(est.ci_exact),
            "vs_best_fixed_time": {
                "close_time_s": best_s,
                "rule_only": vs.n_a_only,
                "fixed_only": vs.n_b_only,
                "delta_p": vs.diff_success,
                "delta_p_ci_newcombe": list(vs.diff_success_ci),
                "mcnemar_exact_p": vs.mcnemar_pvalue,
            },
        }
    return out


def run(args: argparse.Namespace) -> int:
    """``tethernet flights``: build (or resume) the table and report it."""
    from capture.outputs import write_text
    from capture.scenario import DoESampler
    from reliability.flights import build_table
    from reliability.store import ResultStore, check_store_path

    options.check_count("--n", args.n)
    options.check_count("--start", args.start, minimum=0)
    options.check_seed(args)
    options.check_count("--workers", args.workers, 1, 1024)
    options.check_study_name(args)
    times = grid(args.grid_start_s, args.grid_stop_s, args.grid_step_s)
    config, uncertainty = options.load_model(args, times[-1])
    check_store_path(args.store)
    for path in args.read_store:
        if not Path(path).is_file():
            raise UserError(f"--read-store {path} is not a store file")
        check_store_path(path)
    if args.summary is not None and (args.summary.is_symlink() or args.summary.is_dir()):
        raise UserError(f"--summary {args.summary} is a link or a folder; give a file to write")
    if args.figures is not None and (args.figures.is_symlink() or args.figures.is_file()):
        raise UserError(f"--figures {args.figures} is a link or a file; give a folder")
    for t in args.mark_s:
        if not math.isfinite(t) or t < 0:
            raise UserError(f"--mark-s = {t} must be a finite time >= 0 s")
    if args.blind and (args.summary is not None or args.json or args.figures is not None):
        raise UserError("--blind shows no outcomes: --summary, --json and --figures are refused")
    rules = _rules(args.rules)
    with contextlib.ExitStack() as stack:
        readers = [stack.enter_context(ResultStore(path)) for path in args.read_store]
        db = stack.enter_context(ResultStore(args.store))
        table = build_table(
            times,
            args.n,
            args.seed,
            start=args.start,
            config=config,
            uncertainty=uncertainty,
            store=db,
            read_stores=readers,
            study=args.study,
            rules=rules,
            n_workers=args.workers,
            progress=options.show_progress(args),
        )
        if args.blind:
            diverged = int(sum(math.isnan(c) for c in table.cqi.ravel()))
            print(
                f"{table.n_flights} flights of seed {args.seed} stored (runs {args.start} to "
                f"{args.start + args.n - 1}); {diverged} of their {table.cqi.size} grid outcomes "
                "diverged; outcomes not shown (--blind)"
            )
            return 0
        labels = DoESampler().bounds.free_labels()
        summary = {
            "seed": args.seed,
            "study": args.study,
            "preset": args.preset,
            "first_run": args.start,
            **table.summary(seed=args.seed, feature_names=labels),
        }
        if rules:  # read while the stores are open
            outcomes = _rule_outcomes([*readers, db], args, rules, summary, config, uncertainty)
            summary["rules"] = outcomes
    if args.summary is not None:
        write_text(args.summary, json.dumps(summary, indent=1) + "\n")  # never through a link
    if args.figures is not None:
        from studies.flight_plots import plot_success_curve, plot_windows

        args.figures.mkdir(parents=True, exist_ok=True)
        marks = [(t, f"{t:g} s") for t in args.mark_s]
        plot_success_curve(table, args.figures / "success_curve.png", marks_s=marks, seed=args.seed)
        plot_windows(table, args.figures / "windows.png", labels)
    if args.json:
        options.print_json(summary)
        return 0
    best, bound = summary["best_fixed_time"], summary["hindsight_bound"]
    print(
        f"dense table: {table.n_flights} DoE flights of seed {args.seed} (runs {args.start} to "
        f"{args.start + args.n - 1}) x {len(times)} close times"
    )
    for point in summary["success_curve"]:
        lo, hi = point["ci"]
        print(
            f"  close {point['close_time_s']:6.2f} s: {point['successes']:4d}/{table.n_flights}"
            f"  P = {point['p']:.3f} [{lo:.3f}, {hi:.3f}]"
        )
    lo, hi = best["ci"]
    tlo, thi = best["time_interval_s"]
    print(
        f"best fixed time over these flights: {best['close_time_s']:g} s "
        f"(the optimum lies in [{tlo:g}, {thi:g}] s), P = {best['p']:.3f} [{lo:.3f}, {hi:.3f}] "
        "(optimistic: chosen on these flights)"
    )
    lo, hi = bound["ci"]
    print(f"hindsight bound (some grid time captures): P = {bound['p']:.3f} [{lo:.3f}, {hi:.3f}]")
    for key, r in summary.get("rules", {}).items():
        vs = r["vs_best_fixed_time"]
        dlo, dhi = vs["delta_p_ci_newcombe"]
        print(
            f"rule {key} ({r['rule_id']}): {r['successes']}/{r['n']}, P = {r['p']:.3f}; against "
            f"{vs['close_time_s']:g} s: {vs['delta_p']:+.3f} [{dlo:+.3f}, {dhi:+.3f}], "
            f"exact McNemar p = {vs['mcnemar_exact_p']:.3g}"
        )
    print(f"mean success-window width: {summary['mean_window_width_s']:.2f} s")
    if summary.get("window_centre_r2") is not None:
        features = ", ".join(labels)
        print(f"R^2 of the window centre on the scenario ({features}): ", end="")
        print(f"{summary['window_centre_r2']:.3f}")
    return 0


#: ``tethernet flights``: every flight is stored as it finishes, so a rerun continues.
COMMAND = options.Command(
    "flights",
    help="build a dense close-time table of DoE flights (every close time on every run)",
    description=(
        "Flies N DoE runs of a study seed once each and captures each at every close time of a "
        "grid (default every 1 s from 12 s to 36 s), storing each outcome (as the fixed rule of "
        "its close time, readable by tethernet reliability --doe --store) and each flight's "
        "observations at every decision instant. Then reports what the table answers with no "
        "new simulation: P[success] against close time with Clopper-Pearson intervals, the best "
        "fixed time over these flights with a bootstrap interval of where it lies, the hindsight "
        "bound (the share of flights some grid time captures: no closing rule on the grid can "
        "capture more of them), the mean success-window width and the R^2 of the window's centre "
        "on the scenario. Resumes from the store. Use a fresh seed for a table that trains rules."
    ),
    add_arguments=add_arguments,
    run=run,
    keeps_runs=True,
)
