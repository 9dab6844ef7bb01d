import numpy as np

from minicity_sim.perception import perceived_cars


def test_sees_only_cars_ahead_within_range_and_fov():
    poses = np.array([[0.0, 0.0, 0.0],        # observer facing +x
                      [1.0, 0.0, np.pi / 2],  # 1 m ahead: seen
                      [-1.0, 0.0, 0.0],       # behind: not seen
                      [5.0, 0.0, 0.0],        # beyond range: not seen
                      [1.0, 1.5, 0.0]])       # 56 deg left: outside a 90 deg FOV
    seen = perceived_cars(poses, range_m=3.0, fov_rad=np.deg2rad(90))
    np.testing.assert_allclose(seen[0], [[1.0, 0.0, np.pi / 2]])


def test_relative_pose_is_in_the_observers_frame():
    poses = np.array([[2.0, 3.0, np.pi / 2], [2.0, 4.0, np.pi]])   # second car 1 m ahead of the first
    seen = perceived_cars(poses, range_m=3.0, fov_rad=np.deg2rad(120))
    np.testing.assert_allclose(seen[0], [[1.0, 0.0, np.pi / 2]], atol=1e-12)
    assert len(seen[1]) == 0   # the first car is 90 deg to the second car's left: outside +-60 deg
