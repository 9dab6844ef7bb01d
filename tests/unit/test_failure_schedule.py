"""Failure schedules of the city-traffic scenario: onsets inside the run, recoveries, determinism."""
import numpy as np
import pytest

from failure_injection.schedule import NOMINAL, ScheduleParams, draw_schedule, profile_at


def _many(n=2000, duration=300.0, **kw):
    params = ScheduleParams(**kw)
    rng = np.random.default_rng(7)
    return [draw_schedule("periodic", True, duration, params, rng) for _ in range(n)], params


def test_nominal_car_has_one_nominal_phase():
    rng = np.random.default_rng(0)
    assert draw_schedule("nominal", False, 300.0, ScheduleParams(), rng) == draw_schedule(
        "nominal", False, 300.0, ScheduleParams(), np.random.default_rng(0))
    assert [p.profile for p in draw_schedule("nominal", False, 300.0, ScheduleParams(), rng)] == ["nominal"]


def test_failures_start_mid_run_at_the_configured_shares():
    schedules, params = _many()
    from_start = [s for s in schedules if len(s) == 1]
    mid = [s for s in schedules if len(s) > 1]
    assert all(s[0].profile == "periodic" for s in from_start)
    assert len(from_start) / len(schedules) == pytest.approx(0.25, abs=0.03)
    onsets = np.array([s[1].start_s for s in mid])
    assert onsets.min() >= 30.0 and onsets.max() <= 180.0
    assert all(s[0].profile == NOMINAL and s[1].profile == "periodic" for s in mid)
    recovered = [s for s in mid if len(s) == 3]
    assert len(recovered) / len(mid) == pytest.approx(0.3, abs=0.04)
    for s in recovered:
        assert s[2].profile == NOMINAL and 60.0 <= s[2].start_s - s[1].start_s <= 120.0
        assert s[2].start_s <= 300.0 - params.min_phase_s


def test_short_run_keeps_every_phase_at_least_min_phase_long():
    schedules, params = _many(duration=90.0)
    for s in schedules:
        starts = [p.start_s for p in s] + [90.0]
        assert all(b - a >= params.min_phase_s for a, b in zip(starts, starts[1:]))


def test_profile_at_follows_the_phases():
    s = next(s for s in _many()[0] if len(s) == 3)
    assert profile_at(s, 0.0) == NOMINAL
    assert profile_at(s, s[1].start_s) == "periodic"
    assert profile_at(s, s[2].start_s + 1.0) == NOMINAL


def test_every_car_draws_the_same_count_so_schedules_do_not_shift():
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    draw_schedule("nominal", False, 300.0, ScheduleParams(), a)
    draw_schedule("periodic", True, 300.0, ScheduleParams(), b)
    assert a.random() == b.random()


@pytest.mark.parametrize("kw, key", [({"onset_s": (50.0, 10.0)}, "onset_s"),
                                     ({"recover_fraction": 1.5}, "recover_fraction"),
                                     ({"failure_duration_s": [1.0]}, "failure_duration_s"),
                                     ({"min_phase_s": -1.0}, "min_phase_s")])
def test_bad_settings_are_refused_by_name(kw, key):
    with pytest.raises(ValueError, match=key):
        ScheduleParams(**kw)
