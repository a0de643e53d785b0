"""The protocol's rules file, assembled from what chose them (protocol §4), then frozen.

Every rule of §4 is chosen on training or selection data by a step that has already written
its choice down; :func:`assemble_rules` only collects those choices into one ``[[rules]]``
file, so nothing is picked by hand:

- **F\\***: the training table's grid time with the most successes (ties: lower mean CQI, then
  the earlier time; :meth:`reliability.flight_tables.CloseTimeTable.best_fixed_time`);
- **F_BO**: the full reference's nominal-scenario BO close time, :data:`F_BO_S`;
- **SA, C, L_thr, L_bi**: the learned rules trained on the whole training table
  (``LEARNED/rules/<kind>.json``, :mod:`studies.learned_rules`), and L\\* the one its
  ``best_rule.json`` chose on the selection flights;
- **PPO_seed, PPO_rel**: the checkpoint and action mode chosen on the selection table's stores
  (:func:`studies.decisive.selection.choose`), as the selection rules file declares them.

Then :func:`studies.decisive.frozen.freeze` writes ``frozen.json`` and ``primary_rules.toml``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from capture.validation import InputError
from studies.decisive.frozen import FrozenRules, freeze, relative_path, write_rules_file
from studies.decisive.primary import GRID_S, SELECTION_SEED, TRAINING_SEED

if TYPE_CHECKING:
    from capture.config import CaptureConfig
    from capture.uncertainty import UncertaintyModel
    from reliability.flight_tables import BestFixedTime

__all__ = ["F_BO_S", "LEARNED_KEYS", "assemble_rules", "f_star"]

#: F_BO (protocol §4): the full reference's nominal-scenario BO close time (s),
#: ``best_close_time_s`` of ``docs/results/full/baseline/summary.json``.
F_BO_S = 24.15
#: Learned rule kind (:data:`surrogates.learned_rules.KINDS`) -> its protocol key.
LEARNED_KEYS: dict[str, str] = {
    "scenario-aware": "SA",
    "contextual": "C",
    "threshold": "L_thr",
    "lsm": "L_bi",
}


def f_star(
    stores: Sequence[str | Path],
    *,
    seed: int = TRAINING_SEED,
    n: int = 200,
    grid_s: Sequence[float] = GRID_S,
    config: CaptureConfig | None = None,
    uncertainty: UncertaintyModel | None = None,
) -> BestFixedTime:
    r"""F\* (protocol §4): the grid time with the most successes on the training table's
    flights ``0 .. n-1`` (ties: lower mean CQI, then the earlier time), read from its stores,
    with the bootstrap interval of where the optimum lies (seeded by the table's seed, as
    ``tethernet flights`` seeds it)."""
    from studies.decisive.analysis import read_flights

    table = read_flights(
        stores, {}, seed=seed, n=n, grid_s=grid_s, config=config, uncertainty=uncertainty
    ).table
    assert table is not None  # a grid was asked for
    return table.best_fixed_time(seed=seed)


def assemble_rules(
    out: str | Path,
    *,
    training: Sequence[str | Path],
    learned: str | Path,
    selection: Sequence[str | Path],
    selection_rules: str | Path,
    training_seed: int = TRAINING_SEED,
    n_training: int = 200,
    selection_seed: int = SELECTION_SEED,
    n_selection: int = 200,
    grid_s: Sequence[float] = GRID_S,
) -> FrozenRules:
    """Write the protocol's rules file at ``out`` from the choices made on training and
    selection data, and freeze it (``frozen.json`` beside it).

    :param training: the training table's block stores; ``selection`` the selection table's.
    :param learned: the learned rules' folder (``rules/<kind>.json``, ``best_rule.json``).
    :param selection_rules: the rules file the selection table was flown with.
    :raises InputError: when a choice is missing (no learned rule, no L*, no candidate).
    """
    from studies.compare.settings import load_rules_file
    from studies.decisive.selection import choose, read_policy_points

    out = Path(out)
    folder = out.parent
    folder.mkdir(parents=True, exist_ok=True)
    best = f_star(training, seed=training_seed, n=n_training, grid_s=grid_s)
    entries: list[dict[str, object]] = [
        {
            "key": "F_star",
            "kind": "fixed",
            "label": f"F*: most successes on training flights 0-{n_training - 1} of seed "
            f"{training_seed} ({best.successes}/{best.n})",
            "parameters": {"close_time_s": best.close_time_s},
        },
        {
            "key": "F_BO",
            "kind": "fixed",
            "label": "F_BO: the full reference's nominal-scenario BO",
            "parameters": {"close_time_s": F_BO_S},
        },
    ]
    learned = Path(learned)
    for kind, key in LEARNED_KEYS.items():
        path = learned / "rules" / f"{kind}.json"
        if path.is_file():
            entries.append(
                {
                    "key": key,
                    "kind": "learned",
                    "label": f"{key}: the {kind} rule learned from the training flights",
                    "parameters": {"path": relative_path(path, folder)},
                }
            )
    try:
        chosen_kind = json.loads((learned / "best_rule.json").read_text())["chosen"]["kind"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputError(f"{learned / 'best_rule.json'}: no L* chosen there ({err})") from None
    l_star = LEARNED_KEYS.get(str(chosen_kind))
    if l_star is None or not any(e["key"] == l_star for e in entries):
        raise InputError(f"L* = {chosen_kind!r} has no learned rule file in {learned / 'rules'}")
    points = read_policy_points(selection_rules, selection, seed=selection_seed, n=n_selection)
    declared = {str(e["key"]): e for e in load_rules_file(selection_rules).rules}
    for objective, key in (("seed", "PPO_seed"), ("reliability", "PPO_rel")):
        if not any(p.objective == objective for p in points):
            continue
        pick = choose(points, objective)
        params = dict(declared[pick.key]["parameters"])  # type: ignore[arg-type]
        params["path"] = relative_path(str(params["path"]), folder)
        entries.append(
            {
                "key": key,
                "kind": "policy",
                "label": f"{key}: {pick.key} ({pick.successes}/{pick.n} selection flights)",
                "parameters": params,
            }
        )
    header = (
        "# The decisive comparison's rules (protocol section 4), assembled by `python -m "
        "studies.decisive assemble`\n# from the choices made on training and selection data; "
        "frozen in frozen.json beside it.\n"
    )
    write_rules_file(out, entries, header)
    return freeze(out, folder / "frozen.json", l_star=l_star)
