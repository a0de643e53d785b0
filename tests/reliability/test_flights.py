"""reliability.flights: dense close-time tables from counterfactual flights, stored as they
go, resumable, the same on any worker count, and read by the ordinary estimate."""

from __future__ import annotations

import numpy as np
import pytest

import capture.sim
import reliability.flights as flights_module
from capture import DoESampler, simulate
from capture.config import CaptureConfig
from capture.flights import FlightRecord
from capture.records import ClosingRule, Observation
from capture.validation import InputError
from reliability import MonteCarlo, estimate
from reliability.controls import EmpiricalCloseTimeRule
from reliability.flights import build_table, unpack_observations
from reliability.rules import Rule, make_rule
from reliability.store import ResultStore

SEED, N = 21, 3
GRID = [0.5, 1.0, 1.5]


def test_a_table_is_the_fixed_times_simulated_and_resumes(
    tmp_path, small_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "table.sqlite"
    with ResultStore(path) as db:
        table = build_table(GRID, N, SEED, config=small_config, store=db)
    assert table.success.shape == (N, len(GRID))
    scenario = DoESampler().scenario_for_run(SEED, 1)
    direct = simulate(scenario, 1.0, SEED, 1, config=small_config)
    assert table.cqi[1, 1] == direct.cqi and table.success[1, 1] == direct.success

    # the observations stored are the flight's, at every instant up to the last grid time
    with ResultStore(path) as db:
        sid = db.studies()[0]["study_id"]
        obs = unpack_observations(db.flight(sid, 1) or b"")
    assert obs["time_s"] == pytest.approx(np.arange(16) * 0.1)
    flight = FlightRecord(scenario, SEED, 1, config=small_config)
    recorded = flight.observation(7)
    assert recorded is not None
    np.testing.assert_array_equal(obs["corner_positions_m"][7], recorded.corner_positions_m)

    # resumed: nothing is flown again, the same table comes back
    def no_flight(*args: object, **kwargs: object) -> None:
        raise AssertionError("a stored flight was flown again")

    monkeypatch.setattr(flights_module, "fly", no_flight)
    with ResultStore(path) as db:
        again = build_table(GRID, N, SEED, config=small_config, store=db)
    np.testing.assert_array_equal(again.cqi, table.cqi)

    # the ordinary estimate of a fixed time reads the same runs (same study), simulating none
    monkeypatch.setattr(capture.sim, "simulate_recorded", no_flight)
    est = estimate(1.5, DoESampler(), N, SEED, mc=MonteCarlo(config=small_config, store=path))
    assert [r["cqi"] for r in est.records] == table.cqi[:, 2].tolist()


def test_a_table_built_in_blocks_is_the_table_built_at_once(
    tmp_path, small_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    from capture.validation import InputError

    grid = GRID[:2]
    whole = build_table(grid, N, SEED, config=small_config)
    with ResultStore(tmp_path / "a.sqlite") as first:
        build_table(grid, 2, SEED, config=small_config, store=first)
    with ResultStore(tmp_path / "b.sqlite") as second:
        block = build_table(grid, 1, SEED, start=2, config=small_config, store=second)
    assert block.sample_indices.tolist() == [2]
    np.testing.assert_array_equal(block.cqi, whole.cqi[2:])

    def no_flight(*args: object, **kwargs: object) -> None:
        raise AssertionError("a flight stored in a block was flown again")

    monkeypatch.setattr(flights_module, "fly", no_flight)
    readers = [ResultStore(tmp_path / "a.sqlite"), ResultStore(tmp_path / "b.sqlite")]
    joined = build_table(grid, N, SEED, config=small_config, read_stores=readers)
    np.testing.assert_array_equal(joined.cqi, whole.cqi)
    np.testing.assert_array_equal(joined.sample_indices, whole.sample_indices)
    # a table the blocks do not cover, with nowhere to write, is refused before any flight
    with pytest.raises(InputError, match="lack outcomes in the stores read"):
        build_table(grid, N + 1, SEED, config=small_config, read_stores=readers)
    # reading writes nothing: a store without the study stays without it
    with ResultStore(tmp_path / "empty.sqlite") as empty:
        build_table(grid, N, SEED, config=small_config, read_stores=[*readers, empty])
        assert empty.studies() == []
    for db in readers:
        db.close()


@pytest.mark.slow  # two loky worker processes
def test_the_same_table_on_two_workers(small_config: CaptureConfig) -> None:
    serial = build_table(GRID[:2], 2, SEED, config=small_config)
    parallel = build_table(GRID[:2], 2, SEED, config=small_config, n_workers=2)
    np.testing.assert_array_equal(serial.cqi, parallel.cqi)
    np.testing.assert_array_equal(serial.sample_indices, parallel.sample_indices)


def test_bad_grids_are_refused(small_config: CaptureConfig) -> None:
    from capture.validation import InputError

    with pytest.raises(InputError, match="outside the allowed range"):
        build_table([1.0, 99.0], 1, 0, config=small_config)
    with pytest.raises(InputError, match="increasing"):
        build_table([1.0, 0.5], 1, 0, config=small_config)
    with pytest.raises(InputError, match="stored flight observations"):
        unpack_observations(b"not an npz")


def test_the_flights_command(tmp_path, tiny_toml, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    from studies.cli import main
    from tests.helpers import cli_error

    store = tmp_path / "t.sqlite"
    argv = ["flights", "--preset", "small", "--config", str(tiny_toml), "--store", str(store)]
    argv += ["--n", "2", "--seed", "4", "--grid-start-s", "0.2", "--grid-stop-s", "0.4"]
    argv += ["--grid-step-s", "0.1", "--summary", str(tmp_path / "s.json")]
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_flights"] == 2 and out["close_times_s"] == [0.2, 0.3, 0.4]
    assert len(out["success_curve"]) == 3 and "hindsight_bound" in out
    assert (
        json.loads((tmp_path / "s.json").read_text())["best_fixed_time"] == out["best_fixed_time"]
    )
    assert main(argv) == 0  # resumed from the store: text report
    assert "hindsight bound" in capsys.readouterr().out
    # a second block (run 2) in its own store, then the whole table read across both
    block = [str(tmp_path / "u.sqlite") if a == str(store) else a for a in argv]
    assert main([*block, "--start", "2", "--n", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_flights"] == 1
    assert main([*block, "--n", "3", "--read-store", str(store), "--json"]) == 0
    joined = json.loads(capsys.readouterr().out)
    assert joined["n_flights"] == 3 and joined["first_run"] == 0
    assert "--read-store" in cli_error(capsys, [*argv, "--read-store", str(tmp_path / "no")])
    assert "--grid-step-s" in cli_error(capsys, [*argv[:-2], "--grid-step-s", "0"])
    assert "--grid-stop-s" in cli_error(capsys, [*argv, "--grid-stop-s", "0.1"])
    # the figures, from the stored table (nothing flown again)
    figures = tmp_path / "figures"
    assert main([*argv, "--figures", str(figures), "--mark-s", "0.35", "--json"]) == 0
    capsys.readouterr()
    for name in ("success_curve.png", "windows.png"):
        assert (figures / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "--mark-s" in cli_error(capsys, [*argv, "--mark-s", "nan"])
    assert "--figures" in cli_error(capsys, [*argv, "--figures", str(store)])


def _spinning(obs: Observation) -> bool:
    """A state-aware rule: close once 0.35 s have passed and the observed spin is not tiny."""
    return bool(obs.time_s >= 0.35 and np.linalg.norm(obs.target_angular_velocity_rad_s) > 1e-3)


class _Spinning:
    """:func:`_spinning` with the id it is stored under."""

    rule_id = "spinning"

    def __call__(self, obs: Observation) -> bool:
        return _spinning(obs)


def test_rules_on_a_table_get_their_own_outcomes_from_its_flights(
    tmp_path, tiny_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """A held-out table: the grid plus each rule's own close instants from one flight a run,
    each rule's outcomes what reliability.estimate gives it alone, stored under its id."""
    grid = [0.2, 0.4]
    control = EmpiricalCloseTimeRule([0.25, 0.3, 0.45])
    fixed = make_rule("fixed", {"close_time_s": 0.3})  # a Rule: stored under its rule_id
    spinning = _Spinning()
    # 0.4 s is a grid column: not stored twice
    rules: list[ClosingRule | Rule] = [0.45, fixed, control, spinning, 0.4]
    path = tmp_path / "heldout.sqlite"
    with ResultStore(path) as db:
        plain = build_table(grid, N, SEED, config=tiny_config)
        table = build_table(grid, N, SEED, config=tiny_config, store=db, rules=rules)
        np.testing.assert_array_equal(table.cqi, plain.cqi)  # the grid is unchanged by rules
        sid = db.find_study(
            **flights_module.flights_study(SEED, tiny_config, tiny_config.uncertainty, "default")
        )
        assert sid is not None
        assert sorted(db.rules(sid)) == sorted(
            ["fixed:0.2", "fixed:0.4", "fixed:0.45", fixed.rule_id, control.rule_id, "spinning"]
        )
    fields = ("cqi", "success", "close_time_s", "diverged", "end_time_s", "n_locked")
    cases: tuple[tuple[ClosingRule, str | None], ...] = (
        (0.45, None),
        (fixed.closing, fixed.rule_id),
        (control, None),
        (spinning, None),
    )
    fresh = MonteCarlo(config=tiny_config)
    alone = [
        estimate(r, DoESampler(), N, SEED, mc=fresh, rule_id=i, n_bootstrap=0) for r, i in cases
    ]
    closes = {float(r["close_time_s"]) for est in alone for r in est.records}
    assert closes - set(grid)  # the rules closed at instants of their own, off the grid

    # each rule's stored outcomes are what it gives alone; reading them simulates nothing
    def no_flight(*args: object, **kwargs: object) -> None:
        raise AssertionError("a stored flight was flown again")

    monkeypatch.setattr(capture.sim, "simulate_recorded", no_flight)
    read = MonteCarlo(config=tiny_config, store=path)
    for (rule, rid), est in zip(cases, alone, strict=True):
        stored = estimate(rule, DoESampler(), N, SEED, mc=read, rule_id=rid, n_bootstrap=0)
        assert [tuple(r[f] for f in fields) for r in stored.records] == [
            tuple(r[f] for f in fields) for r in est.records
        ], rid

    # complete with its rules: a rerun flies nothing
    monkeypatch.setattr(flights_module, "fly", no_flight)
    with ResultStore(path) as db:
        again = build_table(grid, N, SEED, config=tiny_config, store=db, rules=rules)
    np.testing.assert_array_equal(again.cqi, table.cqi)
    with pytest.raises(InputError, match=r"share the id .fixed:0\.3."):
        build_table(grid, N, SEED, config=tiny_config, rules=[0.3, fixed])
    with pytest.raises(InputError, match="rule_id is required"):
        build_table(grid, N, SEED, config=tiny_config, rules=[_spinning])
    with pytest.raises(InputError, match="outside the allowed range"):
        build_table(grid, N, SEED, config=tiny_config, rules=[-1.0])


def test_rules_added_to_a_stored_table_are_flown_for_themselves_alone(
    tmp_path, tiny_config: CaptureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    """A table stored without rules, then asked for rules: no grid capture is simulated
    again (fly, the whole flight, is never called), the grid's stored records are left as
    they were, and each added rule's outcomes are those of the table built with it at once;
    a table in two stores gets them in the store written to."""
    grid = [0.2, 0.4]
    spinning, control = _Spinning(), EmpiricalCloseTimeRule([0.25, 0.3, 0.45])
    with_rules = build_table(grid, N, SEED, config=tiny_config, rules=[0.45, spinning])
    at_once = tmp_path / "at_once.sqlite"
    with ResultStore(at_once) as db:
        build_table(grid, N, SEED, config=tiny_config, store=db, rules=[0.45, spinning, control])
    first, second = tmp_path / "a.sqlite", tmp_path / "b.sqlite"
    with ResultStore(first) as db:
        build_table(grid, 2, SEED, config=tiny_config, store=db)
    with ResultStore(second) as db:
        build_table(grid, 1, SEED, start=2, config=tiny_config, store=db)
    key = flights_module.flights_study(SEED, tiny_config, tiny_config.uncertainty, "default")

    def grid_records(path) -> list[dict]:  # type: ignore[no-untyped-def]
        with ResultStore(path) as db:
            sid = db.find_study(**key)
            return [r for t in grid for r in db.load(sid, f"fixed:{t}")]

    before = grid_records(first)

    def no_flight(*args: object, **kwargs: object) -> None:
        raise AssertionError("a stored flight's grid was flown again")

    monkeypatch.setattr(flights_module, "fly", no_flight)
    with ResultStore(first) as reader, ResultStore(second) as db:
        # the last block's flight first, then every flight (the first block's read only)
        build_table(grid, 1, SEED, start=2, config=tiny_config, store=db, rules=[0.45, spinning])
        table = build_table(
            grid, N, SEED, config=tiny_config, store=db, read_stores=[reader],
            rules=[0.45, spinning, control],
        )  # fmt: skip
    np.testing.assert_array_equal(table.cqi, with_rules.cqi)
    assert grid_records(first) == before  # the grid's records were not rewritten
    fields = ("cqi", "success", "close_time_s", "diverged", "end_time_s", "n_locked", "noise")
    with ResultStore(second) as db, ResultStore(at_once) as ref:
        sid, ref_sid = db.find_study(**key), ref.find_study(**key)
        for rid in ("fixed:0.45", "spinning", control.rule_id):
            got = [tuple(r[f] for f in fields) for r in db.load(sid, rid)]
            want = [tuple(r[f] for f in fields) for r in ref.load(ref_sid, rid)]
            assert got == want, rid
            assert len(got) == N


def test_the_flights_command_flies_the_rules_of_a_file(
    tmp_path, tiny_toml, tiny_config: CaptureConfig, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:  # type: ignore[no-untyped-def]
    import json

    from studies.cli import main
    from tests.helpers import cli_error

    rules_file = tmp_path / "rules.toml"
    rules_file.write_text(
        '[[rules]]\nkey = "late"\nkind = "fixed"\nparameters = { close_time_s = 0.25 }\n\n'
        '[[rules]]\nkey = "near"\nkind = "distance_below"\n'
        "parameters = { distance_m = 100.0, min_time_s = 0.3 }\n"
    )
    store = tmp_path / "t.sqlite"
    argv = ["flights", "--preset", "small", "--config", str(tiny_toml), "--store", str(store)]
    argv += ["--n", "2", "--seed", "4", "--grid-start-s", "0.2", "--grid-stop-s", "0.4"]
    argv += ["--grid-step-s", "0.1", "--no-progress"]
    # blind: flown and stored, nothing about outcomes said
    assert main([*argv, "--rules", str(rules_file), "--blind"]) == 0
    said = capsys.readouterr().out
    assert "2 flights of seed 4 stored" in said and "outcomes not shown (--blind)" in said
    assert "P =" not in said and "success" not in said
    assert "--blind" in cli_error(capsys, [*argv, "--blind", "--json"])
    assert main([*argv, "--rules", str(rules_file), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    late, near = (
        make_rule("fixed", {"close_time_s": 0.25}),
        make_rule("distance_below", {"distance_m": 100.0, "min_time_s": 0.3}),
    )
    ids = {key: r["rule_id"] for key, r in summary["rules"].items()}
    assert ids == {"late": late.rule_id, "near": near.rule_id}
    # each rule's outcome, paired against the table's best fixed time
    best = summary["best_fixed_time"]
    best_col = [p["close_time_s"] for p in summary["success_curve"]].index(best["close_time_s"])
    # each stored under its id, equal to the rule simulated alone, closed at its own instant
    alone = {
        rule.key: estimate(rule.closing, DoESampler(), 2, 4, mc=MonteCarlo(config=tiny_config))
        for rule in (late, near)
    }
    monkeypatch.setattr(capture.sim, "simulate_recorded", None)  # reading simulates nothing
    for rule, close_s, key in ((late, 0.25, "late"), (near, 0.3, "near")):
        stored = estimate(
            rule.closing,
            DoESampler(),
            2,
            4,
            mc=MonteCarlo(config=tiny_config, store=store),
            rule_id=rule.rule_id,
        )
        assert [r["cqi"] for r in stored.records] == [r["cqi"] for r in alone[rule.key].records]
        assert [r["close_time_s"] for r in stored.records] == pytest.approx([close_s] * 2)
        said = summary["rules"][key]
        assert said["successes"] == stored.k and said["n"] == 2
        vs = said["vs_best_fixed_time"]
        fixed = estimate(
            best["close_time_s"], DoESampler(), 2, 4, mc=MonteCarlo(config=tiny_config, store=store)
        )
        a, b = stored.successes(), fixed.successes()
        assert (vs["rule_only"], vs["fixed_only"]) == (int((a & ~b).sum()), int((~a & b).sum()))
        assert vs["delta_p"] == pytest.approx(stored.p_hat - fixed.p_hat)
    assert summary["success_curve"][best_col]["successes"] == best["successes"]
    bad = tmp_path / "bad.toml"
    bad.write_text('[[rules]]\nkey = "x"\nkind = "no-such-kind"\nparameters = {}\n')
    assert "no-such-kind" in cli_error(capsys, [*argv, "--rules", str(bad)])
