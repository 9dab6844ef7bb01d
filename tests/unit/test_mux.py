"""Command mux: priorities, timeouts, deadman, watchdog, stop requests, final clamp, rate limits,
no reverse, stale stamps."""
import pytest

from minicity_autonomy.limits import Limits, load_limits
from minicity_autonomy.mux import CommandMux, MuxParams, load_mux_params
from minicity_common.params import ParameterError, params_from_dict

# the selection logic tests use a car that can change its command at once (the rate limits have
# their own tests below); primed at rest at t = -1 s
INSTANT = Limits(max_steering_rate=1e9, max_acceleration=1e9, max_deceleration=1e9)


def make(**kw):
    mux = CommandMux(MuxParams(**kw), INSTANT)
    mux.select(-1.0)
    return mux


def test_priority_teleop_over_safety_over_autonomy():
    mux = make()
    mux.update("autonomy", 0.0, 0.1, 0.3)
    assert mux.select(0.05) == ("autonomy", 0.1, 0.3)
    mux.update("safety", 0.05, 0.0, 0.1)
    assert mux.select(0.06)[0] == "safety"
    mux.update("teleop", 0.06, -0.2, 0.5, deadman=True)
    assert mux.select(0.07) == ("teleop", -0.2, 0.5)


def test_stale_input_not_selected_and_watchdog_zero_speed():
    mux = make(watchdog_hold=1.0)
    mux.update("autonomy", 0.0, 0.1, 0.3)
    assert mux.select(0.1)[0] == "autonomy"
    src, steer, speed = mux.select(0.25)  # 0.25 s old > 0.2 s timeout
    assert src == "watchdog" and speed == 0.0


def test_teleop_silent_stops_car_even_if_autonomy_is_fresh():
    mux = make(watchdog_hold=1.0)
    for k in range(5):
        t = k * 0.05
        mux.update("autonomy", t, 0.0, 0.3)
        mux.update("teleop", t, 0.1, 0.6, deadman=True)
        assert mux.select(t)[0] == "teleop"
    # joystick goes silent at t=0.2; autonomy keeps publishing
    for k in range(5, 30):
        t = k * 0.05
        mux.update("autonomy", t, 0.0, 0.3)
        src, _, speed = mux.select(t)
        if t - 0.2 > 0.2 + 1e-9 and t - 0.2 - 0.2 < 1.0 - 0.05:
            assert (src, speed) == ("watchdog", 0.0), t
    assert mux.select(1.5)[0] == "autonomy"  # after the hold, the lower input takes over


def test_deadman_released_gives_zero_command():
    mux = make(teleop_release="stop")
    mux.update("autonomy", 0.0, 0.1, 0.3)
    mux.update("teleop", 0.0, 0.3, 0.8, deadman=False)
    assert mux.select(0.01) == ("teleop", 0.0, 0.0)


def test_deadman_released_yield_hands_over():
    mux = make(teleop_release="yield")
    mux.update("autonomy", 0.0, 0.1, 0.3)
    mux.update("teleop", 0.0, 0.3, 0.8, deadman=False)
    assert mux.select(0.01) == ("autonomy", 0.1, 0.3)


def test_stop_request_overrides_autonomy_not_teleop():
    mux = make()
    mux.update("autonomy", 0.0, 0.1, 0.3)
    mux.request_stop(0.0, True, "intersection_warning")
    assert mux.select(0.01) == ("safety", 0.1, 0.0)
    mux.update("teleop", 0.02, 0.0, 0.4, deadman=True)
    assert mux.select(0.03) == ("teleop", 0.0, 0.4)
    mux.request_stop(0.04, False, "intersection_warning")
    mux.update("autonomy", 0.3, 0.1, 0.3)
    assert mux.select(0.31) == ("watchdog", 0.0, 0.0)  # teleop was selected and went stale
    mux.update("autonomy", 1.4, 0.1, 0.3)
    assert mux.select(1.45) == ("autonomy", 0.1, 0.3)  # stop cleared, watchdog hold over


def test_final_clamp_whatever_source():
    mux = make()
    mux.update("teleop", 0.0, 2.0, 9.0, deadman=True)
    assert mux.select(0.0) == ("teleop", 0.42, 1.5)
    mux2 = make()
    mux2.update("autonomy", 0.0, 0.1, float("nan"))
    assert mux2.select(0.0) == ("autonomy", 0.1, 0.0)


def test_nothing_received_is_zero():
    assert make().select(1.0) == ("none", 0.0, 0.0)


def test_bad_params_and_unknown_source():
    with pytest.raises(ValueError, match="timeouts"):
        MuxParams(timeouts={"teleop": 0.2})
    with pytest.raises(ValueError, match="unknown input"):
        make().update("joystick", 0.0, 0.0, 0.0)
    assert load_mux_params().timeouts["autonomy"] == pytest.approx(0.2)


def test_deadman_counts_only_while_fresh():
    mux = make()
    mux.set_deadman(0.0, True)
    mux.update("teleop", 0.1, 0.0, 0.4)               # deadman state 0.1 s old: held
    assert mux.select(0.1) == ("teleop", 0.0, 0.4)
    mux.update("teleop", 0.5, 0.0, 0.4)               # no deadman message for 0.5 s > 0.2 s: released
    assert mux.select(0.5) == ("teleop", 0.0, 0.0)


def test_every_output_is_rate_limited_from_standstill():
    lim = load_limits()
    mux = CommandMux(MuxParams(), lim)
    dt = 0.02
    out = []
    for k in range(40):
        mux.update("autonomy", k * dt, 0.42, 1.0)
        out.append(mux.select(k * dt))
    steer = [o[1] for o in out]
    speed = [o[2] for o in out]
    assert steer[0] == 0.0 and speed[0] == 0.0        # the car starts at rest
    assert max(b - a for a, b in zip(speed, speed[1:])) == pytest.approx(lim.max_acceleration * dt)
    assert max(b - a for a, b in zip(steer, steer[1:])) == pytest.approx(lim.max_steering_rate * dt)
    assert speed[-1] == pytest.approx(1.0) and steer[-1] == pytest.approx(0.42)
    # slowing down follows max_deceleration; a stop (here a stop request) is never delayed
    mux.update("autonomy", 0.8, 0.42, 0.2)
    assert mux.select(0.8)[2] == pytest.approx(1.0 - lim.max_deceleration * dt)
    mux.request_stop(0.82, True)
    mux.update("autonomy", 0.82, 0.42, 0.2)
    assert mux.select(0.82) == ("safety", 0.42, 0.0)


def test_no_reverse_unless_allowed():
    mux = make()
    mux.update("safety", 0.0, 0.0, -0.5)
    assert mux.select(0.01) == ("safety", 0.0, 0.0)
    reverse = CommandMux(MuxParams(allow_reverse=True), INSTANT)
    reverse.select(-1.0)
    reverse.update("safety", 0.0, 0.0, -0.5)
    assert reverse.select(0.01) == ("safety", 0.0, -0.5)
    assert load_mux_params().allow_reverse is False


def test_stamp_zero_or_in_the_future_is_stale():
    mux = make()
    assert mux.update("autonomy", 10.0, 0.1, 0.3, stamp=10.0)
    assert mux.select(10.05) == ("autonomy", 0.1, 0.3)
    assert not mux.update("autonomy", 10.1, 0.1, 0.3, stamp=0.0)
    assert mux.select(10.1)[0] == "watchdog" and mux.select(10.1)[2] == 0.0
    assert not mux.update("autonomy", 10.2, 0.1, 0.3, stamp=10.2 + 3600.0)
    assert mux.select(10.2)[2] == 0.0
    assert mux.update("autonomy", 10.3, 0.1, 0.3, stamp=10.3 + 0.01)   # clock skew within the tolerance
    assert mux.update("autonomy", 10.3, 0.1, 0.3, stamp=9.0)           # 1.3 s old on arrival: stale by age
    assert mux.select(10.3)[2] == 0.0


def test_params_loader_names_the_key():
    with pytest.raises(ParameterError, match="/car1/command_mux: unknown key.*priorites"):
        params_from_dict(MuxParams, {"priorites": ["a"]}, "/car1/command_mux")
    with pytest.raises(ParameterError, match="/car1/command_mux/limits: unknown key.*max_sped"):
        params_from_dict(MuxParams, {"limits": {"max_sped": 1.0}}, "/car1/command_mux")
    p = params_from_dict(MuxParams, {"rate": 20, "limits": {"max_speed": 1}}, "/car1/command_mux")
    assert p.rate == 20.0 and p.limits.max_speed == 1.0
