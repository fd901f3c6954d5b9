"""The reference clock: waits for a late foot, slows with the torso error, is bounded, keeps a history."""

import numpy as np
import pytest

from controller.control.reference_clock import ClockSettings, ReferenceClock, torso_error
from controller.errors import ControllerInputError

DT = 0.0025
NOT_LATE = np.zeros(4)


def _run(clock, seconds, error=0.0, late=NOT_LATE, start=None):
    t = clock.time_s if start is None else start
    for _ in range(round(seconds / DT)):
        decision = clock.decide(error, late)
        t += DT
        clock.advance(t, decision)
    return t


def test_with_no_error_the_clock_is_the_simulations():
    clock = ReferenceClock(10.0)
    _run(clock, 2.0)
    assert clock.tau == pytest.approx(2.0) and clock.rate == 1.0 and clock.lag_s == pytest.approx(0.0)
    assert clock.stats.slowed_s == 0.0 and clock.stats.waits == 0


def test_a_late_foot_stops_the_clock_at_most_late_wait_s():
    settings = ClockSettings(late_grace_s=0.04, late_wait_s=0.5, rate_time_constant_s=0.01)
    clock = ReferenceClock(10.0, settings)
    _run(clock, 1.0)
    late = np.array([0.0, 0.1, 0.0, 0.0])  # one foot 0.1 s late, still not down
    _run(clock, 0.3, late=late)
    assert clock.rate < 0.01 and clock.lag_s > 0.25
    assert clock.stats.waits == 1
    # After late_wait_s of waiting it marches on, though the foot is still late.
    _run(clock, 1.0, late=late)
    assert clock.rate > 0.99
    assert 0.45 < clock.lag_s < 0.6
    # A foot late by less than the grace does not stop it.
    fresh = ReferenceClock(10.0, settings)
    _run(fresh, 0.5, late=np.array([0.02, 0.0, 0.0, 0.0]))
    assert fresh.lag_s == pytest.approx(0.0)


def test_the_torso_error_slows_the_clock_linearly_and_stops_it():
    settings = ClockSettings(slow_error_m=0.04, stop_error_m=0.10, rate_time_constant_s=0.005)
    for error, rate in ((0.02, 1.0), (0.07, 0.5), (0.10, 0.0), (0.3, 0.0)):
        clock = ReferenceClock(10.0, settings)
        _run(clock, 0.2, error=error)
        assert clock.rate == pytest.approx(rate, abs=1e-3), error
    assert torso_error(np.array([0.0, 0.0, 0.5]), np.array([0.03, 0.04, 0.5])) == pytest.approx(0.05)


def test_the_lag_is_capped():
    clock = ReferenceClock(100.0, ClockSettings(max_lag_s=0.5))
    _run(clock, 3.0, error=1.0)  # an error that never goes away
    assert clock.stats.lag_capped and 0.5 <= clock.lag_s < 0.55
    assert clock.rate > 0.99


def test_tau_stops_at_the_motions_end_and_the_stats_stop_with_it():
    clock = ReferenceClock(1.0, ClockSettings(rate_time_constant_s=0.005))
    _run(clock, 0.5)
    _run(clock, 0.2, error=1.0)  # stopped for 0.2 s
    _run(clock, 2.0)
    assert clock.finished and clock.tau == pytest.approx(1.0)
    assert clock.stats.finish_lag_s == pytest.approx(0.2, abs=0.01)
    assert clock.stats.max_lag_s == pytest.approx(clock.stats.finish_lag_s)  # not the time after the end
    assert clock.stats.stopped_s == pytest.approx(0.2, abs=0.03)  # the rate falls over a few ticks


def test_reference_time_interpolates_the_history_and_extrapolates_at_the_rate():
    clock = ReferenceClock(10.0, ClockSettings(rate_time_constant_s=0.005))
    _run(clock, 1.0)
    _run(clock, 0.5, error=1.0)
    now = clock.time_s
    assert clock.reference_time(0.5) == pytest.approx(0.5)
    assert clock.reference_time(now - 0.25) == pytest.approx(clock.tau, abs=1e-3)  # it was stopped then
    assert clock.reference_time(now + 1.0) == pytest.approx(clock.tau + clock.rate * 1.0)


def test_the_identity_clock_is_the_time_itself():
    clock = ReferenceClock.identity()
    clock.advance(3.0, None)
    assert clock.reference_time(2.5) == 2.5 and clock.rate == 1.0 and not clock.finished


def test_bad_settings_and_times_are_refused():
    with pytest.raises(ControllerInputError, match="stop_error_m"):
        ClockSettings(slow_error_m=0.1, stop_error_m=0.05)
    with pytest.raises(ControllerInputError, match="rate_time_constant_s"):
        ClockSettings(rate_time_constant_s=0.0)
    with pytest.raises(ControllerInputError, match="max_lag_s"):
        ClockSettings(max_lag_s=-1.0)
    with pytest.raises(ControllerInputError, match="duration"):
        ReferenceClock(float("nan"))
    clock = ReferenceClock(1.0)
    clock.advance(0.5, None)
    with pytest.raises(ControllerInputError, match="went back"):
        clock.advance(0.4, None)
