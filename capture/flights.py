"""Counterfactual flights: one flight of a run serves every closing rule (issue 32, items 1-2).

Before the net closes, a run's physics does not depend on its closing rule: the only action is
the close, and the sensors' noise never feeds back into the physics.  A :class:`FlightRecord`
flies run ``(scenario, seed, sample_index)`` once, without closing, and keeps at every
decision instant (every ``sim.control_interval_s``, before the closing deadline):

- the :class:`~capture.records.Observation` a closing rule would see there.  The run's
  observation noise is one stream read in decision order (``RunNoise.observation_noise``), and
  the flight reads it at every instant from t = 0, exactly as a rule that decides at every
  instant does in :func:`capture.simulate`, so observation ``k`` is the same whichever rule
  reads it;
- the MuJoCo integration state and the run's event state (in memory), to close from there.

:func:`evaluate_rules` then finds each rule's close instant from the recorded observations (a
fixed time is its own step; a callable or an :class:`~capture.records.EpisodicClosingRule` is
asked at every instant in order, its episode made with the run's ``(seed, sample_index)`` as
:func:`capture.simulate` makes it), captures each distinct close instant once, and gives every
rule its outcome.  Every outcome's :meth:`~capture.records.CaptureOutcome.physics_fields` is
bit-identical to :func:`capture.simulate` with the same rule, seed and sample index
(``tests/capture/test_flights.py``), for runs that diverge too; only the timings differ.  A rule
that never closes gets the run's end at the closing deadline, as in :func:`capture.simulate`.

Cost: one flight to the latest close instant asked for (the deadline if a rule never closes)
plus one capture window per distinct close instant, instead of one whole capture per rule.
Memory: one state snapshot per decision instant flown (~30 kB on the full net; 600 instants to
a 60 s deadline, ~20 MB).

Example::

    from capture import DoESampler
    from capture.flights import FlightRecord, evaluate_rules

    scenario = DoESampler().scenario_for_run(7, 0)
    flight = FlightRecord(scenario, seed=7, sample_index=0)
    far = lambda obs: obs.target_position_m[2] - obs.corner_positions_m[:, 2].mean() < 3.0
    fixed, by_distance = evaluate_rules(flight, [24.0, far])
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from capture.branching import SharedFlight, _Snapshot
from capture.records import CaptureOutcome, ClosingRule, Observation
from capture.scenario import Scenario
from capture.sim import _as_close_time

__all__ = ["FlightRecord", "close_step", "evaluate_rules"]


class FlightRecord(SharedFlight):
    """One run's flight with its observations and states at every decision instant.

    The flight is flown lazily, as far as the instants asked for (:meth:`observation`,
    :meth:`outcome_at_step`); captures branch from the saved states in any order.

    :param scenario: target distance, orientation, spin (None: nominal).
    :param seed: study seed; with ``sample_index`` it fixes every noise draw.
    :param sample_index: index of the run in its study.
    :param config: model configuration (default seed Table 1: ``CaptureConfig()``).
    :param uncertainty: noise model (default ``config.uncertainty``).
    """

    def _begin(self, scenario: Scenario | None, seed: int, sample_index: int) -> None:
        """Start the run without observing it (:meth:`CaptureSim.start`: no observation noise
        drawn), so the flight's first observation is the one a rule's first decision sees;
        record instant 0."""
        self._sim.start(scenario, seed, sample_index)
        self._physics = self._sim._physics
        self._run = self._sim.run
        run = self._run
        #: steps between decision instants, and the first step no decision is taken at.
        self.decision_steps: int = run.decision_steps
        self.deadline_step: int = run.deadline_step
        self._observations: list[Observation] = []
        self._snapshots: list[_Snapshot] = []
        self._record_instant()  # instant 0: the run's first decision

    # ---- the flight ---------------------------------------------------------------------
    @property
    def n_instants(self) -> int:
        """Decision instants flown so far."""
        return len(self._observations)

    @property
    def n_decision_instants(self) -> int:
        """Decision instants before the closing deadline (the most a flight can record)."""
        return -(-self.deadline_step // self.decision_steps)

    def _record_instant(self) -> None:
        self._observations.append(self._run.observe())
        self._snapshots.append(self._save())

    def _fly_to_instant(self, k: int) -> None:
        """Fly on (no close) until instant ``k`` is recorded or the flight has ended."""
        while self.n_instants <= k and self._ended is None:
            self._fly_to(self.n_instants * self.decision_steps)
            if self._ended is None:
                self._record_instant()

    def observation(self, k: int) -> Observation | None:
        """What a closing rule sees at decision instant ``k`` (t = k × control interval), or
        None if the flight diverged before it or ``k`` is not before the deadline."""
        if not 0 <= k < self.n_decision_instants:
            return None
        self._fly_to_instant(k)
        return self._observations[k] if k < self.n_instants else None

    # ---- captures -----------------------------------------------------------------------
    def outcome_at_step(self, close_step: int | None, *, decides: bool = False) -> CaptureOutcome:
        """The outcome of commanding closing at step ``close_step`` (None: never, the run
        ends at the closing deadline), branched from the latest decision instant before it.

        ``decides`` says whether the rule decides at every decision instant (a callable or
        episodic rule) or not (a fixed time, None).  It matters only for a run that diverges:
        :func:`capture.simulate` checks for divergence at its events, and a deciding rule's
        run has one at every decision instant, a fixed time's only at its close.  So with
        ``decides`` a divergence the flight met at a decision instant ends the run there,
        and without it the run flies from the last instant the flight passed intact to the
        close in one go, as the fixed rule's own run does.

        :raises ValueError: for a step outside [0, deadline], or a deciding rule's close off
            the decision instants.
        """
        if close_step is not None and not 0 <= close_step <= self.deadline_step:
            raise ValueError(
                f"close_step = {close_step!r} is outside [0, {self.deadline_step}] "
                "(closing.close_deadline_s)"
            )
        if decides and close_step is not None and close_step % self.decision_steps:
            raise ValueError(
                f"close_step = {close_step} is not a decision instant (every "
                f"{self.decision_steps} steps): a deciding rule closes at one"
            )
        end = self.deadline_step if close_step is None else close_step
        k = min(end // self.decision_steps, self.n_decision_instants - 1)
        self._fly_to_instant(k)
        if decides and self._ended is not None and self.n_instants <= k:
            return self._ended  # the rule's own run stops at the same decision instant
        k = min(k, self.n_instants - 1)  # the last instant the flight passed intact
        head = self._save()
        run = self._run
        self._restore(self._snapshots[k])

        def fly() -> None:
            # without observing (nothing after instant k reads the sensors) and with no event
            # before ``end``: as the rule's own run flies from instant k
            self._run_events(end)
            if not run.done:
                if close_step is None:
                    run.done = True  # the deadline with no close commanded, as in simulate()
                else:
                    run.command_close()
                    self._run_events()

        # a branch reports the shared flight to its instant plus its own capture
        return self._branch_outcome(fly, then=head)


def close_step(rule: ClosingRule, flight: FlightRecord) -> int | None:
    """The step at which ``rule`` commands closing on ``flight`` (None: never)."""
    return _decision(rule, flight)[0]


def _decision(rule: ClosingRule, flight: FlightRecord) -> tuple[int | None, bool]:
    """``(close step or None, whether the rule decides at every instant)`` on ``flight``.

    A fixed time closes at its own step; a callable or an episodic rule is asked at every
    decision instant, in order, with that instant's recorded observation, until it says
    close (its episode made with the flight's ``(seed, sample_index)``, as
    :func:`capture.simulate` makes it).
    """
    deadline_s = flight.config.closing.close_deadline_s
    fixed = _as_close_time(rule, deadline_s)
    if fixed is not None:
        return flight._run._to_step(fixed), False
    if rule is None:
        return None, False
    new_episode = getattr(rule, "new_episode", None)
    decide: Callable[[Observation], bool]
    if callable(new_episode):
        decide = new_episode(flight._run.seed, flight._run.sample_index)
    elif callable(rule):
        decide = rule
    else:
        raise TypeError(
            "closing_rule must be a close time (s), a callable, an object with new_episode() "
            f"or None; got {rule!r}"
        )
    for k in range(flight.n_decision_instants):
        obs = flight.observation(k)
        if obs is None:
            return None, True
        if bool(decide(obs)):
            return k * flight.decision_steps, True
    return None, True


def evaluate_rules(flight: FlightRecord, rules: Sequence[ClosingRule]) -> list[CaptureOutcome]:
    """Every rule's outcome on one flight; each distinct close instant is captured once.

    :return: one :class:`~capture.records.CaptureOutcome` per rule, in the order given,
        bit-identical (but for timings) to ``capture.simulate(scenario, rule, seed,
        sample_index)``.
    """
    decisions = [_decision(rule, flight) for rule in rules]
    by_step: dict[tuple[int | None, bool], CaptureOutcome] = {}
    for step, decides in sorted(set(decisions), key=lambda d: (d[0] is None, d[0] or 0, d[1])):
        by_step[step, decides] = flight.outcome_at_step(step, decides=decides)
    return [by_step[d] for d in decisions]
