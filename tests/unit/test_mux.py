"""Command mux: priorities, timeouts, deadman, watchdog, stop requests, final clamp."""
import pytest

from minicity_autonomy.limits import Limits
from minicity_autonomy.mux import CommandMux, MuxParams, load_mux_params


def make(**kw):
    return CommandMux(MuxParams(**kw), Limits())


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
        mux.update("teleop", t, 0.1, 0.6)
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
    mux.update("teleop", 0.02, 0.0, 0.4)
    assert mux.select(0.03) == ("teleop", 0.0, 0.4)
    mux.request_stop(0.04, False, "intersection_warning")
    mux.update("autonomy", 0.3, 0.1, 0.3)
    assert mux.select(0.31) == ("watchdog", 0.0, 0.0)  # teleop was selected and went stale
    mux.update("autonomy", 1.4, 0.1, 0.3)
    assert mux.select(1.45) == ("autonomy", 0.1, 0.3)  # stop cleared, watchdog hold over


def test_final_clamp_whatever_source():
    mux = make()
    mux.update("teleop", 0.0, 2.0, 9.0)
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
