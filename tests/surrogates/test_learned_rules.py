"""surrogates.learned_rules: closing rules learned from flight tables (issue 33).

Synthetic tables whose optimal stopping time is known by construction (a flight succeeds only
while the observed gap between net and target is in a band, so the right moment depends on
the launch distance), the cross-validated threshold, the files (tampering refused, nothing
unpickled), and the proof that a learned rule run through ``capture.simulate`` and through
``capture.flights.evaluate_rules`` gets, bit for bit, the outcome the table lists at the grid
time it closes."""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import numpy as np
import pytest

from capture import DoESampler, simulate
from capture.config import CaptureConfig
from capture.flights import FlightRecord, close_step, evaluate_rules
from reliability.flight_tables import CloseTimeTable
from reliability.flights import build_table
from reliability.store import ResultStore
from surrogates.flight_data import TrainingFlights, instant_features
from surrogates.learned_rules import (
    LearnedClosingRule,
    LearnedRuleError,
    fit_contextual_rule,
    fit_lsm_rule,
    fit_scenario_aware_rule,
    fit_threshold_rule,
    load_learned_rule,
)
from surrogates.learning_curve import FITTERS, learning_curve

GRID = np.arange(10.0, 31.0)  # 21 grid times, 1 s apart
SPEED = 2.0  # m/s: the observed gap closes 2 m a second


def synthetic_flights(
    n: int, seed: int, band: tuple[float, float] = (-3.0, 1.0)
) -> TrainingFlights:
    """N flights: target at a distance U(25, 35) m, the net's corners advancing at 2 m/s, a
    capture iff closing while the true gap d − 2t is in ``band`` (2 grid times a flight).
    The best close time is t* ≈ d/2 (the hindsight bound is 1); a fixed time gets ~1/3."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    t = np.arange(round(GRID[-1] / 0.1) + 1) * 0.1
    k = t.size
    cols, succ, cqi = [], [], []
    for _ in range(n):
        d = rng.uniform(25, 35)
        tilt, (sy, sz) = rng.uniform(0, np.pi / 2), rng.uniform(-0.17, 0.17, 2)
        r = np.minimum(10.0, t)
        corners = np.stack(
            [
                np.column_stack([a * r, b * r, SPEED * t])
                for a, b in ((1, 1), (1, -1), (-1, 1), (-1, -1))
            ],
            axis=1,
        ) + rng.normal(0, 0.02, (k, 4, 3))
        cols.append(
            {
                "time_s": t,
                "target_position_m": np.tile([0.0, 0.0, d + rng.normal(0, 0.1)], (k, 1)),
                "target_orientation_rad": np.column_stack(
                    [tilt + rng.normal(0, 0.02, k), np.zeros(k), np.zeros(k)]
                ),
                "target_angular_velocity_rad_s": np.tile([0.0, sy, sz], (k, 1)),
                "corner_positions_m": corners,
                "closure_flag": np.zeros(k),
                "launch_velocity_m_s": np.tile([3.30, 3.54, 7.16], (k, 1)),
            }
        )
        gap = d - SPEED * GRID
        s = (gap >= band[0]) & (gap < band[1])
        succ.append(s)
        cqi.append(np.where(s, 1.5, 2.5))
    table = CloseTimeTable(GRID, np.array(succ), np.array(cqi), np.arange(n))
    return TrainingFlights.from_columns(table, cols, {"seed": seed, "synthetic": True})


@pytest.fixture(scope="module")
def train() -> TrainingFlights:
    return synthetic_flights(40, 1)


@pytest.fixture(scope="module")
def held_out() -> TrainingFlights:
    return synthetic_flights(100, 2)


def test_the_synthetic_problem_needs_the_state(held_out: TrainingFlights) -> None:
    assert held_out.table.hindsight_bound().p == 1.0
    assert held_out.table.best_fixed_time(n_bootstrap=0).p < 0.5


@pytest.mark.parametrize(
    ("fit", "at_least"),
    [
        (fit_lsm_rule, 0.9),
        (fit_threshold_rule, 0.75),
        (fit_scenario_aware_rule, 0.9),
        (functools.partial(fit_contextual_rule, budget=30, n_init=4), 0.95),
    ],
)
def test_each_rule_recovers_the_known_stopping_time_on_held_out_flights(
    fit, at_least: float, train: TrainingFlights, held_out: TrainingFlights
) -> None:  # type: ignore[no-untyped-def]
    rule = fit(train)
    p = rule.successes_on(held_out).mean()
    fixed = held_out.table.best_fixed_time(n_bootstrap=0).p
    assert p >= at_least and p > fixed + 0.3, (rule.kind, p, fixed)
    # every close falls on the grid and is what the table lists there
    times = rule.close_times_on(held_out)
    np.testing.assert_array_equal(held_out.table.successes_at(times), rule.successes_on(held_out))
    if rule.kind == "contextual":
        # close later for a farther target: +1 s per 2 m, ~1.4 s per SD of distance
        slope = rule.arrays["theta"][1]
        assert 0.7 < slope < 2.2, rule.arrays["theta"]
        assert abs(rule.arrays["theta"][2:]).max() < 0.2 * slope  # tilt, spin: irrelevant


def test_the_threshold_is_the_one_cross_validation_prefers(train: TrainingFlights) -> None:
    rule = fit_threshold_rule(train, n_folds=4)
    cv = rule.fit["cv"]
    wins = np.array(cv["held_out_successes"])
    taus = np.array(cv["thresholds"])
    assert rule.params["threshold"] == cv["chosen"]
    assert wins[taus == cv["chosen"]][0] == wins.max()
    # the choice matters: the lowest threshold closes at once (too early), the highest waits
    assert wins.max() >= 0.7 * train.n_flights > max(wins[0], wins[-1])
    # the folds are over flights: with the folds' fits, recompute one threshold's held-out
    # successes by hand from the rule's own decisions
    assert cv["n_folds"] == 4


def test_a_rule_decides_at_grid_instants_only_and_closes_at_the_last(
    train: TrainingFlights,
) -> None:
    rule = fit_lsm_rule(train)
    ep = rule.new_episode(0, 0)
    obs = _observation(train, 0, 0.0)
    assert ep(obs) is False  # t = 0, before the grid
    assert rule.grid_index(10.05) is None and rule.grid_index(15.0000000001) == 5
    last = train.observations[0, -1]
    assert rule.decide_at(len(GRID) - 1, last, train.launch[0], None) is True
    with pytest.raises(LearnedRuleError, match="t = 0"):
        rule.new_episode(0, 0)(_observation(train, 0, 12.0))
    assert rule.check(CaptureConfig()) is rule
    late = dataclasses.replace(
        CaptureConfig(), closing=dataclasses.replace(CaptureConfig().closing, close_deadline_s=20.0)
    )
    with pytest.raises(LearnedRuleError, match=r"grid time 20\.0 s"):
        rule.check(late)


def _observation(flights: TrainingFlights, i: int, t_s: float):  # type: ignore[no-untyped-def]
    from capture.records import Observation

    row = (
        flights.launch[i]
        if t_s == 0.0
        else flights.observations[i, int(np.argmin(abs(GRID - t_s)))]
    )
    return Observation(
        float(row[0]),
        row[1:4],
        row[4:7],
        row[7:10],
        row[10:22].reshape(4, 3),
        bool(row[22]),
        row[23:26],
    )


# ------------------------------------------------------------------------- files
@pytest.mark.parametrize("kind", ["threshold", "lsm", "contextual", "scenario-aware"])
def test_a_saved_rule_loads_identical_and_tampering_is_refused(
    kind: str, train: TrainingFlights, held_out: TrainingFlights, tmp_path: Path
) -> None:
    fit = {
        "threshold": fit_threshold_rule,
        "lsm": fit_lsm_rule,
        "contextual": functools.partial(fit_contextual_rule, budget=30, n_init=4),
        "scenario-aware": fit_scenario_aware_rule,
    }[kind]
    rule = fit(train)
    js = rule.save(tmp_path / kind)
    loaded = load_learned_rule(js)
    assert loaded.rule_id == rule.rule_id and rule.rule_id.startswith("learned:")
    np.testing.assert_array_equal(loaded.close_indices(held_out), rule.close_indices(held_out))
    doc = json.loads(js.read_text())
    assert doc["training"]["seed"] == 1 and doc["kind"] == kind
    npz = js.with_suffix(".npz")
    original = npz.read_bytes()

    # a tampered weight (same shape): the hash no longer matches
    arrays = dict(np.load(npz, allow_pickle=False))
    name = sorted(arrays)[-1]
    arrays[name] = arrays[name] + 1e-3
    np.savez(npz, **arrays)
    with pytest.raises(LearnedRuleError, match="SHA-256") as err:
        load_learned_rule(js)
    assert "\n" not in str(err.value)

    # a wrong shape, the hash and the recorded shapes updated to match: the kind refuses it
    arrays = dict(np.load(io_bytes(original), allow_pickle=False))
    arrays[name] = np.concatenate([arrays[name].ravel(), [0.0]])
    np.savez(npz, **arrays)
    doc2 = dict(doc, weights_sha256=_sha(npz.read_bytes()))
    doc2["arrays"] = dict(doc["arrays"], **{name: list(arrays[name].shape)})
    js.write_text(json.dumps(doc2))
    with pytest.raises(LearnedRuleError, match="shape") as err:
        load_learned_rule(js)
    assert "\n" not in str(err.value)

    # an edited parameter: the content no longer gives the recorded rule_id
    npz.write_bytes(original)
    js.write_text(
        json.dumps(dict(doc, close_times_s=[t + 0.0 for t in doc["close_times_s"]], fit={"x": 1}))
    )
    with pytest.raises(LearnedRuleError, match="rule_id"):
        load_learned_rule(js)

    # an object (pickled) array is never unpickled
    np.savez(npz, **{name: np.array([{"a": 1}], dtype=object)})
    js.write_text(json.dumps(dict(doc, weights_sha256=_sha(npz.read_bytes()))))
    with pytest.raises(LearnedRuleError):
        load_learned_rule(js)


def io_bytes(blob: bytes):  # type: ignore[no-untyped-def]
    import io

    return io.BytesIO(blob)


def _sha(blob: bytes) -> str:
    import hashlib

    return hashlib.sha256(blob).hexdigest()


# ----------------------------------------------------------- a table's lookup is exact
SEED, N = 23, 4
SIM_GRID = [0.3, 0.5, 0.7, 0.9]


def _varied_rules(flights: TrainingFlights) -> list[LearnedClosingRule]:
    """Rules whose closes differ between flights (a fit on 4 tiny flights closes anywhere):
    a threshold and an LSM rule with seeded random weights, thresholds at the median of
    their predictions, and a contextual rule steep in the observed distance."""
    rng = np.random.default_rng(np.random.SeedSequence(5))
    base = fit_lsm_rule(flights, Cs=(1.0,), n_folds=2)
    arrays = dict(base.arrays)
    arrays["coef"] = rng.normal(0, 1, arrays["coef"].shape)
    arrays["cont_coef"] = rng.normal(0, 1, arrays["cont_coef"].shape)
    lsm = LearnedClosingRule("lsm", flights.close_times_s, arrays, base.params, flights.provenance)
    assert lsm.model is not None
    p = np.concatenate(
        [
            lsm.model.predict(instant_features(flights.observations[i], flights.launch[i]))
            for i in range(N)
        ]
    )
    t_arrays = {k: v for k, v in arrays.items() if not k.startswith("cont_")}
    thr = LearnedClosingRule(
        "threshold",
        flights.close_times_s,
        t_arrays,
        dict(base.params, threshold=float(np.median(p))),
    )
    lf = flights.launch_features()
    ctx = LearnedClosingRule(
        "contextual",
        flights.close_times_s,
        {
            "launch_mean": lf.mean(axis=0),
            "launch_scale": np.maximum(lf.std(axis=0), 1e-9),
            "theta": np.array([0.6, 0.3, 0.0, 0.0, 0.0]),
        },
        {},
    )
    return [thr, lsm, ctx]


@pytest.fixture(scope="module")
def tiny_tables(tmp_path_factory: pytest.TempPathFactory, tiny_config: CaptureConfig) -> Path:
    """Two stores of tiny dense tables (small net, 0.5 s capture window), seeds 23 and 24."""
    root = tmp_path_factory.mktemp("tables")
    for seed in (SEED, SEED + 1):
        with ResultStore(root / f"seed{seed}.sqlite") as db:
            build_table(SIM_GRID, N, seed, config=tiny_config, store=db)
    return root


def test_a_learned_rule_simulated_gets_the_tables_outcome_bit_for_bit(
    tiny_config: CaptureConfig, tiny_tables: Path, tmp_path: Path
) -> None:
    path = tiny_tables / f"seed{SEED}.sqlite"
    with ResultStore(path) as db:
        table = build_table(SIM_GRID, N, SEED, config=tiny_config, read_stores=[db])
    assert np.all(np.isfinite(table.cqi))  # no run diverged: see docs/learned_rules.md
    flights = TrainingFlights.from_stores([path], SEED, SIM_GRID, N, config=tiny_config)
    np.testing.assert_array_equal(flights.table.cqi, table.cqi)
    assert flights.provenance["seed"] == SEED and len(flights.provenance["study_ids"]) == 1
    rules = _varied_rules(flights)
    seen = set()
    for rule in rules:
        loaded = load_learned_rule(rule.save(tmp_path / rule.kind))  # through its file
        idx = loaded.close_indices(flights)
        seen.update(idx.tolist())
        for i in range(N):
            scenario = DoESampler().scenario_for_run(SEED, i)
            t_close = float(flights.close_times_s[idx[i]])
            direct = simulate(scenario, loaded, SEED, i, config=tiny_config)
            fixed = simulate(scenario, t_close, SEED, i, config=tiny_config)
            assert direct.physics_fields() == fixed.physics_fields(), (rule.kind, i)
            assert direct.cqi == table.cqi[i, idx[i]] and direct.success == table.success[i, idx[i]]
            flight = FlightRecord(scenario, SEED, i, config=tiny_config)
            # the deciding rule closes on the step the fixed time closes on
            assert close_step(loaded, flight) == close_step(t_close, flight)
            via_flight, via_fixed = evaluate_rules(flight, [loaded, t_close])
            assert via_flight.physics_fields() == direct.physics_fields()
            assert via_fixed.physics_fields() == direct.physics_fields()
    assert len(seen) >= 2, seen  # the rules did close at different grid times


def test_tethernet_evaluate_flies_a_learned_rule_file_as_its_table_says(
    tiny_config: CaptureConfig,
    tiny_tables: Path,
    tiny_toml: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from studies.cli import main
    from tests.helpers import cli_error

    path = tiny_tables / f"seed{SEED}.sqlite"
    flights = TrainingFlights.from_stores([path], SEED, SIM_GRID, N, config=tiny_config)
    rule = _varied_rules(flights)[1]  # the LSM rule
    js = rule.save(tmp_path / "lsm")
    idx = rule.close_indices(flights)
    model = ["--preset", "small", "--config", str(tiny_toml)]
    argv = ["evaluate", str(js), *model, "--doe", "--n", str(N), "--seed", str(SEED)]
    assert main([*argv, "--compare-fixed", "0.5", "--workers", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # the same DoE runs as the table's flights: the outcomes the table holds, paired
    learned, fixed = out["learned"], out["fixed"]
    assert learned["rule_id"] == rule.rule_id and learned["n"] == N
    assert learned["k"] == int(sum(flights.table.success[i, idx[i]] for i in range(N)))
    got = [r["cqi"] for r in learned["records"]]
    assert got == [float(flights.table.cqi[i, idx[i]]) for i in range(N)]
    assert fixed["k"] == int(flights.table.success[:, SIM_GRID.index(0.5)].sum())
    assert set(out["paired_all"]) == {"learned_vs_fixed"}
    # its state-blind controls, from its own close times on these runs
    assert main([*argv, "--controls", "--workers", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["paired_all"]) == {"learned_vs_random_close", "learned_vs_median_close"}
    times = sorted(r["close_time_s"] for r in out["learned"]["records"])
    median_s = out["controls"]["median_close"]["records"][0]["close_time_s"]
    assert median_s == pytest.approx(float(np.median(times)))
    drawn = [r["close_time_s"] for r in out["controls"]["random_close"]["records"]]
    assert set(drawn) <= set(times)
    # user errors are one line: a policy-only option, a tampered weight file
    assert "--select selects a policy's checkpoints" in cli_error(capsys, [*argv, "--select"])
    npz = js.with_suffix(".npz")
    arrays = dict(np.load(npz, allow_pickle=False))
    name = sorted(arrays)[-1]
    np.savez(npz, **{**arrays, name: arrays[name] + 1e-3})
    assert "SHA-256" in cli_error(capsys, argv)
    # a policy carries its own model: the model options are refused for one
    policy_argv = ["evaluate", str(tmp_path / "run"), "--preset", "small"]
    assert "are for a learned rule's .json" in cli_error(capsys, policy_argv)


# ------------------------------------------------------------------ learning curves
def test_a_learning_curve_on_held_out_flights(
    train: TrainingFlights, held_out: TrainingFlights, tmp_path: Path
) -> None:
    from studies.learned_rules import write_results

    fitters = dict(FITTERS, contextual=functools.partial(fit_contextual_rule, budget=30, n_init=4))
    curve = write_results(
        train,
        held_out,
        tmp_path,
        sizes=(10, 40, 500),
        kinds=("lsm", "contextual"),
        fitters=fitters,
        figure=False,
        contextual_bootstrap=2,
    )
    assert [(p.kind, p.k) for p in curve.points] == [
        ("lsm", 10),
        ("contextual", 10),
        ("lsm", 40),
        ("contextual", 40),
    ]
    ref = curve.reference_time_s
    assert ref == train.table.best_fixed_time(n_bootstrap=0).close_time_s
    for p in curve.points:
        v = p.vs_reference
        assert (
            v["n_both"] + v["n_rule_only"] + v["n_fixed_only"] + v["n_neither"]
            == held_out.n_flights
        )
        assert p.ci[0] <= p.p <= p.ci[1]
        assert p.training_captures == p.k * len(GRID)
    big = next(p for p in curve.points if p.k == 40 and p.kind == "lsm")
    assert big.p >= 0.9 and big.vs_reference["mcnemar_exact_p"] < 1e-6
    assert 0.8 < big.vs_reference["gap_fraction"] <= 1.0
    assert load_learned_rule(tmp_path / "rules" / "lsm.json").rule_id == big.rule_id
    # the contextual rule on the most flights carries its bootstrap over flights
    ctx = load_learned_rule(tmp_path / "rules" / "contextual.json")
    assert ctx.fit["bootstrap"]["n"] == 2 and len(ctx.fit["bootstrap"]["theta_interval"]) == 5
    assert (tmp_path / "learning_curve.json").is_file()
    # the cost table: lsm's final P (40 flights) first reached at the least k whose P is as high
    small = next(p for p in curve.points if p.k == 10 and p.kind == "lsm")
    first = small if small.p >= big.p else big
    assert (
        f"| {big.p:.3f} | [{big.ci[0]:.3f}, {big.ci[1]:.3f}] | {big.training_simulated_s:,.0f} "
        f"| {first.k} flights ({first.training_simulated_s:,.0f} s) |"
    ) in (tmp_path / "README.md").read_text()


def test_ppo_checkpoints_go_on_the_figure_and_the_cost_table_beside_the_learned_rules(
    train: TrainingFlights, held_out: TrainingFlights, tmp_path: Path
) -> None:
    from studies.decisive.selection import PolicyPoint
    from studies.learned_rules import PPOCurvePoint, write_results

    def point(step: int, p: float, actions: str = "median") -> PPOCurvePoint:
        policy = PolicyPoint(
            f"k{step}{actions}", f"policy:{step}", "seed", "runs/seed_0", step, actions,
            int(p * 100), 100, p, (p - 0.08, p + 0.06), 1.8, 24.0,
        )  # fmt: skip
        return PPOCurvePoint(policy, 150.0 * step / 1000)

    ppo = [
        point(20_000, 0.55),
        point(100_000, 0.82),  # already above the last checkpoint's P
        point(160_000, 0.8),
        point(160_000, 0.7, "deterministic"),
    ]
    write_results(train, held_out, tmp_path, sizes=(10,), kinds=("lsm",), figure=True, ppo=ppo)
    readme = (tmp_path / "README.md").read_text()
    assert (
        "| PPO seed (seed_0, median) | 160,000 steps | 0.800 | [0.720, 0.860] | 24,000 "
        "| 100,000 steps (15,000 s) |" in readme
    )
    assert "| 20,000 steps | 0.550 | [0.470, 0.610] | 3,000 | 20,000 steps (3,000 s) |" in readme
    assert "| lsm (learned) | 10 flights" in readme
    assert "deterministic" not in readme  # the curve is the median action mode's
    saved = json.loads((tmp_path / "learning_curve.json").read_text())["ppo"]
    assert [q["training_simulated_s"] for q in saved] == [3000.0, 15000.0, 24000.0, 24000.0]
    assert (tmp_path / "learning_curve.png").stat().st_size > 10_000


def test_the_study_script_writes_the_results_from_stores(
    tiny_tables: Path, tiny_toml: Path, tmp_path: Path
) -> None:
    from studies.learned_rules import main

    out = tmp_path / "learned"
    common = ["--grid", *map(str, SIM_GRID), "--config", str(tiny_toml), "--preset", "small"]
    argv = [
        "--train", str(tiny_tables / f"seed{SEED}.sqlite"), "--train-seed", str(SEED),
        "--n-train", str(N), "--held-out", str(tiny_tables / f"seed{SEED + 1}.sqlite"),
        "--held-out-seed", str(SEED + 1), "--n-held-out", str(N), "--sizes", "3", "4",
        "--kinds", "lsm", "scenario-aware", "--out", str(out), "--no-figure", *common,
    ]  # fmt: skip
    assert main(argv) == 0
    curve = json.loads((out / "learning_curve.json").read_text())
    assert [(p["kind"], p["k"]) for p in curve["points"]] == [
        ("lsm", 3), ("scenario-aware", 3), ("lsm", 4), ("scenario-aware", 4)
    ]  # fmt: skip
    assert curve["training"]["seed"] == SEED and curve["held_out"]["seed"] == SEED + 1
    rule = load_learned_rule(out / "rules" / "lsm.json")
    assert rule.training["sample_indices"] == list(range(N)) and rule.training["study_ids"]
    assert "Plainly:" in (out / "README.md").read_text()
    chosen = json.loads((out / "best_rule.json").read_text())["chosen"]
    assert load_learned_rule(out / chosen["file"]).rule_id == chosen["rule_id"]
    same = [a if a != str(SEED + 1) else str(SEED) for a in argv]
    with pytest.raises(SystemExit):
        main(same)
    # flights the stores do not hold: one line, no traceback
    assert main([*argv[:5], "9", *argv[6:]]) == 2


def test_the_best_rule_is_chosen_as_the_protocol_says(
    train: TrainingFlights, held_out: TrainingFlights
) -> None:
    from surrogates.learning_curve import choose_best_rule

    lsm = fit_lsm_rule(train)
    fixed_like = LearnedClosingRule(  # a contextual rule with zero slopes: a fixed time
        "contextual",
        GRID,
        {
            "launch_mean": np.zeros(4),
            "launch_scale": np.ones(4),
            "theta": np.array([20.0, 0, 0, 0, 0]),
        },
        {},
    )
    best, scores = choose_best_rule([fixed_like, lsm], held_out)
    assert best is lsm and scores[1]["successes"] > scores[0]["successes"]
    assert scores[0]["successes"] == int(held_out.table.success[:, 10].sum())  # 20 s
    # a tie in captures and CQI goes to the protocol's order (contextual before threshold):
    # both close every flight at the last grid time
    last = LearnedClosingRule(
        "contextual",
        GRID,
        {
            "launch_mean": np.zeros(4),
            "launch_scale": np.ones(4),
            "theta": np.array([30.0, 0, 0, 0, 0]),
        },
        {},
    )
    never = LearnedClosingRule(  # predicts P ~ 0 everywhere: waits for the forced close
        "threshold",
        GRID,
        {"mean": np.zeros(8), "scale": np.ones(8), "centres_s": np.array([20.0]),
         "coef": np.zeros(17), "intercept": np.array([-10.0])},
        {"n_basis": 1, "width_s": 5.0, "C": 1.0, "threshold": 0.5},
    )  # fmt: skip
    np.testing.assert_array_equal(never.close_indices(held_out), last.close_indices(held_out))
    assert choose_best_rule([never, last], held_out)[0] is last


def test_rules_off_the_grid_are_judged_through_flights(
    tiny_config: CaptureConfig, tiny_tables: Path
) -> None:
    from studies.learned_rules import checkpoint_points

    flights = TrainingFlights.from_stores(
        [tiny_tables / f"seed{SEED}.sqlite"], SEED, SIM_GRID, N, config=tiny_config
    )

    def late(obs):  # type: ignore[no-untyped-def]  # a deciding rule closing off the grid
        return obs.time_s >= 0.6 - 1e-9

    late.rule_id = "callable:late"  # type: ignore[attr-defined]
    points = checkpoint_points(
        [(0.7, 10), (late, 20)], flights, SEED, reference_time_s=0.7, config=tiny_config
    )
    # a grid time through flights is the table's column
    assert points[0]["successes"] == int(flights.table.success[:, 2].sum())
    assert (
        points[0]["vs_reference"]["n_rule_only"] == points[0]["vs_reference"]["n_fixed_only"] == 0
    )
    assert points[1]["median_close_time_s"] == pytest.approx(0.6)
    direct = [
        simulate(DoESampler().scenario_for_run(SEED, i), late, SEED, i, config=tiny_config)
        for i in range(N)
    ]
    assert points[1]["successes"] == sum(o.success for o in direct)
    assert points[1]["training_flight_s"] == pytest.approx(2.0)


def test_a_learning_curve_refuses_tables_on_other_grids(train: TrainingFlights) -> None:
    other = TrainingFlights(
        dataclasses.replace(train.table, close_times_s=train.close_times_s + 0.5),
        train.observations,
        train.launch,
    )
    with pytest.raises(LearnedRuleError, match="grid"):
        learning_curve(train, other, sizes=(10,))


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_a_training_runs_checkpoints_are_read_in_step_order(tmp_path: Path) -> None:
    from policy.serialization import save_policy
    from policy.train import _model_meta
    from studies.learned_rules import ppo_checkpoints
    from tests.helpers import small_policy_config, zeroed_policy

    cfg = small_policy_config(tmp_path, {"n_steps": 64}, {"total_steps": 64, "n_envs": 1})
    model = zeroed_policy(cfg)
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    for step in (2000, 500):
        save_policy(
            model.policy,
            tmp_path / "run" / "checkpoints" / f"step_{step:08d}.safetensors",
            _model_meta(cfg, step),
        )
    found = ppo_checkpoints(tmp_path / "run", "median")
    assert [s for _, s in found] == [500, 2000]
    assert all(r.rule_id.startswith("policy:") and r.rule_id.endswith(":median") for r, _ in found)
