import math

import numpy as np
import pytest

from minicity_autonomy.localization import MocapLocalization


def test_body_offset_and_speed_from_noisy_mocap():
    rng = np.random.default_rng(0)
    loc = MocapLocalization(body_offset_x=0.165, speed_window=0.1, timeout=0.5)
    yaw = 0.7
    for k in range(200):   # 2 s at 100 Hz, 0.3 m/s along yaw, body pose with 1 mm noise
        t = k * 0.01
        s = 0.3 * t + 0.165
        loc.update(t, s * math.cos(yaw) + rng.normal(0, 1e-3), s * math.sin(yaw) + rng.normal(0, 1e-3), yaw)
    x, y, _ = loc.pose(1.99)
    assert math.hypot(x, y) == pytest.approx(0.3 * 1.99, abs=0.005)   # rear axle, not the body
    assert loc.speed == pytest.approx(0.3, abs=0.03)


def test_stale_or_bad_pose_means_no_localization():
    loc = MocapLocalization(timeout=0.5)
    assert loc.pose(0.0) is None
    assert loc.update(1.0, 0.0, 0.0, 0.0)
    assert not loc.update(1.0, 1.0, 0.0, 0.0)          # duplicate stamp
    assert not loc.update(1.1, float("nan"), 0.0, 0.0)
    assert loc.rejected == 2
    assert loc.pose(1.4) is not None
    assert loc.pose(1.6) is None                        # older than the timeout: stop, don't drive blind


def test_pose_at_looks_up_the_recent_past_only():
    loc = MocapLocalization(body_offset_x=0.0, timeout=0.5, history_s=1.0)
    for k in range(300):                        # 3 s at 100 Hz along x at 0.3 m/s
        loc.update(k * 0.01, 0.3 * k * 0.01, 0.0, 0.0)
    assert loc.pose_at(2.5)[0] == pytest.approx(0.75, abs=1e-9)
    assert loc.pose_at(2.505)[0] == pytest.approx(0.75, abs=1e-9)      # the latest pose not newer
    assert loc.pose_at(1.0) is None                                    # older than history_s
    assert loc.pose_at(3.6) is None                                    # newer than timeout after the last


def test_mocap_outlier_is_dropped_and_a_carried_car_starts_afresh():
    loc = MocapLocalization(body_offset_x=0.0, timeout=0.5, max_plausible_speed_mps=3.0)
    for k in range(50):                                   # 0.3 m/s along x at 100 Hz
        assert loc.update(k * 0.01, 0.003 * k, 0.0, 0.0)
    assert not loc.update(0.50, 0.6, 0.0, 0.0)            # a one-frame 0.45 m jump: an outlier
    assert loc.implausible == 1 and loc.pose(0.50)[0] == pytest.approx(0.147)
    assert loc.speed == pytest.approx(0.3, abs=0.01)
    assert loc.update(0.51, 0.153, 0.0, 0.0)              # the true pose again
    assert loc.update(1.60, 5.0, 2.0, 0.0)                # 1.09 s later, 5 m away: carried, accepted
    assert loc.pose(1.60) == pytest.approx((5.0, 2.0, 0.0)) and loc.speed is None
    with pytest.raises(ValueError, match="max_plausible_speed_mps"):
        MocapLocalization(max_plausible_speed_mps=0.0)
