"""``python -m studies.decisive``: the decisive comparison's steps after the tables are flown.

1. ``best-fixed``: F*, the grid time with the most successes on the training table (ties:
   lower mean CQI, then the earlier time; protocol §4), printed as its ``[[rules]]`` entry;
2. ``select-ppo``: PPO_seed's and PPO_rel's checkpoint and action mode, read from the selection
   table's stores, and whether another training block is due (protocol §4);
3. ``assemble``: the protocol's rules file written from those choices (F*, F_BO, the learned
   rules and L*, the PPO picks) and frozen; or, by hand,
   ``freeze``: every rule of the rules file built, its id and file hashes written to the
   manifest (before the first held-out flight, protocol §3);
4. ``controls``: PPO_seed's state-blind controls (protocol §4) made from its held-out close
   times, written as a rules file for a second, blind pass over the held-out flights;
5. ``report``: the protocol's analyses of the held-out flights, read from their stores (and
   the contact-robustness flights'), into ``summary.json``, ``report.md``, ``report.html``.

Examples::

    python -m studies.decisive best-fixed docs/results/flights --seed 32000 --n 200
    python -m studies.decisive select-ppo docs/results/selection
    python -m studies.decisive assemble docs/results/decisive/rules.toml \\
        --training docs/results/flights --learned docs/results/learned \\
        --selection docs/results/selection
    python -m studies.decisive freeze docs/results/decisive/rules.toml --l-star L_bi
    python -m studies.decisive controls docs/results/decisive/frozen.json \\
        --held-out docs/results/decisive/held-out
    python -m studies.decisive report docs/results/decisive/frozen.json \\
        --held-out docs/results/decisive/held-out \\
        --contact bouncy=docs/results/decisive/contact-bouncy \\
        --contact mujoco-default=docs/results/decisive/contact-mujoco-default \\
        --out docs/results/decisive
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from studies.cli.options import StudyHelpFormatter, add_model_options
from studies.decisive.primary import (
    GRID_S,
    HELD_OUT_SEED,
    N_HELD_OUT,
    SELECTION_SEED,
    TRAINING_SEED,
)

if TYPE_CHECKING:
    from studies.decisive.frozen import FrozenRules

#: Contact-robustness flights per contact model (protocol §7).
N_CONTACT = 150


def _folder(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is not a folder of block stores")
    return path


def _contact(text: str) -> tuple[str, Path]:
    from capture.config import contact_preset

    name, sep, folder = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--contact {text!r}: expected PRESET=FOLDER")
    try:
        contact_preset(name)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"--contact {text!r}: {err}") from None
    return name, _folder(folder)


def _add_table_options(p: argparse.ArgumentParser) -> None:
    """The grid and the capture model a table was flown with (the protocol's by default; for
    the contact models, the base their contact preset replaces)."""
    for flag, default, text in (
        ("--grid-start-s", GRID_S[0], "the table's first grid time, s"),
        ("--grid-stop-s", GRID_S[-1], "its last grid time, s"),
        ("--grid-step-s", 1.0, "its grid spacing, s"),
    ):
        p.add_argument(flag, type=float, default=default, help=text)
    add_model_options(p)


def _grid(args: argparse.Namespace) -> list[float]:
    from studies.cli.flights import grid

    return grid(args.grid_start_s, args.grid_stop_s, args.grid_step_s)


def _step(
    sub: argparse._SubParsersAction[argparse.ArgumentParser], name: str, text: str
) -> argparse.ArgumentParser:
    """One step's subcommand: ``text`` both in the list of steps and atop its ``--help``."""
    return sub.add_parser(name, help=text, description=text, formatter_class=StudyHelpFormatter)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m studies.decisive",
        description="The decisive comparison (docs/results/decisive/protocol.md): choose F*, "
        "freeze the rules, and report the held-out analyses (nothing is simulated).",
        formatter_class=StudyHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True)
    best = _step(sub, "best-fixed", "F*: the training table's grid time with the most successes")
    best.add_argument("table", type=_folder, help="the training table's folder of block stores")
    best.add_argument("--seed", type=int, default=TRAINING_SEED, help="the table's study seed")
    best.add_argument("--n", type=int, default=200, help="flights of the table to read")
    _add_table_options(best)
    sel = _step(
        sub, "select-ppo", "the PPO checkpoints and action modes chosen on the selection flights"
    )
    sel.add_argument("table", type=_folder, help="the selection table's folder of block stores")
    sel.add_argument("--rules", type=Path, help="its rules file (default: TABLE/rules.toml)")
    sel.add_argument("--seed", type=int, default=SELECTION_SEED, help="the table's study seed")
    sel.add_argument("--n", type=int, default=200, help="selection flights to read")
    sel.add_argument("--out", type=Path, help="also write the choice as JSON here")
    asm = _step(
        sub,
        "assemble",
        "write the protocol's rules file from the choices on training and selection data, "
        "and freeze it",
    )
    asm.add_argument("out", type=Path, help="the rules file to write (frozen.json beside it)")
    asm.add_argument("--training", type=_folder, required=True, help="training table's folder")
    asm.add_argument("--learned", type=_folder, required=True, help="learned rules' folder")
    asm.add_argument("--selection", type=_folder, required=True, help="selection table's folder")
    asm.add_argument(
        "--selection-rules", type=Path, help="its rules file (default: SELECTION/rules.toml)"
    )
    fr = _step(
        sub, "freeze", "build every rule of a rules file and write its manifest (ids, file hashes)"
    )
    fr.add_argument("rules", type=Path, help="the [[rules]] file (keys F_star, F_BO, PPO_seed, …)")
    fr.add_argument("--l-star", required=True, help="the key chosen as L* (SA, C, L_thr, L_bi)")
    fr.add_argument("--manifest", type=Path, help="where to write it (frozen.json beside rules)")
    ctl = _step(
        sub,
        "controls",
        "PPO_seed's state-blind controls from its held-out close times, as a rules file",
    )
    ctl.add_argument("manifest", type=Path, help="the frozen rules' manifest (frozen.json)")
    ctl.add_argument("--held-out", type=_folder, required=True, help="the held-out table's folder")
    ctl.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="the held-out study seed")
    ctl.add_argument("--n", type=int, default=N_HELD_OUT, help="held-out flights")
    ctl.add_argument("--out", type=Path, help="the rules file (default: controls.toml beside it)")
    add_model_options(ctl)
    rep = _step(sub, "report", "the held-out analyses into summary.json, report.md and report.html")
    rep.add_argument("manifest", type=Path, help="the frozen rules' manifest (frozen.json)")
    rep.add_argument("--held-out", type=_folder, required=True, help="the held-out table's folder")
    rep.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="the held-out study seed")
    rep.add_argument("--n", type=int, default=N_HELD_OUT, help="held-out flights (protocol §6)")
    rep.add_argument(
        "--contact",
        type=_contact,
        action="append",
        default=[],
        metavar="PRESET=FOLDER",
        help="a contact model's flights (repeatable): preset name and its folder of stores",
    )
    rep.add_argument("--n-contact", type=int, default=N_CONTACT, help="flights per contact model")
    _add_table_options(rep)
    rep.add_argument(
        "--controls",
        type=Path,
        help="the controls' rules file (python -m studies.decisive controls), once they are "
        "flown on the held-out flights: compared as secondary tests",
    )
    rep.add_argument("--n-bootstrap", type=int, default=2000, help="bootstrap resamples")
    rep.add_argument(
        "--out", type=Path, default=Path("docs/results/decisive"), help="output folder"
    )
    rep.add_argument("--no-figures", action="store_true", help="write no figures")
    return p


def _best_fixed(args: argparse.Namespace) -> int:
    from studies.cli.options import load_model
    from studies.decisive.assemble import f_star
    from studies.flight_blocks import stores_in

    config, uncertainty = load_model(args)
    best = f_star(
        stores_in(args.table),
        seed=args.seed,
        n=args.n,
        grid_s=_grid(args),
        config=config,
        uncertainty=uncertainty,
    )
    print(
        f"# F* = {best.close_time_s:g} s: {best.successes} of {best.n} training flights (seed "
        f"{args.seed}); the optimum's bootstrap interval {best.time_interval_s[0]:g}–"
        f"{best.time_interval_s[1]:g} s\n"
        f'[[rules]]\nkey = "F_star"\nkind = "fixed"\nlabel = "F*: DoE-optimal fixed time"\n'
        f"parameters = {{ close_time_s = {best.close_time_s!r} }}"
    )
    return 0


def _select_ppo(args: argparse.Namespace) -> int:
    from studies.decisive.selection import block_decision, choose, read_policy_points
    from studies.flight_blocks import stores_in
    from studies.outputs import dumps, write_text

    rules = args.rules or args.table / "rules.toml"
    points = read_policy_points(rules, stores_in(args.table), seed=args.seed, n=args.n)
    out: dict[str, object] = {"seed": args.seed, "n": args.n, "rules_file": str(rules)}
    for objective, name in (("seed", "PPO_seed"), ("reliability", "PPO_rel")):
        if not any(p.objective == objective for p in points):
            continue
        best, decision = choose(points, objective), block_decision(points, objective)
        out[name] = {"chosen": best.to_json(), "next_block": decision.to_json()}
        print(
            f"{name}: {best.key} ({best.rule_id}), {best.successes}/{best.n} = {best.p:.3f}, "
            f"mean CQI {best.mean_cqi:.3f}; next block: "
            f"{'train' if decision.train_next else 'stop'} ({decision.reason})"
        )
    out["points"] = [p.to_json() for p in points]
    if args.out is not None:
        write_text(args.out, dumps(out, indent=2) + "\n")
    return 0


def _print_frozen(frozen: FrozenRules, where: str) -> None:
    for r in frozen.rules:
        print(f"{r.key:9s} {r.rule_id}  ({len(r.files)} files)")
    print(f"L* = {frozen.l_star}; {where}")


def _assemble(args: argparse.Namespace) -> int:
    from studies.decisive.assemble import assemble_rules
    from studies.flight_blocks import stores_in

    frozen = assemble_rules(
        args.out,
        training=stores_in(args.training),
        learned=args.learned,
        selection=stores_in(args.selection),
        selection_rules=args.selection_rules or args.selection / "rules.toml",
    )
    _print_frozen(frozen, f"wrote {args.out} and frozen.json beside it")
    return 0


def _controls(args: argparse.Namespace) -> int:
    import math

    from reliability.controls import median_close_time
    from studies.cli.options import load_model
    from studies.decisive.analysis import read_flights
    from studies.decisive.frozen import load_frozen, write_rules_file
    from studies.flight_blocks import stores_in

    config, uncertainty = load_model(args)
    ppo_id = load_frozen(args.manifest).rule_ids()["PPO_seed"]
    ppo = read_flights(
        stores_in(args.held_out),
        {"PPO_seed": ppo_id},
        seed=args.seed,
        n=args.n,
        config=config,
        uncertainty=uncertainty,
        n_bootstrap=0,
    ).estimates["PPO_seed"]
    times = [
        math.nan if r["close_time_s"] is None else float(r["close_time_s"]) for r in ppo.records
    ]
    median_s = median_close_time(times)
    entries = [
        {
            "key": "random_control",
            "kind": "random_close",
            "label": "random state-blind control: a close time drawn per run from PPO_seed's "
            "held-out close times",
            "parameters": {"close_times_s": times, "from_rule_id": ppo_id},
        },
        {
            "key": "median_control",
            "kind": "median_close",
            "label": f"median state-blind control: PPO_seed's median close time, {median_s:g} s",
            "parameters": {"close_time_s": median_s, "from_rule_id": ppo_id},
        },
    ]
    out = args.out or args.manifest.with_name("controls.toml")
    header = (
        f"# PPO_seed's state-blind controls (protocol section 4), from its {args.n} held-out "
        "close times\n# (nan: a flight it never closed), written by `python -m "
        "studies.decisive controls`.\n"
    )
    write_rules_file(out, entries, header)
    closed = sum(not math.isnan(t) for t in times)
    print(f"wrote {out}: {closed} of {len(times)} closing times, median {median_s:g} s")
    return 0


def _freeze(args: argparse.Namespace) -> int:
    from studies.decisive.frozen import freeze

    manifest = args.manifest or args.rules.with_name("frozen.json")
    frozen = freeze(args.rules, manifest, l_star=args.l_star)
    _print_frozen(frozen, f"manifest {manifest}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from capture.config import contact_preset
    from studies.cli.options import load_model
    from studies.compare.provenance import git_state, package_versions
    from studies.decisive.analysis import analyse, read_flights
    from studies.decisive.frozen import load_frozen
    from studies.decisive.report import protocol_commit_utc, write_report
    from studies.flight_blocks import stores_in

    config, uncertainty = load_model(args)
    frozen = load_frozen(args.manifest)
    ids = frozen.rule_ids()
    if args.controls is not None:
        from studies.compare.settings import load_rules_file, settings_rule

        for entry in load_rules_file(args.controls).rules:
            ids[str(entry["key"])] = settings_rule(entry).rule_id
    main = read_flights(
        stores_in(args.held_out),
        ids,
        seed=args.seed,
        n=args.n,
        grid_s=_grid(args),
        config=config,
        uncertainty=uncertainty,
        n_bootstrap=args.n_bootstrap,
    )
    contact = {}
    primary_ids = {k: ids[k] for k in ("L*", "F*", "PPO_seed", "F_BO")}
    for name, folder in args.contact:
        contact[name] = read_flights(
            stores_in(folder),
            primary_ids,
            seed=args.seed,
            n=args.n_contact,
            config=config.replace(contact=contact_preset(name)),
            uncertainty=uncertainty,
            n_bootstrap=args.n_bootstrap,
        )
    result = analyse(main, contact=contact, config=config, n_bootstrap=args.n_bootstrap)
    provenance = {
        "protocol_commit_utc": protocol_commit_utc(),
        "frozen_utc": frozen.frozen_utc,
        "contact_study_created_utc": {k: list(d.created_utc) for k, d in contact.items()},
        "packages": package_versions(),
        "git": dataclasses.asdict(git_state()),
    }
    path = write_report(result, args.out, provenance=provenance, figures=not args.no_figures)
    for t in result.primary:
        print(f"{t.name}: {t.verdict} (Holm p = {t.holm_pvalue:.4g})")
    print(f"wrote {path}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run one step; a user error is one line on stderr and exit status 2."""
    from capture.validation import InputError

    args = _parser().parse_args(argv)
    step = {
        "best-fixed": _best_fixed,
        "select-ppo": _select_ppo,
        "assemble": _assemble,
        "freeze": _freeze,
        "controls": _controls,
        "report": _report,
    }[args.command]
    try:
        return step(args)
    except (InputError, ValueError, OSError) as err:  # UserError is an InputError
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
