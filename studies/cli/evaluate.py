"""``tethernet evaluate``: P[success] of a trained policy, or of a learned closing rule, over
the DoE or one scenario."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

from studies.cli import options
from studies.cli.options import UserError
from studies.rules import POLICY_ACTIONS
from studies.seed_reference import SEED_POLICY_MEAN_CQI, SEED_POLICY_P_SUCCESS

if TYPE_CHECKING:
    from capture.scenario import DoESampler, Scenario
    from policy.rule import PolicyClosingRule
    from reliability.compare import Comparison
    from reliability.context import MonteCarlo
    from reliability.estimate import SuccessEstimate
    from reliability.rules import Rule, RulePair

__all__ = ["COMMAND"]


def _store(args: argparse.Namespace) -> Path | None:
    """Where the runs are stored: --store, else RUN_DIR/evaluation.sqlite for a run directory,
    else nowhere (a model file alone)."""
    if args.store is not None:
        return args.store  # type=Path
    return Path(args.model) / "evaluation.sqlite" if Path(args.model).is_dir() else None


def keeps_runs(args: argparse.Namespace) -> bool:
    """With a store (:func:`_store`), every run is stored as it finishes: a rerun continues."""
    return _store(args) is not None


def run(args: argparse.Namespace) -> int:
    """``tethernet evaluate``; returns the exit status."""
    from policy.rule import ACTION_MODES, load_rule
    from policy.select import DEFAULT_CONFIRM_SEED, select_checkpoint
    from reliability.compare import compare
    from reliability.context import MonteCarlo
    from reliability.rule_flights import estimate_rules
    from reliability.rules import RulePair
    from studies.compare.records import other_mode

    if is_learned_rule_file(args.model):
        return _run_learned(args)
    if args.config is not None or args.preset != "full" or args.no_noise:
        raise UserError(
            "--config, --preset and --no-noise are for a learned rule's .json: a policy is "
            "evaluated on the capture model it was trained on, with the seed Table 5 noise"
        )
    options.check_count("--n", args.n)
    options.check_count("--n-eval", args.n_eval)
    options.check_count("--from-step", args.from_step, minimum=0, maximum=options.MAX_SEED)
    if args.from_step and not args.select:
        raise UserError(f"--from-step = {args.from_step} selects checkpoints: give --select too")
    options.check_seed(args)
    given = options.check_doe_options(args)
    if args.select and not Path(args.model).is_dir():
        raise UserError(f"--select needs a training run directory, got {args.model}")
    options.check_runner_options(args)
    _check_writes(args)
    # checks the model before any simulation
    rule = load_rule(args.model, args.actions)
    if args.compare_fixed is not None:
        deadline = rule.capture_config.closing.close_deadline_s
        t = args.compare_fixed
        if not (math.isfinite(t) and 0.0 <= t <= deadline):
            raise UserError(
                f"--compare-fixed = {t} is outside the allowed range [0, {deadline:g}] s "
                "(the close deadline of the policy's capture model)"
            )
    store = _checked_store(args)
    seed = args.seed
    confirmation: SuccessEstimate | None = None
    progress = not args.json and sys.stderr.isatty()
    with options.make_runner(args) as runner:
        if args.select:
            sel = select_checkpoint(
                args.model,
                n_eval=args.n_eval,
                n_confirm=args.n,
                runner=runner,
                actions=args.actions,
                progress=progress,
                min_step=args.from_step,
            )
            rule = load_rule(sel.best, args.actions)
            if not given:
                # Over the DoE the selection's fresh confirmation is the estimate: no rerun.
                confirmation, seed = sel.confirmation, DEFAULT_CONFIRM_SEED
        scenarios, study = _runs(args, given, seed)
        mc = MonteCarlo(config=rule.capture_config, runner=runner, store=store, study=study)
        # the other action modes, on the same runs (deterministic and sampled side by side);
        # other_mode's first, as reports show it
        modes = sorted(
            (m for m in ACTION_MODES if m != args.actions),
            key=lambda m: m != other_mode(args.actions),
        )
        others = [load_rule(rule.model_path, m) for m in modes]
        # the rules as data: the policy and its other modes keyed by their action mode in the
        # mode comparisons ("stochastic_vs_deterministic"), the fixed time, the controls
        policy = _policy_rule(rule, "policy")
        other_rules = [_policy_rule(o, o.actions) for o in others]
        fixed_rule = _fixed_rule(args)
        # Every rule on the same runs, each run flown once for all of them (the policy itself
        # only when the selection's confirmation is not already its estimate).
        batch: list[Rule] = [*([policy] if confirmation is None else []), *other_rules]
        if fixed_rule is not None:
            batch.append(fixed_rule)
        ests = estimate_rules(batch, scenarios, args.n, seed, mc=mc, progress=progress)
        est = confirmation if confirmation is not None else ests.pop(0)
        other_ests = ests[: len(others)]
        fixed = ests[len(others)] if args.compare_fixed is not None else None
        control_rules: dict[str, Rule] = {}
        controls: dict[str, SuccessEstimate] = {}
        if args.controls or args.select:
            control_rules, controls = _controls(
                policy, est, scenarios, args.n, seed, mc=mc, progress=progress
            )
    fixed_pair = (fixed_rule, fixed) if fixed is not None and fixed_rule is not None else None
    compared = _compared_with(policy, est, fixed_pair, control_rules, controls)
    as_mode = policy.with_key(args.actions)
    for other_rule, other_est in zip(other_rules, other_ests, strict=True):
        compared.append((RulePair(other_rule, as_mode), compare(other_est, est)))
    pairs = {pair.name: c for pair, c in compared}
    adjusted = _holm_adjusted(pairs)
    decisions = {
        m.actions: _decisions(m, e) for m, e in ((rule, est), *zip(others, other_ests, strict=True))
    }
    if args.json:
        out: dict[str, object] = {  # printed as JSON
            "policy": est.to_dict(),
            "model": str(rule.model_path),
            "actions": args.actions,
            # other_mode: the first of other_modes (the one reports show beside the policy)
            "other_mode": {"actions": others[0].actions, "estimate": other_ests[0].to_dict()},
            "other_modes": {
                o.actions: {"rule_id": o.rule_id, "estimate": e.to_dict()}
                for o, e in zip(others, other_ests, strict=True)
            },
            "decisions": decisions,
            "paired_all": _paired_json(pairs, adjusted),
        }
        if fixed is not None:
            out["fixed"] = fixed.to_dict()
            out["paired"] = pairs["policy_vs_fixed"].to_dict()
        if controls:
            out["controls"] = {k: c.to_dict() for k, c in controls.items()}
        options.print_json(out)
        return 0
    print(f"model: {rule.model_path}  ({rule.rule_id}, {args.actions} actions)")
    print(est)
    _print_decisions(decisions[rule.actions])
    print(
        f"  seed (Vortex Studio, full model, DoE): P[success] = {SEED_POLICY_P_SUCCESS:.2f}, "
        f"mean CQI = {SEED_POLICY_MEAN_CQI:.3f}"
    )
    for other, other_est in zip(others, other_ests, strict=True):
        print(f"the same policy with {other.actions} actions, on the same runs ({other.rule_id}):")
        print(other_est)
        _print_decisions(decisions[other.actions])
    if fixed is not None:
        print(fixed)
    for key, ctl in controls.items():
        print(f"state-blind control {key} ({ctl.rule_id}), from the policy's close times:")
        print(ctl)
    _print_pairs(pairs, adjusted)
    if rule.capture_config.net.nodes_per_side < 17:
        print("  (trained and evaluated on the small 9x9 net: a reduced model, not the paper's)")
    return 0


def _checked_store(args: argparse.Namespace) -> Path | None:
    """:func:`_store`, its path checked (folder exists, not a link) before any run."""
    store = _store(args)
    if store is not None:
        from reliability.store import check_store_path

        check_store_path(store)
    return store


def _fixed_rule(args: argparse.Namespace) -> Rule | None:
    """The --compare-fixed close time as a rule (None: not given)."""
    from reliability.rules import make_rule

    if args.compare_fixed is None:
        return None
    return make_rule("fixed", {"close_time_s": args.compare_fixed})


def _compared_with(
    rule: Rule,
    est: SuccessEstimate,
    fixed: tuple[Rule, SuccessEstimate] | None,
    control_rules: dict[str, Rule],
    controls: dict[str, SuccessEstimate],
) -> list[tuple[RulePair, Comparison]]:
    """The evaluated rule paired with the fixed time (when one is given) and with each
    state-blind control, on the same runs: pairs named ``<rule>_vs_<other>``, the rule first."""
    from reliability.compare import compare
    from reliability.rules import RulePair

    compared: list[tuple[RulePair, Comparison]] = []
    if fixed is not None:
        fixed_rule, fixed_est = fixed
        compared.append((RulePair(rule, fixed_rule), compare(est, fixed_est)))
    for key, ctl in controls.items():
        compared.append((RulePair(rule, control_rules[key]), compare(est, ctl)))
    return compared


def _holm_adjusted(pairs: dict[str, Comparison]) -> dict[str, float]:
    """Each comparison's McNemar p, Holm-adjusted across all of ``pairs``."""
    from reliability.compare import holm

    p_values = holm([c.mcnemar_pvalue for c in pairs.values()])
    return {k: float(p) for k, p in zip(pairs, p_values, strict=True)}


def _paired_json(pairs: dict[str, Comparison], adjusted: dict[str, float]) -> dict[str, object]:
    """``--json``'s ``paired_all``: each comparison with its Holm-adjusted p."""
    return {k: {**c.to_dict(), "mcnemar_pvalue_holm": adjusted[k]} for k, c in pairs.items()}


def _runs(
    args: argparse.Namespace, given: list[str], seed: int
) -> tuple[Scenario | DoESampler, str]:
    """The runs' scenarios (the DoE, or the scenario the options give) and their study name."""
    from capture.scenario import DoESampler

    if not given:
        return DoESampler("uniform"), f"evaluate:{seed}:doe"
    scenario = options.fixed_scenario(args)
    return scenario, f"evaluate:{seed}:scenario:" + json.dumps(scenario.to_dict(), sort_keys=True)


def _print_pairs(pairs: dict[str, Comparison], adjusted: dict[str, float]) -> None:
    for key, c in pairs.items():
        print(c)
        print(
            f"  Holm-adjusted McNemar p (across the {len(pairs)} comparisons): {adjusted[key]:.4g}"
        )


def is_learned_rule_file(path: str | Path) -> bool:
    """Whether ``path`` is a learned closing rule's ``.json`` (:mod:`surrogates.learned_rules`,
    recognised by its ``format`` field), not a policy or a run folder."""
    from surrogates.learned_rules import FORMAT

    p = Path(path)
    if p.suffix != ".json" or not p.is_file():
        return False
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(doc, dict) and doc.get("format") == FORMAT


def _run_learned(args: argparse.Namespace) -> int:
    """``tethernet evaluate RULE.json``: P[success] of a learned closing rule on the capture
    model of --config/--preset (default: the full model with the seed Table 5 noise), with
    --compare-fixed and --controls on the same runs (Holm across the comparisons)."""
    from reliability.context import MonteCarlo
    from reliability.rule_flights import estimate_rules
    from reliability.rules import make_rule, rule_kind
    from studies.compare.records import POLICY

    for flag, given in (("--select", args.select), ("--from-step", args.from_step)):
        if given:
            raise UserError(
                f"{flag} selects a policy's checkpoints: {args.model} is a learned rule"
            )
    options.check_count("--n", args.n)
    options.check_seed(args)
    given = options.check_doe_options(args)
    options.check_runner_options(args)
    config, uncertainty = options.load_model(args, args.compare_fixed)
    try:
        rule = make_rule("learned", {"path": args.model}, key="learned")
        rule_kind("learned").check_model(rule.closing, config)
    except ValueError as err:  # a refused file or a model its grid does not fit: one line
        raise UserError(str(err)) from None
    store = _checked_store(args)
    scenarios, study = _runs(args, given, args.seed)
    progress = not args.json and sys.stderr.isatty()
    with options.make_runner(args) as runner:
        mc = MonteCarlo(
            config=config, uncertainty=uncertainty, runner=runner, store=store, study=study
        )
        fixed_rule = _fixed_rule(args)
        batch = [rule, *([fixed_rule] if fixed_rule is not None else [])]
        ests = estimate_rules(batch, scenarios, args.n, args.seed, mc=mc, progress=progress)
        est = ests[0]
        control_rules: dict[str, Rule] = {}
        controls: dict[str, SuccessEstimate] = {}
        if args.controls:
            # the one rule evaluated: its controls keyed random_close / median_close, as a
            # policy's (control_rules prefixes another rule's key, for a second policy)
            control_rules, controls = _controls(
                rule.with_key(POLICY), est, scenarios, args.n, args.seed, mc=mc, progress=progress
            )
    # named as the policy path names its pairs: learned_vs_fixed, learned_vs_random_close, ...
    fixed_pair = (fixed_rule, ests[1]) if fixed_rule is not None else None
    compared = _compared_with(rule, est, fixed_pair, control_rules, controls)
    pairs = {pair.name: c for pair, c in compared}
    adjusted = _holm_adjusted(pairs)
    if args.json:
        out: dict[str, object] = {
            "learned": est.to_dict(),
            "rule_file": str(args.model),
            "paired_all": _paired_json(pairs, adjusted),
        }
        if fixed_rule is not None:
            out["fixed"] = ests[1].to_dict()
        if controls:
            out["controls"] = {k: c.to_dict() for k, c in controls.items()}
        options.print_json(out)
        return 0
    print(f"learned rule: {args.model}  ({rule.rule_id})")
    print(est)
    if fixed_rule is not None:
        print(ests[1])
    for key, ctl in controls.items():
        print(f"state-blind control {key} ({ctl.rule_id}), from the rule's close times:")
        print(ctl)
    _print_pairs(pairs, adjusted)
    if config.net.nodes_per_side < 17:
        print("  (evaluated on a reduced net: a reduced model, not the paper's)")
    return 0


def _check_writes(args: argparse.Namespace) -> None:
    """Before anything runs: every file this command writes into a run folder (its default
    store, and with --select the selection and the chosen model) is not a link and resolves
    inside the folder; a folder a ``tethernet train`` marked records what is written."""
    from capture.outputs import check_output_dir, claim_output_dir, marker_command
    from policy.select import RUN_FOLDER_WRITES, check_run_folder_writes

    run_dir = Path(args.model)
    if not run_dir.is_dir():
        return
    names: tuple[str, ...] = ()
    if args.select:
        names = RUN_FOLDER_WRITES
    elif args.store is None:
        names = tuple(n for n in RUN_FOLDER_WRITES if n.startswith("evaluation.sqlite"))
    check_run_folder_writes(run_dir, names)
    if names and marker_command(run_dir) == "tethernet train":
        claim_output_dir(check_output_dir(run_dir, "tethernet train"))


class Decisions(TypedDict):
    """Who closed a policy's runs (``--json``'s ``decisions``), by :func:`_decisions`."""

    tally: dict[str, float | int | None]  #: :meth:`policy.decisions.DecisionTally.to_dict`
    text: str  #: the tally in words
    close_time_r2: float | None  #: R² of the close time on the scenario (None: too few closes)


def _decisions(rule: PolicyClosingRule, est: SuccessEstimate) -> Decisions:
    """Who closed the policy's runs (own decision / forced) and the R² of its close time on
    the scenario (:func:`reliability.dependence.close_time_dependence`; None with < 5 closes
    or no spread)."""
    from reliability.dependence import close_time_dependence

    times = [r["close_time_s"] for r in est.records]
    tally = rule.decisions.tally(times, rule.capture_config.closing.close_deadline_s)
    r2: float | None = None
    if sum(t is not None for t in times) >= 5:
        try:
            dep = close_time_dependence(times, [r["scenario"] for r in est.records])
            r2 = None if math.isnan(dep.r2) else dep.r2
        except ValueError:
            r2 = None
    return {"tally": tally.to_dict(), "text": str(tally), "close_time_r2": r2}


def _print_decisions(d: Decisions) -> None:
    r2 = d["close_time_r2"]
    where = "n/a" if r2 is None else f"{r2:.2f}"
    print(f"  {d['text']}")
    print(f"  R² of its close time on distance, tilt and spin (linear): {where}")


def _policy_rule(loaded: PolicyClosingRule, key: str) -> Rule:
    """The :class:`~reliability.rules.Rule` of a loaded policy, keyed ``key``."""
    from reliability.rules import make_rule

    params = {"path": str(loaded.model_path), "actions": loaded.actions}
    return make_rule("policy", params, key=key, closing=loaded)


def _controls(
    policy: Rule,
    est: SuccessEstimate,
    scenarios: Scenario | DoESampler,
    n: int,
    seed: int,
    *,
    mc: MonteCarlo,
    progress: bool,
) -> tuple[dict[str, Rule], dict[str, SuccessEstimate]]:
    """The policy's two state-blind controls (:func:`studies.compare.records.control_rules`,
    from its close times in ``est``) on the same runs: their Rules and estimates by key
    (``random_close``, ``median_close``); none when no run closed."""
    from reliability.rule_flights import estimate_rules
    from studies.compare.records import control_rules

    try:
        rules = control_rules(policy, [r["close_time_s"] for r in est.records])
    except ValueError as err:
        print(f"no state-blind controls: {err}", file=sys.stderr)
        return {}, {}
    ests = estimate_rules(list(rules), scenarios, n, seed, mc=mc, progress=progress)
    return {r.key: r for r in rules}, {r.key: e for r, e in zip(rules, ests, strict=True)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``tethernet evaluate``."""
    p.add_argument(
        "model",
        metavar="RUN_DIR_OR_MODEL",
        help="training run directory or model .safetensors, or a learned closing rule's .json "
        "(`python -m studies.learned_rules`; evaluated on the model of --config/--preset)",
    )
    options.add_runs_option(p, 100, "runs (confirmation set with --select)")
    options.add_seed_option(
        p,
        3_000_000,
        help="study seed of the runs (held out: training uses small seeds, checkpoint "
        "selection 1,000,000 and 2,000,000)",
    )
    options.add_scenario_options(p, doe=True)
    p.add_argument(
        "--compare-fixed",
        type=float,
        default=None,
        metavar="CLOSE_TIME_S",
        help="also evaluate this fixed close time (s) on the same runs; print the paired test",
    )
    p.add_argument(
        "--select",
        action="store_true",
        help="first select the best checkpoint of RUN_DIR by P[success] on --n-eval DoE "
        "runs and confirm it on --n fresh runs (writes RUN_DIR/best_model.safetensors); over "
        "the DoE that confirmation (seed 2,000,000) is the estimate printed, and --compare-fixed "
        "runs on its runs (--seed is then not used)",
    )
    p.add_argument(
        "--controls",
        action="store_true",
        help="also evaluate the policy's two state-blind controls on the same runs (a close "
        "time drawn per run from its own close times, and their median as a fixed time) and "
        "print the paired tests (on by default with --select)",
    )
    options.add_runs_option(p, 50, "runs per checkpoint for --select", option="--n-eval")
    p.add_argument(
        "--from-step",
        type=int,
        default=0,
        metavar="STEPS",
        help="with --select, only the checkpoints at or after this many environment steps "
        "are candidates; earlier ones are not simulated (0: every checkpoint)",
    )
    p.add_argument(
        "--actions",
        choices=POLICY_ACTIONS,
        default="deterministic",
        help="deterministic: the policy's most probable action; stochastic: actions sampled "
        "as in training with a generator seeded by each run (reproducible on any backend); "
        "median: close at the first decision where the sampled policy would have closed by "
        "then with probability >= 1/2 (the median of its own close time in the run). The "
        "other modes run on the same runs too",
    )
    p.add_argument("--store", type=Path, default=None, help="SQLite result store to use")
    p.add_argument("--json", action="store_true", help="print the estimate(s) as JSON")
    # a learned rule carries no capture model (a policy does): these give it one
    options.add_model_options(p)
    options.add_runner_options(p, default_backend="batch")


#: ``tethernet evaluate``.
COMMAND = options.Command(
    "evaluate",
    help="P[success] of a trained policy (every action mode) or a learned rule over the DoE "
    "or a scenario",
    description=(
        "Estimate the capture success probability of a trained policy as a closing rule, "
        "on the capture model it was trained on and with the seed Table 5 noise. Runs "
        "are common random numbers by (seed, index): --compare-fixed evaluates a fixed "
        "close time on exactly the same runs and prints the paired test; the policy's "
        "other action modes (deterministic / stochastic / median) always run on them too, and "
        "--controls adds its state-blind controls, with Holm-adjusted p-values. Stored in "
        "RUN_DIR/evaluation.sqlite (or --store), so a rerun resumes. A learned closing "
        "rule's .json (python -m studies.learned_rules) is evaluated the same way on the "
        "model of --config/--preset/--no-noise (default: the full model, seed Table 5 noise)."
    ),
    add_arguments=add_arguments,
    run=run,
    keeps_runs=keeps_runs,
)
