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


def flagged_entries(result, city_map, lead_s: float = 1.0) -> dict:
    """Of every failing car's box entries after its first flag, how many the entered
    intersection's computer had flagged at least ``lead_s`` before the entry."""
    import numpy as np

    from minicity_common.map import distance_to_polyline

    t = np.asarray(result.t)
    poses = np.asarray(result.poses)
    flags = {}
    for e in result.estimates:
        if e["flagged"]:
            flags.setdefault((e["vehicle"], e["intersection"]), []).append(e["t"])
    n = ahead = 0
    for i, name in enumerate(result.names):
        first = result.first_flag_t.get(name)
        if not result.unsafe[i] or first is None:
            continue
        for t_enter, _ in result.passages.get(name, []):
            if t_enter <= first + lead_s:
                continue
            k = min(int(np.searchsorted(t, t_enter)), len(t) - 1)
            xy = poses[k, i, :2][None]
            # the footprint touches the box at the entry: the entered box is the nearest one
            dist = {iid: float(distance_to_polyline(xy, np.asarray(it.box, float))[0])
                    for iid, it in city_map.intersections.items()}
            box = min(dist, key=dist.get)
            n += 1
            ts = flags.get((name, box), [])
            ahead += int(any(t_enter - lead_s - 0.6 <= f <= t_enter - lead_s for f in ts))
    return {"entries": n, "flagged_ahead": ahead}


def _handover_session(job) -> dict:
    from minicity_experiments.city_eval import CityEvalConfig, build_city

    cars, minutes, seed, max_age = job
    modes = ("periodic", "nominal", "lane_shift", "nominal", "speeding", "nominal", "manual", "nominal")[:cars]
    config = CityEvalConfig(map_name="city", cars=int(cars), minutes=float(minutes), seed=int(seed), modes=modes,
                            detector=_DETECTOR)
    bc = build_city(config, detector_params={"handover_max_age_s": float(max_age)})
    result = bc.run(float(minutes) * 60.0, stop_when=None)
    nominal = [n for n, u in zip(result.names, result.unsafe) if not u]
    episodes = flag_episodes([e for e in result.estimates if e["vehicle"] in nominal])
    return {"entries": flagged_entries(result, bc.map), "nominal_episodes": int(sum(episodes.values())),
            "nominal_car_hours": len(nominal) * float(minutes) / 60.0}


def handover_effect(detector, cars: int = 4, minutes: float = 10.0, seed: int = 0, sessions: int = 4,
                    max_age_s: float = 30.0, workers: int = 1) -> dict:
    """Closed loop with half the cars failing from the start: the share of failing cars' box entries
    (after their first flag) flagged at least 1 s ahead by the entered intersection's computer, and
    the nominal cars' false flags, with the hand-over between computers (``max_age_s``) and without."""
    import multiprocessing as mp

    global _DETECTOR
    out = {}
    _DETECTOR = detector
    try:
        for label, age in (("with hand-over", max_age_s), ("without", 0.0)):
            jobs = [(cars, minutes, seed + k, age) for k in range(sessions)]
            if workers == 1 or sessions == 1:
                res = [_handover_session(j) for j in jobs]
            else:
                with mp.get_context("fork").Pool(min(workers, sessions)) as pool:
                    res = pool.map(_handover_session, jobs)
            n = sum(r["entries"]["entries"] for r in res)
            a = sum(r["entries"]["flagged_ahead"] for r in res)
            k = sum(r["nominal_episodes"] for r in res)
            h = sum(r["nominal_car_hours"] for r in res)
            out[label] = {"max_age_s": age, "entries": n, "flagged_ahead": a, "share": a / n if n else None,
                          "nominal_false_flags": k, "nominal_car_hours": h,
                          "nominal_per_car_hour_95ci": list(poisson_interval(k, h)) if h else None}
    finally:
        _DETECTOR = None
    return {"cars": cars, "minutes": minutes, "seed": seed, "sessions": sessions, **out}
