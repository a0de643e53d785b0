"""Fidelity study: does the fast default thread model give the same captures as stiffer ones?

Runs the nominal scenario (30 m, no spin) with seed Table 5 noise for a set of close times under
the default thread stiffness / timestep and under stiffer, smaller-timestep references up to the
Kevlar-like EA/L of the seed's threads, then writes ``docs/fidelity.md`` with mean CQI and
success rate per model and the paired difference to the default.  The study is one
:func:`reliability.evaluation.evaluate` a round: the close times are its rules and the models
its run sets (each with its own config), on the same runs (study seed, sample indices 0..n-1:
the same noise draws for every model and close time; a model's run is flown once for all the
close times); every model and close time is the :func:`reliability.estimate` of it alone,
stored in one :class:`reliability.ResultStore`; intervals are reliability's (Wilson for
success, bootstrap for the mean CQI, :func:`reliability.compare` for the paired differences).

Resumable: the store keeps every finished run; a rerun only simulates what is missing.  Runs are
added in steps of a few indices across all models, so an interrupted study stays balanced.

    python -m studies.fidelity run --workers 2          # long: see docs/fidelity.md for cost
    python -m studies.fidelity report                   # rewrite docs/fidelity.md

The contact and verdict measurements of issue 11 (thread penetration, the 9x9 preset's bias,
success against close time per contact model, the stiff reference at the DoE corners, the
conventions table) are the subcommands of :mod:`studies.fidelity_contact`::

    python -m studies.fidelity {penetration,bias,window,corners,stiff,conventions} --help
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from capture.config import CaptureConfig
from capture.scenario import Scenario
from studies import fidelity_contact
from studies.fidelity_contact import plan
from studies.runner import RunnerSettings

if TYPE_CHECKING:
    from reliability.estimate import SuccessEstimate
    from reliability.runners import Simulator

#: (label, thread stiffness N/m, timestep s).  The first is the default.
MODELS: tuple[tuple[str, float, float], ...] = (
    ("default", 8.0e4, 1.0 / 600.0),
    ("soft-1ms", 8.0e4, 1.0e-3),
    ("stiff", 1.0e6, 2.5e-4),
    ("kevlar", 5.8e6, 1.0e-4),
)

DEFAULT_STORE = Path("docs/fidelity_runs.sqlite")
DEFAULT_REPORT = Path("docs/fidelity.md")

#: Study seed of every model's runs (common random numbers across models).
SEED = 0


def model_config(stiffness_n_per_m: float, timestep_s: float) -> CaptureConfig:
    """The default capture model with another thread stiffness (N/m) and timestep (s)."""
    base = CaptureConfig()
    return replace(
        base,
        net=replace(base.net, thread_stiffness_n_per_m=stiffness_n_per_m),
        sim=replace(base.sim, timestep_s=timestep_s),
    )


def study_name(label: str) -> str:
    """The store's study name of one model's runs."""
    return f"fidelity:{label}"


def run(
    store: Path,
    close_times_s: Iterable[float],
    n: int,
    models: Iterable[str],
    *,
    runner: RunnerSettings | None = None,
    simulator: Simulator | None = None,
    progress: bool = True,
) -> None:
    """Run (or resume) the study: ``n`` runs per model and close time into ``store``.

    Each round of :func:`plan` is one :func:`reliability.evaluation.evaluate`: the close times
    (s) are its rules, the models its run sets (the nominal scenario, runs ``0 .. n_k-1`` of
    :data:`SEED`, each model's config, stored under :func:`study_name`), so each run of a
    model is flown once for all the close times, every outcome the one
    :func:`reliability.estimate` of that model and close time gives alone, under the same
    study and rule ids (``fixed:<t>``).

    :param close_times_s: the close times (s); a repeated one is run once.
    :param simulator: stand-in simulator (tests); default :func:`capture.simulate`.
    """
    from reliability import MonteCarlo, ResultStore
    from reliability.evaluation import RunSet, evaluate
    from reliability.rules import make_rule

    wanted = [m for m in MODELS if m[0] in set(models)]
    times = list(dict.fromkeys(float(t) for t in close_times_s))
    rules = [make_rule("fixed", {"close_time_s": t}, key=f"fixed:{t!r}") for t in times]
    store.parent.mkdir(parents=True, exist_ok=True)
    if not (wanted and times):
        return
    settings = runner if runner is not None else RunnerSettings("serial", 1)
    with ResultStore(store) as db, settings.make_runner() as pool:
        mc = MonteCarlo(runner=pool, store=db, simulator=simulator)
        for n_k in plan(n):
            sets = [
                RunSet(
                    label,
                    study_name(label),
                    Scenario.nominal(),
                    n_k,
                    SEED,
                    config=model_config(k, dt),
                )
                for label, k, dt in wanted
            ]
            ev = evaluate(rules, sets, mc=mc, n_bootstrap=0)
            if progress:
                for label, _, _ in wanted:
                    for t, rule in zip(times, rules, strict=True):
                        est = ev.estimates[label][rule.key]
                        print(f"[{n_k}/{n}] {label} T={t:g}: {est.k}/{est.n} success", flush=True)


def load_estimates(store: Path) -> dict[tuple[str, float], SuccessEstimate]:
    """(model label, close time s) -> :class:`reliability.SuccessEstimate` of the stored runs."""
    from reliability import ResultStore, SuccessEstimate
    from reliability.rules import fixed_close_time_of

    out: dict[tuple[str, float], SuccessEstimate] = {}
    if not store.exists():
        return out
    with ResultStore(store) as db:
        ids = {s["name"]: s["study_id"] for s in db.studies()}
        for label, _, _ in MODELS:
            sid = ids.get(study_name(label))
            if sid is None:
                continue
            for rule_id in db.rules(sid):
                t = fixed_close_time_of(rule_id)
                records = db.load(sid, rule_id) if t is not None else []
                if records and t is not None:
                    out[(label, t)] = SuccessEstimate.from_outcomes(records, rule_id)
    return out


_DISCUSSION_MARK = "<!-- discussion: kept when the table is regenerated -->"


def _discussion(out: Path) -> str:
    """The hand-written discussion below the marker in an existing report, kept verbatim."""
    if out.exists() and _DISCUSSION_MARK in out.read_text():
        return "\n" + _DISCUSSION_MARK + out.read_text().split(_DISCUSSION_MARK, 1)[1]
    return "\n" + _DISCUSSION_MARK + "\n"


def _paired(est: SuccessEstimate, base: SuccessEstimate) -> tuple[str, str]:
    """Paired ΔCQI (with its interval and pairs) and Δ success of ``est`` against ``base``."""
    from reliability import SuccessEstimate, compare

    common = sorted(set(est.sample_indices) & set(base.sample_indices))
    if not common:
        return "—", "—"
    a = SuccessEstimate.from_outcomes(
        [r for r in est.records if r["sample_index"] in set(common)], est.rule_id
    )
    b = SuccessEstimate.from_outcomes(
        [r for r in base.records if r["sample_index"] in set(common)], base.rule_id
    )
    c = compare(a, b)
    pairs = sum(
        not (r["diverged"] or q["diverged"]) for r, q in zip(a.records, b.records, strict=True)
    )
    lo, hi = c.diff_cqi_ci
    return (
        f"{c.diff_cqi_mean:+.3f} [{lo:+.3f}, {hi:+.3f}] (n={pairs})",
        f"{c.diff_success:+.2f}",
    )


def report(store: Path) -> str:
    """The summary table (markdown) of the runs stored in ``store``."""
    ests = load_estimates(store)
    times = sorted({t for _, t in ests})
    params = {m[0]: (m[1], m[2]) for m in MODELS}
    lines = [
        "# Fidelity study: thread stiffness and timestep",
        "",
        "Generated by `python -m studies.fidelity report` from the runs in "
        f"`{store.as_posix()}` (made by `python -m studies.fidelity run`).",
        "",
        "Nominal scenario (30 m, zero orientation and spin), seed Table 5 noise; run i of every "
        "model has the same noise draws (study seed, sample index i), so differences are "
        "paired. Success = CQI < 2 with the target enclosed. Intervals are 95%: Wilson for "
        "success rates, bootstrap for mean CQI and the paired difference "
        "(reliability.estimate / reliability.compare).",
        "",
        "| model | k (N/m) | dt (ms) | close time (s) | n | diverged | mean CQI [95% CI] | "
        "success [95% CI] | paired ΔCQI vs default [95% CI] | Δ success vs default |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in times:
        base = ests.get(("default", t))
        for label, _, _ in MODELS:
            est = ests.get((label, t))
            if est is None:
                continue
            k, dt = params[label]
            m = est.cqi["mean"]
            plo, phi = est.ci_wilson
            dcqi, dsucc = ("—", "—") if label == "default" or base is None else _paired(est, base)
            lines.append(
                f"| {label} | {k:.3g} | {dt * 1e3:g} | {t:g} | {est.n} | {est.n_diverged} | "
                f"{m.value:.3f} [{m.low:.3f}, {m.high:.3f}] | {est.k}/{est.n} = "
                f"{est.k / est.n:.2f} [{plo:.2f}, {phi:.2f}] | {dcqi} | {dsucc} |"
            )
    lines += [
        "",
        "Measured cost per run (wall seconds per simulated second, as recorded while the study "
        "ran; idle single-core numbers are in `benchmarks/README.md`):",
        "",
    ]
    for label, _, _ in MODELS:
        w = [
            r["wall_time_s"] / max(r["end_time_s"], 1e-9)
            for (lab, _), est in ests.items()
            if lab == label
            for r in est.records
        ]
        if w:
            cost = sum(w) / len(w)
            lines.append(f"- {label}: {cost:.2f} s/s ({1 / cost:.2f}x real time)")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m studies.fidelity",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run (or resume) the study's simulations")
    r.add_argument("--store", type=Path, default=DEFAULT_STORE, help="SQLite result store")
    r.add_argument("--close-times-s", type=float, nargs="+", default=[12.0, 16.0, 20.0])
    r.add_argument("--n", type=int, default=20, help="runs per model and close time")
    r.add_argument(
        "--models", nargs="+", default=[m[0] for m in MODELS], choices=[m[0] for m in MODELS]
    )
    r.add_argument("--workers", type=int, default=2, help="worker processes (loky)")
    g = sub.add_parser("report", help="write the summary (docs/fidelity.md) from stored runs")
    g.add_argument("--store", type=Path, default=DEFAULT_STORE)
    g.add_argument("--out", type=Path, default=DEFAULT_REPORT, help="markdown file to write")
    fidelity_contact.add_parsers(sub)
    args = p.parse_args(argv)
    if getattr(args, "contact_cmd", None) is not None:
        return fidelity_contact.main(args)
    if args.cmd == "run":
        backend = "serial" if args.workers == 1 else "loky"
        run(
            args.store,
            args.close_times_s,
            args.n,
            args.models,
            runner=RunnerSettings(backend, args.workers),
        )
    else:
        if not load_estimates(args.store):
            print(
                f"python -m studies.fidelity: error: no runs in {args.store}; make them with "
                "`python -m studies.fidelity run` (the report is not rewritten)",
                file=sys.stderr,
            )
            return 2
        text = report(args.store)
        args.out.write_text(text + _discussion(args.out))
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
