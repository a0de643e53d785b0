"""Study scripts: the fidelity study (one reliability.evaluation.evaluate a round: close times x
models) and the result store, with a synthetic simulator whose per-model outcomes are known
exactly, and on the tiny net's physics against reliability.estimate of each model alone."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from capture.config import CaptureConfig
from capture.runspec import RunSpec
from reliability.synthetic import RunSimulator, synthetic_outcome
from studies import fidelity


@dataclass(frozen=True)
class StiffnessSimulator(RunSimulator):
    """CQI 1.0 + 0.1 i on run i for the default threads; the Kevlar-like threads are worse by
    exactly 0.2 on every run and fail on run 3."""

    simulator_id: str = "tests.StiffnessSimulator"

    def simulate_run(self, run: RunSpec) -> Any:
        seed, sample_index = run.seed, run.sample_index
        config, _ = run.resolved()
        kevlar = config.net.thread_stiffness_n_per_m > 1e6
        cqi = 1.0 + 0.1 * sample_index + (0.2 if kevlar else 0.0)
        success = not (kevlar and sample_index == 3)
        return synthetic_outcome(
            seed,
            sample_index,
            success=success,
            cqi=cqi,
            scenario=run.scenario,
            close_time_s=float(run.closing_rule),  # type: ignore[arg-type]
            wall_time_s=10.0,
        )


def test_fidelity_report_pairs_runs_by_index(tmp_path: Path) -> None:
    store = tmp_path / "runs.sqlite"
    sim = StiffnessSimulator()
    fidelity.run(store, [16.0], 4, ["default", "kevlar"], simulator=sim, progress=False)
    text = fidelity.report(store)
    kevlar = next(line for line in text.splitlines() if line.startswith("| kevlar"))
    # paired difference +0.200 on every run -> its bootstrap interval collapses to the value
    assert "+0.200 [+0.200, +0.200] (n=4)" in kevlar
    assert "3/4 = 0.75" in kevlar and "| -0.25 |" in kevlar
    default = next(line for line in text.splitlines() if line.startswith("| default"))
    assert "4/4 = 1.00" in default
    assert "| 1.150 [" in default  # mean of 1.0, 1.1, 1.2, 1.3
    # resumable: a rerun simulates nothing new, a larger n only the new indices
    fidelity.run(store, [16.0], 4, ["default", "kevlar"], simulator=sim, progress=False)
    assert fidelity.report(store) == text
    fidelity.run(store, [16.0], 6, ["default"], simulator=sim, progress=False)
    est = fidelity.load_estimates(store)[("default", 16.0)]
    assert est.n == 6 and sorted(est.sample_indices) == list(range(6))


def test_fidelity_runs_are_each_models_own_estimate_on_the_physics(
    tiny_config: CaptureConfig, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each model's runs, flown once for all close times, are bit for bit the
    reliability.estimate of that model's config and close time alone, in the same studies
    under the same rule ids (the tiny net standing in for the full one)."""
    from dataclasses import replace

    from capture.scenario import Scenario
    from reliability import MonteCarlo, ResultStore, estimate

    def tiny_model(stiffness_n_per_m: float, timestep_s: float) -> CaptureConfig:
        return replace(
            tiny_config,
            net=replace(tiny_config.net, thread_stiffness_n_per_m=stiffness_n_per_m),
            sim=replace(tiny_config.sim, timestep_s=timestep_s),
        )

    monkeypatch.setattr(fidelity, "model_config", tiny_model)
    models = {m[0]: m for m in fidelity.MODELS if m[0] in ("default", "soft-1ms")}
    shared, alone = tmp_path / "shared.sqlite", tmp_path / "alone.sqlite"
    fidelity.run(shared, [0.3, 0.45, 0.3], 2, list(models), progress=False)

    def outcome(record: dict[str, Any]) -> dict[str, Any]:  # all but the timings
        return {k: v for k, v in record.items() if "wall" not in k and "cpu" not in k}

    got = fidelity.load_estimates(shared)
    assert sorted(got) == [(m, t) for m in ("default", "soft-1ms") for t in (0.3, 0.45)]
    for label, k, dt in models.values():
        for t in (0.3, 0.45):
            mc = MonteCarlo(config=tiny_model(k, dt), store=alone, study=fidelity.study_name(label))
            own = estimate(t, Scenario.nominal(), 2, fidelity.SEED, mc=mc, n_bootstrap=0)
            assert got[(label, t)].rule_id == own.rule_id == f"fixed:{t!r}"
            assert [outcome(r) for r in got[(label, t)].records] == [
                outcome(r) for r in own.records
            ]
    stored = []
    for path in (shared, alone):
        with ResultStore(path) as db:
            stored.append(
                sorted(
                    (s["name"], s["study_id"], sorted(db.rules(s["study_id"])))
                    for s in db.studies()
                )
            )
    assert stored[0] == stored[1] and [s[0] for s in stored[0]] == [
        "fidelity:default",
        "fidelity:soft-1ms",
    ]


def test_fidelity_plan_grows_in_steps(tmp_path: Path) -> None:
    assert fidelity.plan(12, step=5) == [5, 10, 12]
    assert fidelity.plan(3, step=5) == [3]
    assert fidelity.load_estimates(tmp_path / "missing.sqlite") == {}
    with pytest.raises(SystemExit):
        fidelity.main(["run", "--models", "nonexistent"])
    # no stored runs: the report file is left alone
    out = tmp_path / "fidelity.md"
    out.write_text("hand-written")
    assert (
        fidelity.main(["report", "--store", str(tmp_path / "none.sqlite"), "--out", str(out)]) == 2
    )
    assert out.read_text() == "hand-written"


@dataclass(frozen=True)
class ContactSimulator(RunSimulator):
    """The bouncy contact fails every odd run; the others always succeed (CQI 1.5).  Counts
    its calls, to show a rerun simulates nothing."""

    calls: list[int]
    simulator_id: str = "tests.ContactSimulator"

    def simulate_run(self, run: Any) -> Any:
        self.calls.append(run.sample_index)
        bouncy = run.config.contact.restitution > 0.0
        return synthetic_outcome(
            run.seed,
            run.sample_index,
            success=not (bouncy and run.sample_index % 2 == 1),
            cqi=1.5,
            scenario=run.scenario,
            close_time_s=float(run.closing_rule),
        )


def test_contact_window_curves_are_resumable_and_conventions_need_series(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from studies import fidelity_contact

    store = tmp_path / "contact.sqlite"
    sim = ContactSimulator([])
    kw: dict[str, Any] = dict(n=3, workers=1, presets=("default", "bouncy"), simulator=sim)
    out = fidelity_contact.measure("window", store, progress=False, **kw)
    times = list(fidelity_contact.CURVE_TIMES_S)
    assert [p["close_time_s"] for p in out["fid-window-default"]] == times
    assert {p["successes"] for p in out["fid-window-default"]} == {3}
    assert {p["successes"] for p in out["fid-window-bouncy"]} == {2}  # runs 0, 2 of 0..2
    lo, hi = out["fid-window-bouncy"][0]["wilson95"]
    assert lo < 2 / 3 < hi
    assert len(sim.calls) == 2 * len(times) * 3
    # the same runs under the bouncy contact, paired with the default: only run 1 differs
    paired = out["paired_minus_default"]["fid-window-bouncy"]
    assert [p["close_time_s"] for p in paired] == times
    assert {(p["n_pairs"], p["dP"], p["mcnemar_p"]) for p in paired} == {(3, -1 / 3, 1.0)}
    # a rerun loads every run from the store
    assert fidelity_contact.measure("window", store, progress=False, **kw) == out
    assert len(sim.calls) == 2 * len(times) * 3
    # synthetic runs keep no final-window series: re-scoring says n/a, simulating nothing
    conv = fidelity_contact.measure(
        "conventions", store, study="fid-window-default", progress=False
    )
    assert sorted(conv["runs"].values()) == [3] * len(times)
    assert "n/a" in conv["table"]
    # bad values: one line, exit 2
    assert fidelity.main(["window", "--store", str(store), "--n", "0"]) == 2
    assert fidelity.main(["conventions", "--store", str(tmp_path / "none.sqlite")]) == 2
    assert fidelity.main(["conventions", "--store", str(store), "--study", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("python -m studies.fidelity ") for line in err)
    # the figure: one panel per scenario, one curve per preset; drawn from the summary alone
    from studies.fidelity_plots import curve_panels, plot_curves

    panels = curve_panels(out)
    assert list(panels) == ["window"] and sorted(panels["window"]) == ["bouncy", "default"]
    png = tmp_path / "curves.png"
    plot_curves(out, png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="no close-time curves"):
        plot_curves({"paired_minus_default": {}}, png)
    # the tables: one row per close time; bouncy 2/3 with the paired ΔP -1/3 beside it
    from studies.fidelity_plots import curve_tables_markdown

    table = curve_tables_markdown(out)
    rows = [r for r in table.splitlines() if r.startswith("| 16 s |")]
    assert len(rows) == 1 and len(table.splitlines()) == 4 + len(times)
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[1].startswith("3/3 [") and cells[2].startswith("2/3 [")
    assert cells[3].startswith("-0.33 [") and cells[3].endswith("p = 1")
    assert cells[4:] == ["1.00 / 0.67", "1.50 / 1.50"]  # a synthetic failure holds nothing
    with pytest.raises(ValueError, match="no close-time curves"):
        curve_tables_markdown({})


def test_corner_curves_sample_each_scenario_on_its_own_grid(tmp_path: Path) -> None:
    from studies import fidelity_contact

    sim = ContactSimulator([])
    out = fidelity_contact.measure(
        "corners",
        tmp_path / "c.sqlite",
        n=1,
        workers=1,
        presets=("default",),
        simulator=sim,
        progress=False,
    )
    base = list(fidelity_contact.CURVE_TIMES_S)
    assert [p["close_time_s"] for p in out["fid-25m-spin-default"]] == base
    assert [p["close_time_s"] for p in out["fid-35m-spin-default"]] == sorted([*base, 18.0, 22.0])
    assert len(sim.calls) == 2 * len(base) + 2  # each extra close time is one more run
    assert fidelity_contact.curve_times_s("window") == tuple(base)
    # the stiff pairs reuse the corner curves' default runs: only the stiff runs are new
    n_before = len(sim.calls)
    stiff = fidelity_contact.measure(
        "stiff", tmp_path / "c.sqlite", n=1, workers=1, simulator=sim, progress=False
    )
    assert {c: sorted(v) for c, v in stiff.items()} == {
        c: [f"{t:g}" for t in ts] for c, ts in fidelity_contact.STIFF_CLOSE_TIMES_S.items()
    }
    assert len(sim.calls) - n_before == sum(map(len, fidelity_contact.STIFF_CLOSE_TIMES_S.values()))
    assert stiff["35m-spin"]["20"]["default_minus_stiff"]["n_pairs"] == 1


def test_contact_study_extends_a_store_made_by_the_old_script_only_when_asked(
    tmp_path: Path,
) -> None:
    from capture.config import CaptureConfig, contact_preset
    from capture.scenario import Scenario
    from reliability import ResultStore, StudyMismatchError
    from reliability.estimate import scenario_source
    from studies import fidelity_contact

    store = tmp_path / "script.sqlite"
    config = CaptureConfig(contact=contact_preset("default"))
    with ResultStore(store) as db:  # what scripts/fidelity_study.py stored
        sid = db.open_study(
            config=config,
            uncertainty=config.uncertainty,
            seed=0,
            scenario_source=scenario_source(Scenario()),
            simulator=fidelity_contact.SCRIPT_SIMULATOR_ID,
            name="fid-window-default",
        )
        db.add(sid, "fixed:16", [synthetic_outcome(0, i, success=i != 1, cqi=1.5) for i in (0, 1)])
    sim = ContactSimulator([])
    kw: dict[str, Any] = dict(n=3, workers=1, presets=("default",), simulator=sim)
    with pytest.raises(StudyMismatchError, match="fid-window-default"):
        fidelity_contact.measure("window", store, progress=False, **kw)
    out = fidelity_contact.measure("window", store, progress=False, script_store=True, **kw)
    first = out["fid-window-default"][fidelity_contact.CURVE_TIMES_S.index(16.0)]
    assert (first["n"], first["successes"]) == (3, 2)  # runs 0, 1 stored; only run 2 is new
    assert sim.calls.count(0) == len(fidelity_contact.CURVE_TIMES_S) - 1
    assert sim.calls.count(2) == len(fidelity_contact.CURVE_TIMES_S)


def test_open_net_hull_measures_what_the_nodes_enclose(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import itertools
    import math

    import numpy as np

    from capture.config import CaptureConfig
    from capture.records import Trajectory
    from studies import fidelity_contact

    target = CaptureConfig().target  # a cylinder of radius 1.95 m, 10.4 m long along its z
    # a box 5 m wide and 12 m tall: the upright target fits; turned onto its side (axis
    # along y) only the middle 5 m of its 10.4 m length does
    box = np.array(list(itertools.product((-2.5, 2.5), (-2.5, 2.5), (-6.0, 6.0))))
    flat = box * np.array([1.0, 1.0, 0.0])
    upright = np.array([1.0, 0.0, 0.0, 0.0])
    on_side = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])  # 90° about x
    traj = Trajectory(
        time_s=[0.0, 1.0, 2.0, 3.0],
        node_positions_m=[box, box, box + 20.0, flat],
        target_position_m=[np.zeros(3)] * 4,
        target_quaternion_wxyz=[upright, on_side, upright, upright],
    )
    rows = fidelity_contact.open_net_hull(traj, CaptureConfig())
    assert [r["time_s"] for r in rows] == [0.0, 1.0, 2.0, 3.0]
    assert rows[0]["held_fraction"] == 1.0 and rows[0]["hull_volume_m3"] == pytest.approx(300.0)
    assert rows[0]["node_mean_distance_m"] == pytest.approx(0.0, abs=1e-12)
    assert rows[1]["held_fraction"] == pytest.approx(5.0 / target.length_m, abs=0.02)
    assert rows[2]["held_fraction"] == 0.0
    assert rows[2]["node_mean_distance_m"] == pytest.approx(20.0 * math.sqrt(3.0))
    assert rows[3]["held_fraction"] == 0.0 and math.isnan(rows[3]["hull_volume_m3"])
    # a bad value: one line, exit 2, nothing simulated
    assert fidelity.main(["opening", "--every-s", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("python -m studies.fidelity opening: error: ")
    assert "--every-s" in err[0]
    from capture.validation import InputError

    with pytest.raises(InputError, match="--scenario"):  # the API checks what the CLI's choices do
        fidelity_contact.opening(scenario="40m-spin")
