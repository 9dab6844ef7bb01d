"""A small closed-loop harness for planner tests on the city map: real vehicle dynamics
(minicity_sim.world.World: command delay, speed lag, steering rate, footprint collisions), the car's
own Planner and Controller at 20 Hz, each car seeing the others only through
minicity_sim.perception.perceived_cars (base_link, the sensor range and field of view of sim.yaml),
and traffic lights from intersection_manager.signal_plan.FixedTimeSignal or a test's own function.

Records per control tick each car's pose, speed, plan and the light it was given, so tests can check
where it stopped, whether it crossed a stop line on red, and how close cars came.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from minicity_autonomy.controller import Controller, load_controller_params
from minicity_autonomy.limits import load_limits
from minicity_autonomy.missions import Mission
from minicity_autonomy.planner import Planner, load_planner_params
from minicity_common.traffic_light import ApproachLight
from minicity_sim.perception import perceived_cars
from minicity_sim.world import World

PERIOD_S = 0.05
SENSOR_RANGE_M = 3.5
SENSOR_FOV_RAD = 2.1


def fixed_time_lights(city_map):
    """light(t, intersection_id, arm) from each signalized intersection's fixed-time plan."""
    from intersection_manager.signal_plan import FixedTimeSignal

    signals = {iid: FixedTimeSignal.from_map(city_map, iid)
               for iid, it in city_map.intersections.items() if it.control == "signal"}

    def light(t, iid, arm):
        st = signals[iid].approach_state(arm, t)
        return ApproachLight(st.colour, st.time_to_change_s, t)

    return light


class CityDrive:
    """Cars given as dicts: ``lane``, ``s`` (start station), optional ``params`` (planner overrides),
    ``route`` (lane ids), ``mission`` (a Mission), ``hold`` (True: the car stays where it is,
    commanded zero, until :meth:`release`), ``permission`` (the intersection permission it is
    given at reservation intersections: True, False or None = no manager, all-way stop)."""

    def __init__(self, city_map, cars, light=None, seed: int = 0):
        self.map = city_map
        self.world = World(city_map, len(cars), rng=np.random.default_rng(seed), spawn=False)
        base = load_planner_params()
        self.planners, self.controllers, self.held = [], [], []
        self.permissions = [car.get("permission") for car in cars]
        for i, car in enumerate(cars):
            params = replace(base, **car.get("params", {}))
            rng = np.random.default_rng([seed, i])
            self.planners.append(Planner(city_map, params, rng, route=car.get("route"), mission=car.get("mission")))
            self.controllers.append(Controller(load_controller_params(), load_limits()))
            self.held.append(bool(car.get("hold", False)))
            x, y, yaw = city_map.pose_at(car["lane"], car["s"])
            self.world.place(i, x, y, yaw, car.get("speed", 0.0))
        self.light = light if light is not None else fixed_time_lights(city_map)
        self.world.add_driver(self._control, PERIOD_S)
        self.t, self.poses, self.speeds, self.plans, self.lights = [], [], [], [], []

    def release(self, i: int):
        self.held[i] = False

    def signal_ahead(self, i: int):
        """(intersection id, approach) of car i's next signalized stop line on its route, or None."""
        for lid in self.planners[i].route:
            lane = self.map.lanes[lid]
            if lane.kind == "turn":
                return None
            for iid, it in self.map.intersections.items():
                if it.control != "signal":
                    continue
                for ap in it.approaches:
                    if ap.lane_id == lid:
                        return iid, ap
        return None

    def _control(self, world):
        t = world.t
        state = world.state
        seen = perceived_cars(world.poses, SENSOR_RANGE_M, SENSOR_FOV_RAD) if world.n > 1 else [np.zeros((0, 3))]
        steer, speed = np.zeros(world.n), np.zeros(world.n)
        plans, lights = [], []
        for i, planner in enumerate(self.planners):
            pose = tuple(float(v) for v in state[i, :3])
            ahead = self.signal_ahead(i) if planner.route else None
            light = self.light(t, ahead[0], ahead[1].arm) if ahead is not None else None
            plan = planner.plan(t, pose, None, seen[i], self.permissions[i], measured_speed=float(state[i, 3]),
                                light=light)
            if self.held[i] or plan.path is None:
                self.controllers[i].speed_command(t, 0.0, float(state[i, 3]))
            else:
                out = self.controllers[i].step(t, pose, plan.path, plan.desired_speed, float(state[i, 3]))
                steer[i], speed[i] = out.steering_angle, out.speed
            plans.append(plan)
            lights.append((ahead[0], ahead[1].lane_id, light) if ahead is not None else None)
        self.t.append(t)
        self.poses.append(state[:, :3].copy())
        self.speeds.append(state[:, 3].copy())
        self.plans.append(plans)
        self.lights.append(lights)
        return steer, speed

    def run(self, duration_s: float, until=None):
        """Drive for duration_s (s) of sim time, or until ``until(self)`` is true (checked each second)."""
        end = self.world.t + duration_s
        while self.world.t < end - 1e-9:
            self.world.run(min(1.0, end - self.world.t))
            if until is not None and until(self):
                break
        return self

    # ---- what the recording shows --------------------------------------------------------------
    @property
    def collisions(self):
        return [e for e in self.world.events if e.kind == "collision"]

    def front(self, i: int, k: int = -1) -> np.ndarray:
        """World (x, y) of car i's front bumper at record k."""
        x, y, yaw = self.poses[k][i]
        reach = self.world.params.length - self.world.params.rear_overhang
        return np.array([x + reach * math.cos(yaw), y + reach * math.sin(yaw)])

    def before_line(self, approach, xy) -> float:
        """Signed distance (m) of a point before an approach's stop line (negative: past it)."""
        heading = float(self.map.lanes[approach.lane_id].headings[-1])
        return float(-(np.asarray(xy) - approach.stop_line.mean(axis=0)) @ np.array([math.cos(heading), math.sin(heading)]))

    def red_crossings(self, i: int):
        """Times at which car i's front bumper crossed a signalized stop line while its light was red."""
        out = []
        for k in range(1, len(self.t)):
            info = self.lights[k - 1][i]
            if info is None:
                continue
            iid, lane_id, light = info
            ap = self.map.intersections[iid].approach(lane_id)
            was, now = self.before_line(ap, self.front(i, k - 1)), self.before_line(ap, self.front(i, k))
            if was > 0 >= now and abs(was) < 0.5 and (light is None or light.colour == "red"):
                out.append(self.t[k])
        return out

    def min_gap(self, i: int, j: int) -> float:
        """Smallest distance (m) between the rear axles of cars i and j over the recording."""
        p = np.array(self.poses)
        return float(np.min(np.hypot(p[:, i, 0] - p[:, j, 0], p[:, i, 1] - p[:, j, 1])))


def mission(city_map, destinations=None, kind="endless", count=3, seed=0):
    return Mission(city_map, kind, count, np.random.default_rng(seed), destinations=destinations)
