"""Closed-loop false flags of a detector in the batch city (issue 16's benchmark, optional part).

Only nominal cars on endless seeded missions (the :func:`city_eval.build_city` city: every
intersection computer with its light or reservation manager, warnings on); the detector runs
online at every intersection. Per car, the intersections' estimates of one tick are merged (the
car is flagged if any computer flags it); every flagged tick after an unflagged one, or the car's
first, starts a false-flag episode. Rate = episodes / (cars x simulated hours). A car is only
watched within ``watch_radius_m`` of an intersection, so this counts flags where they matter.
Exposure is split into independent seeded sessions, run on all cores; the rate carries an exact
Poisson 95 % interval (few events bound a rate, they do not measure it).
"""
from __future__ import annotations

import numpy as np

from minicity_learning.benchmark import poisson_interval  # noqa: F401 (re-exported for the CLI and tests)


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


_DETECTOR = None      # the detector of a pool's sessions, inherited by the forked workers


def _session(job) -> dict:
    """One closed-loop session -> its flag episodes per car, estimates, CPU seconds."""
    import time

    from minicity_experiments.city_eval import CityEvalConfig, build_city

    cars, minutes, seed, map_name = job
    cpu0 = time.process_time()
    config = CityEvalConfig(map_name=map_name, cars=int(cars), minutes=float(minutes), seed=int(seed),
                            detector=_DETECTOR)
    result = build_city(config).run(float(minutes) * 60.0, stop_when=None)
    return {"seed": int(seed), "episodes": flag_episodes(result.estimates), "estimates": len(result.estimates),
            "cpu_s": time.process_time() - cpu0}


def closed_loop_false_flags(detector, cars: int = 4, minutes: float = 5.0, seed: int = 0,
                            map_name: str = "city", car_hours: float | None = None, workers: int = 1) -> dict:
    """False flags per nominal car-hour of ``detector`` in the nominal city, with a Poisson 95 % interval.

    One session of ``cars`` cars for ``minutes`` (seed ``seed``), or, with ``car_hours``, as many
    such sessions (seeds ``seed``, ``seed + 1``, ...) as make at least that exposure, run on
    ``workers`` processes (forked: each inherits the detector; the session's intersection computers
    run torch on one thread, :class:`minicity_experiments.batch_sil.BatchSil`)."""
    import math
    import multiprocessing as mp
    import time

    global _DETECTOR
    if isinstance(cars, bool) or int(cars) != cars or cars < 1:
        raise ValueError(f"--closed-loop-cars: must be an integer >= 1, got {cars!r}")
    if not minutes > 0:
        raise ValueError(f"--closed-loop-minutes: must be > 0, got {minutes!r}")
    if car_hours is not None and not car_hours > 0:
        raise ValueError(f"--closed-loop-car-hours: must be > 0, got {car_hours!r}")
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"--workers: must be an integer >= 1, got {workers!r}")
    per_session = int(cars) * float(minutes) / 60.0
    n_sessions = 1 if car_hours is None else max(1, math.ceil(car_hours / per_session - 1e-9))
    jobs = [(int(cars), float(minutes), int(seed) + k, map_name) for k in range(n_sessions)]
    wall0 = time.perf_counter()
    _DETECTOR = detector
    try:
        if workers == 1 or n_sessions == 1:
            sessions = [_session(j) for j in jobs]
        else:
            with mp.get_context("fork").Pool(min(int(workers), n_sessions)) as pool:
                sessions = pool.map(_session, jobs)
    finally:
        _DETECTOR = None
    episodes = {}
    for s in sessions:
        for v, k in s["episodes"].items():
            episodes[v] = episodes.get(v, 0) + k
    total = int(sum(episodes.values()))
    exposure = per_session * n_sessions
    lo, hi = poisson_interval(total, exposure)
    return {"cars": int(cars), "minutes": float(minutes), "seed": int(seed), "map_name": map_name,
            "sessions": n_sessions, "seeds": [s["seed"] for s in sessions], "car_hours": round(exposure, 5),
            "episodes": total, "episodes_per_car": episodes,
            "episodes_per_session": [int(sum(s["episodes"].values())) for s in sessions],
            "estimates": int(sum(s["estimates"] for s in sessions)), "per_car_hour": round(total / exposure, 3),
            "per_car_hour_95ci": [round(lo, 3), round(hi, 3)], "workers": min(int(workers), n_sessions),
            "wall_s": round(time.perf_counter() - wall0, 2), "cpu_s": round(sum(s["cpu_s"] for s in sessions), 2)}
