"""reliability.runners: every runner gives the same outcomes; bad backends and unreachable
schedulers fail with clear one-line errors."""

from __future__ import annotations

import time
from typing import Any

import pytest

from capture.config import CaptureConfig
from capture.records import physics_record
from capture.scenario import DoESampler, Scenario
from capture.uncertainty import UncertaintyModel
from reliability import estimate
from reliability.context import MonteCarlo
from reliability.runners import (
    BatchRunner,
    DaskRunner,
    LokyRunner,
    RunSpec,
    SchedulerUnreachableError,
    SerialRunner,
    make_runner,
    simulator_id,
)
from reliability.synthetic import BernoulliSimulator


def _tasks(config: CaptureConfig) -> list[RunSpec]:
    sampler = DoESampler()
    tasks = [
        RunSpec(sampler.scenario_for_run(11, i), 0.3 + 0.1 * (i % 2), 11, i, config)
        for i in range(3)
    ]
    # A task with its own uncertainty model (as in a noise sensitivity study).
    tasks.append(
        RunSpec(sampler.scenario_for_run(11, 3), 0.4, 11, 3, config, UncertaintyModel.none())
    )
    return tasks


def _serial_reference(tasks: list[RunSpec]) -> list[dict[str, Any]]:
    """The tasks' physics fields from a :class:`SerialRunner` (what every runner must give)."""
    reference = [o.physics_fields() for o in SerialRunner().run(tasks)]
    assert [r["sample_index"] for r in reference] == [0, 1, 2, 3]
    assert reference[3]["noise"]["close_delay_s"] == 0.0  # the per-task model was used
    assert reference[0]["noise"]["close_delay_s"] > 0.0
    return reference


def test_batch_runner_gives_the_serial_outcomes(tiny_config: CaptureConfig) -> None:
    tasks = _tasks(tiny_config)
    reference = _serial_reference(tasks)
    for nthread in (1, 2):
        batch = BatchRunner(nthread).run(tasks)
        assert [o.physics_fields() for o in batch] == reference, f"batch nthread={nthread}"


def test_runs_report_what_they_cost_a_core(tiny_config: CaptureConfig) -> None:
    """``cpu_time_s`` is a run's CPU time: within a serial run's elapsed time, and in a
    2-thread batch the batch's CPU time per run (about a serial run's; its wall time per run
    is the elapsed time over the runs, which two threads halve)."""
    tasks = _tasks(tiny_config)[:2]
    serial = SerialRunner().run(tasks)
    for o in serial:
        assert 0.0 < o.cpu_time_s <= o.wall_time_s * 1.05 + 0.01
        assert "cpu_time_s" in o.to_dict() and "cpu_time_s" not in o.physics_fields()
    t0 = time.perf_counter()
    batch = BatchRunner(2).run(tasks)
    elapsed = time.perf_counter() - t0
    cpu = sum(o.cpu_time_s for o in batch)
    assert cpu <= 2.0 * elapsed * 1.05 + 0.01  # two threads cannot spend more
    # Not the calling thread's CPU time alone (half of it), nor the elapsed time per run.
    assert cpu >= 0.7 * sum(o.cpu_time_s for o in serial)


@pytest.mark.slow  # starts loky worker processes and a 2-process Dask LocalCluster
def test_process_runners_give_the_serial_outcomes(tiny_config: CaptureConfig) -> None:
    distributed = pytest.importorskip("distributed")
    tasks = _tasks(tiny_config)
    reference = _serial_reference(tasks)
    with LokyRunner(2) as loky:
        assert [o.physics_fields() for o in loky.run(tasks)] == reference, "loky"
    cluster = distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
    )
    try:
        with make_runner("dask", workers=2, scheduler=cluster.scheduler_address) as dask_runner:
            assert dask_runner.n_workers == 2
            done: list[int] = []
            outs = dask_runner.run(tasks, on_done=done.append)
            assert [o.physics_fields() for o in outs] == reference, "dask"
            assert sum(done) == len(tasks)
        with distributed.Client(cluster) as client:
            via_client = DaskRunner(client=client).run(tasks[:2])
            assert [o.physics_fields() for o in via_client] == reference[:2], "dask client"
    finally:
        cluster.close()


def test_runner_choice_does_not_change_an_estimate(tiny_config: CaptureConfig) -> None:
    serial = estimate(
        0.3, DoESampler(), 3, seed=2, n_bootstrap=0, mc=MonteCarlo(config=tiny_config)
    )
    batch = estimate(
        0.3,
        DoESampler(),
        3,
        seed=2,
        batch_size=2,
        mc=MonteCarlo(config=tiny_config, runner=BatchRunner(2)),
    )
    strip = [physics_record(r) for r in serial.records]
    assert [physics_record(r) for r in batch.records] == strip
    assert (serial.k, serial.cqi["mean"].value) == (batch.k, batch.cqi["mean"].value)


def test_loky_runs_a_synthetic_simulator_in_order_with_progress(capsys) -> None:
    sim = BernoulliSimulator(0.4)
    tasks = [RunSpec(Scenario(), 16.0, 3, i) for i in range(12)]
    serial = SerialRunner().run(tasks, simulator=sim)
    with LokyRunner(2, progress=True) as runner:
        counted: list[int] = []
        outs = runner.run(tasks, simulator=sim, on_done=counted.append)
    assert [o.to_dict() for o in outs] == [o.to_dict() for o in serial]
    assert sum(counted) == 12
    assert "12/12" in capsys.readouterr().err  # the progress bar ran to the end


def test_batch_runner_refuses_a_custom_simulator() -> None:
    with pytest.raises(ValueError, match="cannot run a custom simulator"):
        BatchRunner(2).run([RunSpec(Scenario(), 16.0, 0, 0)], simulator=BernoulliSimulator(0.5))
    assert BatchRunner(2).run([]) == []


def test_simulator_id_is_stable() -> None:
    from capture import simulate

    assert simulator_id(simulate) == "capture.sim.simulate"
    assert simulator_id(BernoulliSimulator(0.25)) == simulator_id(BernoulliSimulator(0.25))
    assert simulator_id(BernoulliSimulator(0.25)) != simulator_id(BernoulliSimulator(0.5))


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (
            ("spark",),
            {},
            "backend = 'spark' is not a known runner; allowed backends: 'serial', "
            "'batch', 'loky', 'dask'",
        ),
        (("loky", 0), {}, "workers = 0: expected an integer >= 1"),
        (("batch", 2, "tcp://x:1"), {}, "scheduler = 'tcp://x:1' is only used with backend 'dask'"),
        (("serial", 2), {}, "workers = 2 but backend 'serial' runs one at a time"),
    ],
)
def test_make_runner_validates(args: tuple, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match.replace("(", r"\(").replace(")", r"\)")):
        make_runner(*args, **kwargs)


def test_unreachable_scheduler_is_a_clear_error() -> None:
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    with pytest.raises(SchedulerUnreachableError) as info:
        make_runner("dask", workers=1, scheduler="tcp://127.0.0.1:1", timeout_s=1.0)
    message = str(info.value)
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:1' within 1 s" in message
    assert "\n" not in message
    assert time.perf_counter() - t0 < 30.0
