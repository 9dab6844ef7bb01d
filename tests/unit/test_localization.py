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
