"""Closed-loop false flags of a detector in the batch city (issue 16's benchmark, optional part).

Only nominal cars on endless seeded missions (the :func:`city_eval.build_city` city: every
intersection computer with its light or reservation manager, warnings on); the detector runs
online at every intersection. Per car, the intersections' estimates of one tick are merged (the
car is flagged if any computer flags it); every flagged tick after an unflagged one, or the car's
first, starts a false-flag episode. Rate = episodes / (cars x simulated hours). A car is only
watched within ``watch_radius_m`` of an intersection, so this counts flags where they matter.
"""
from __future__ import annotations

import numpy as np


def flag_episodes(estimates) -> dict:
    """{vehicle: number of flag episodes} from ``BatchCityResult.estimates``."""
    per = {}
    for e in estimates:
        ticks = per.setdefault(e["vehicle"], {})
        ticks[e["t"]] = ticks.get(e["t"], False) or bool(e["flagged"])
    out = {}
    for v, ticks in per.items():
        f = np.array([ticks[t] for t in sorted(ticks)], bool)
        out[v] = int((f & ~np.r_[False, f[:-1]]).sum())
    return out


def closed_loop_false_flags(detector, cars: int = 4, minutes: float = 5.0, seed: int = 0,
                            map_name: str = "city") -> dict:
    """Run the nominal city with ``detector`` for ``minutes`` -> false flags per nominal car-hour."""
    from minicity_experiments.city_eval import CityEvalConfig, build_city

    if isinstance(cars, bool) or int(cars) != cars or cars < 1:
        raise ValueError(f"--closed-loop-cars: must be an integer >= 1, got {cars!r}")
    if not minutes > 0:
        raise ValueError(f"--closed-loop-minutes: must be > 0, got {minutes!r}")
    config = CityEvalConfig(map_name=map_name, cars=int(cars), minutes=float(minutes), seed=int(seed),
                            detector=detector)
    result = build_city(config).run(float(minutes) * 60.0, stop_when=None)
    episodes = flag_episodes(result.estimates)
    car_hours = int(cars) * float(minutes) / 60.0
    total = int(sum(episodes.values()))
    return {"cars": int(cars), "minutes": float(minutes), "seed": int(seed), "map_name": map_name,
            "car_hours": round(car_hours, 5), "episodes": total, "episodes_per_car": episodes,
            "estimates": len(result.estimates), "per_car_hour": round(total / car_hours, 3)}
