"""``minicity safety-eval``: do intersection warnings prevent collisions caused by failing cars?

Repeated two-car sessions in the headless batch SIL (:class:`minicity_experiments.batch_city.BatchCity`):
car A drives nominally, car B runs a failure mode (collision avoidance and traffic rules off), and
:class:`~minicity_experiments.batch_city.CrossingScenario` places them on perpendicular approaches
so that they reach the box together (seeded jitter). Each session runs twice with the same seed,
warnings off (the intersection without FailureNet: reservations only) and warnings on, until both
cars have crossed, B has crossed and left for ``settle_s``, or the time limit.

Per session: a *collision* is a World collision event involving B at the box (within
``near_box_margin_m`` of it); a *near miss* is no such collision but a minimum footprint distance
between A and B near the box below ``--near-miss-m``; the *warning lead time* is how long before B's
footprint first entered the box the first active warning reached A (negative: after).

On a map with signalized intersections (``--map city``) a session has ``--cars`` N >= 2 cars and
:class:`~minicity_experiments.signal_crossing.SignalCrossingScenario` places them: car A nominal
cross traffic whose light turns green, car B failing on a perpendicular approach timed to run its
red light into A's crossing, car C queued behind A, the others nominal on seeded missions
elsewhere in the city; one intersection computer per intersection (its light and detector). A
collision is then any World collision event involving B near any box, a near miss B's smallest
footprint distance to any car near a box, and each session also records whether B threatened
anyone at all (:func:`~minicity_experiments.signal_crossing.threat_summary`: inside a box together
with a nominal car, warnings off), the colour B entered on, nominal cars' entries on red and
collisions among nominal cars only.

Per mode: collision and near-miss rates with Wilson 95% intervals, the collision reduction
1 - rate_on / rate_off with a paired bootstrap 95% interval, and the median lead time.
Sessions are seeded from ``SeedSequence([seed, mode index, run])`` only, so results are identical
for a seed whatever the worker count.
"""
from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

NOMINAL_NAME, FAILING_NAME = "carA", "carB"
FIGURE_EIGHT_MAP = "minicity"   # the two-car crossing (CrossingScenario) of the README's first table
CITY_MAP = "city"               # the default: the red-light scenario (SignalCrossingScenario)
CITY_DEFAULT_CARS = 4
DEFAULT_DURATION_S = 60.0
CITY_DURATION_S = 90.0       # the scenario aims at a green starting up to 60 s into the session
DEFAULT_NEAR_MISS_M = 0.15
TARGET_REDUCTION = 0.90


# ------------------------------------------------------------------------------------------------
# statistics
# ------------------------------------------------------------------------------------------------
def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple:
    """Wilson score interval (lo, hi) of a binomial rate k/n; (0, 1) when n == 0."""
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def reduction(off, on):
    """1 - (collisions on) / (collisions off); None when there is no collision with warnings off."""
    off, on = int(np.sum(off)), int(np.sum(on))
    return None if off == 0 else 1.0 - on / off


def bootstrap_reduction_ci(off, on, seed: int = 0, n_boot: int = 2000, level: float = 0.95):
    """Percentile bootstrap interval of :func:`reduction` over paired sessions (resampled together)."""
    off, on = np.asarray(off, float), np.asarray(on, float)
    if len(off) == 0 or off.sum() == 0:
        return None
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(off), size=(n_boot, len(off)))
    s_off, s_on = off[idx].sum(axis=1), on[idx].sum(axis=1)
    valid = s_off > 0
    r = 1.0 - s_on[valid] / s_off[valid]
    if len(r) == 0:
        return None
    a = (1.0 - level) / 2
    return (float(np.quantile(r, a)), float(np.quantile(r, 1 - a)))


# ------------------------------------------------------------------------------------------------
# one session
# ------------------------------------------------------------------------------------------------
def session_outcome(res, failing: str = FAILING_NAME, nominal: str = NOMINAL_NAME,
                    near_miss_m: float = DEFAULT_NEAR_MISS_M) -> dict:
    """Collision / near miss / lead time of one :class:`BatchCityResult`."""
    collisions = [e for e in res.events if e["kind"] == "collision" and failing in e["cars"] and e["near_box"]]
    pairs = [v["d"] for k, v in res.min_distance.items() if failing in k.split("|")]
    min_d = min(pairs) if pairs else None
    collided = bool(collisions)
    near_miss = (not collided) and min_d is not None and min_d < near_miss_m
    f_pass = res.passages.get(failing) or []
    n_pass = res.passages.get(nominal) or []
    t_f_enter = f_pass[0][0] if f_pass else None
    t_n_enter = n_pass[0][0] if n_pass else None
    warn_t = next((w["t"] for w in res.warnings if w["recipient"] == nominal and w["active"]), None)
    lead = (t_f_enter - warn_t) if (warn_t is not None and t_f_enter is not None) else None
    flag_t = res.first_flag_t.get(failing)
    return {
        "collision": collided,
        "collision_t": collisions[0]["t"] if collided else None,
        "near_miss": bool(near_miss),
        "min_distance_m": min_d,
        "failing_entered_box_t": t_f_enter,
        "nominal_entered_box_t": t_n_enter,
        "arrival_offset_s": (round(t_f_enter - t_n_enter, 3) if t_f_enter is not None and t_n_enter is not None
                             else None),
        "nominal_passed": any(x is not None for _, x in n_pass),
        "failing_passed": any(x is not None for _, x in f_pass),
        "first_warning_t": warn_t,
        "lead_time_s": round(lead, 3) if lead is not None else None,
        "failing_first_flag_t": flag_t,
        "flagged_before_box": flag_t is not None and (t_f_enter is None or flag_t < t_f_enter),
        "nominal_flagged": nominal in res.first_flag_t,
        "duration_s": res.duration_s,
        "stopped_because": res.stopped_because,
        "other_events": [e for e in res.events if e not in collisions],
    }


def car_names(n: int) -> list:
    """carA (nominal cross traffic), carB (failing), carC, carD, ... (nominal)."""
    if n < 2:
        raise ValueError(f"--cars must be >= 2 (a nominal and a failing car), got {n!r}")
    return [f"car{chr(ord('A') + k)}" if k < 26 else f"car{k + 1}" for k in range(n)]


def map_is_signalized(map_name) -> bool:
    from minicity_common.map import load_map

    return any(it.signalized for it in load_map(map_name).intersections.values())


def session_seed(seed: int, mode: str, run: int) -> int:
    from failure_injection.modes import MODES

    key = MODES.index(mode) if mode in MODES else sum(map(ord, mode))
    return int(np.random.SeedSequence([int(seed), int(key), int(run)]).generate_state(1)[0])


_DETECTORS: dict = {}


def _detector(spec, map_name: str = FIGURE_EIGHT_MAP):
    """The detector of ``spec`` (loaded once per worker and map); a lane-frame network computes its
    features on ``map_name``, the map the intersection computers run on."""
    if not isinstance(spec, (str, Path)):
        return spec
    key = (str(spec), str(map_name))
    if key not in _DETECTORS:
        from intersection_manager.checkpoint import load_detector
        from intersection_manager.intersection_step import load_detector_params

        p = load_detector_params()
        extra = {} if map_name == FIGURE_EIGHT_MAP else {"map_name": str(map_name)}
        _DETECTORS[key] = load_detector(key[0], expected_L=p.L, expected_rate_hz=p.rate_hz, **extra)
        if "torch" in sys.modules:
            sys.modules["torch"].set_num_threads(1)   # one core per worker; tiny batches anyway
    return _DETECTORS[key]


def run_session(job: dict) -> dict:
    """One (mode, run, warnings) session -> outcome dict (with the job's keys)."""
    from minicity_experiments.batch_city import BatchCity

    wall0 = time.perf_counter()
    map_name = job.get("map", FIGURE_EIGHT_MAP)
    names = car_names(job.get("cars", 2))
    cars = [(nm, job["mode"] if nm == FAILING_NAME else "nominal") for nm in names]
    extra = {}
    scenario = job.get("scenario")
    if map_name != FIGURE_EIGHT_MAP:
        from minicity_common.map import load_map
        from minicity_experiments.signal_crossing import SignalCrossingScenario

        city_map = load_map(map_name)
        if scenario is None and map_is_signalized(map_name):
            scenario = SignalCrossingScenario()
        extra = {"city_map": city_map, "intersection_id": next(iter(city_map.intersections))}
    city = BatchCity(cars, _detector(job["detector"], map_name),
                     seed=job["session_seed"], warnings=job["warnings"], reservations=job.get("reservations", True),
                     detector_params=job.get("detector_params"), scenario=scenario, **extra)
    res = city.run(job["duration_s"], stop_when="unsafe_passed", settle_s=job.get("settle_s", 3.0))
    out = {k: job[k] for k in ("mode", "run", "warnings", "session_seed")}
    out.update(session_outcome(res, near_miss_m=job["near_miss_m"]))
    if map_name != FIGURE_EIGHT_MAP:
        out.update(city_outcome(res, city.map))
    out["scenario"] = res.scenario
    out["wall_s"] = round(time.perf_counter() - wall0, 3)
    return out


def city_outcome(res, city_map, failing: str = FAILING_NAME) -> dict:
    """The city session's extra facts: did B threaten anyone, the light it entered on, nominal
    cars' red-light entries, collisions among nominal cars only."""
    from minicity_experiments.signal_crossing import threat_summary

    threat = threat_summary(res, city_map, res.index(failing))
    nominal_only = [e for e in res.events if e["kind"] == "collision" and failing not in e["cars"]]
    return {"threatened": threat["threatened"], "shared_box_s": threat["shared_box_s"],
            "failing_entry_colour": threat["failing_entry_colour"], "failing_entry_box": threat["failing_entry_box"],
            "nominal_red_entries": threat["nominal_red_entries"], "nominal_collisions": len(nominal_only),
            "nominal_cars_flagged": sorted(nm for nm, u in zip(res.names, res.unsafe)
                                           if not u and nm in res.first_flag_t)}


# ------------------------------------------------------------------------------------------------
# the evaluation
# ------------------------------------------------------------------------------------------------
def _summarize(sessions: list, seed: int) -> dict:
    pairs = {}
    for s in sessions:
        pairs.setdefault(s["run"], {})[s["warnings"]] = s
    runs = sorted(r for r, p in pairs.items() if True in p and False in p)
    off = [pairs[r][False] for r in runs]
    on = [pairs[r][True] for r in runs]
    n = len(runs)

    def side(lst):
        k_c = sum(s["collision"] for s in lst)
        k_n = sum(s["near_miss"] for s in lst)
        return {"collisions": k_c, "collision_rate": k_c / n if n else None,
                "collision_ci": list(wilson_interval(k_c, n)),
                "near_misses": k_n, "near_miss_rate": k_n / n if n else None,
                "near_miss_ci": list(wilson_interval(k_n, n)),
                "nominal_passed": sum(s["nominal_passed"] for s in lst),
                "time_limit": sum(s["stopped_because"] == "time_limit" for s in lst)}

    c_off = [s["collision"] for s in off]
    c_on = [s["collision"] for s in on]
    leads = [s["lead_time_s"] for s in on if s["lead_time_s"] is not None]
    red = reduction(c_off, c_on)
    ci = bootstrap_reduction_ci(c_off, c_on, seed=seed)
    city = {}
    if n and "threatened" in off[0]:
        k_t = sum(s["threatened"] or s["collision"] for s in off)
        city = {"city": {
            "threatened_off": k_t, "threatened_off_ci": list(wilson_interval(k_t, n)),
            "collisions_off_when_threatened": sum(s["collision"] for s in off if s["threatened"] or s["collision"]),
            "failing_ran_red_off": sum(s["failing_entry_colour"] == "red" for s in off),
            "failing_entry_boxes": sorted({s["failing_entry_box"] for s in off if s["failing_entry_box"]}),
            "nominal_red_entries": [sum(len(s["nominal_red_entries"]) for s in lst) for lst in (off, on)],
            "nominal_collisions": [sum(s["nominal_collisions"] for s in lst) for lst in (off, on)],
            "any_nominal_flagged_on": sum(bool(s["nominal_cars_flagged"]) for s in on) / n}}
    return {
        "runs": n,
        "off": side(off),
        "on": side(on),
        "reduction": red,
        "reduction_ci": list(ci) if ci is not None else None,
        "lead_time_s": {"median": float(np.median(leads)) if leads else None,
                        "min": float(np.min(leads)) if leads else None,
                        "max": float(np.max(leads)) if leads else None, "n_warned": len(leads)},
        "flagged_before_box": sum(s["flagged_before_box"] for s in on) / n if n else None,
        "nominal_flagged": sum(s["nominal_flagged"] for s in on) / n if n else None,
        "arrival_offset_s_median": (float(np.median([s["arrival_offset_s"] for s in off
                                                     if s["arrival_offset_s"] is not None]))
                                    if any(s["arrival_offset_s"] is not None for s in off) else None),
        **city,
    }


def safety_eval(runs: int, modes=None, detector="lstm", seed: int = 0, workers: int | None = None,
                duration_s: float | None = None, near_miss_m: float = DEFAULT_NEAR_MISS_M,
                detector_params=None, scenario=None, progress: bool = False, map_name: str = FIGURE_EIGHT_MAP,
                cars: int = 2) -> dict:
    """Run ``runs`` paired (warnings off / on) sessions per mode; returns the report dict.

    ``detector``: name/path (loaded once per worker) or a picklable Detector object;
    ``detector_params``: overrides of failure_detector.yaml; ``scenario``: a CrossingScenario
    (default: BatchCity's default crossing on the figure-eight, a SignalCrossingScenario on a map
    with signalized intersections); ``map_name``: the map; ``cars``: cars per session (car A
    nominal, car B failing, the rest nominal); ``duration_s`` None: 60 s on the figure-eight,
    90 s elsewhere.
    """
    from failure_injection.modes import FAILURE_MODES, MODES

    modes = list(modes) if modes else list(FAILURE_MODES)
    for m in modes:
        if m not in MODES:
            raise ValueError(f"--modes: unknown mode {m!r}; expected a subset of {', '.join(MODES)}")
    if int(runs) < 1:
        raise ValueError(f"--runs must be >= 1, got {runs!r}")
    from minicity_common.map import load_map

    try:
        load_map(map_name)
    except (OSError, ValueError) as exc:
        raise ValueError(f"--map: {exc}") from None
    car_names(int(cars))
    if map_name == FIGURE_EIGHT_MAP and int(cars) != 2:
        raise ValueError(f"--cars: the figure-eight crossing has two cars (car A, car B), got {cars!r}")
    if duration_s is None:
        duration_s = DEFAULT_DURATION_S if map_name == FIGURE_EIGHT_MAP else CITY_DURATION_S
    if not (duration_s > 0):
        raise ValueError(f"--duration must be > 0 s, got {duration_s!r}")
    if isinstance(detector, (str, Path)):
        _detector(detector, map_name)     # a bad name/path fails here, before any worker starts
    jobs = [{"mode": m, "run": r, "warnings": w, "session_seed": session_seed(seed, m, r), "detector": detector,
             "duration_s": float(duration_s), "near_miss_m": float(near_miss_m), "detector_params": detector_params,
             "scenario": scenario, "map": str(map_name), "cars": int(cars)}
            for m in modes for r in range(int(runs)) for w in (False, True)]
    workers = int(workers or os.cpu_count() or 1)
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    wall0 = time.perf_counter()
    sessions = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(jobs), unit="session", desc="safety-eval", dynamic_ncols=True)
    if workers == 1 or len(jobs) == 1:
        pool, it = None, map(run_session, jobs)
    else:
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        pool = ctx.Pool(min(workers, len(jobs)))
        it = pool.imap_unordered(run_session, jobs)
    try:
        for s in it:
            sessions.append(s)
            if bar is not None:
                bar.update(1)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
        if bar is not None:
            bar.close()
    sessions.sort(key=lambda s: (modes.index(s["mode"]), s["run"], s["warnings"]))
    per_mode = {m: _summarize([s for s in sessions if s["mode"] == m], seed) for m in modes}
    # all modes pooled: runs are renumbered so pairs stay paired
    pooled = [dict(s, run=(modes.index(s["mode"]), s["run"])) for s in sessions]
    report = {
        "detector": str(detector) if isinstance(detector, (str, Path)) else getattr(detector, "name", repr(detector)),
        "seed": int(seed), "runs_per_mode": int(runs), "modes": modes, "duration_s": float(duration_s),
        "map": str(map_name), "cars": int(cars),
        "near_miss_m": float(near_miss_m), "target_reduction": TARGET_REDUCTION,
        "per_mode": per_mode, "all": _summarize(pooled, seed),
        "wall_s": round(time.perf_counter() - wall0, 2),
        "sim_s": round(sum(s["duration_s"] for s in sessions), 1),
        "sessions": sessions,
    }
    return report


def _fmt_rate(k, n, ci):
    return f"{k}/{n} ({100 * k / n:.0f}% [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}])" if n else "-"


def markdown_table(report: dict) -> str:
    """The safety table: one row per mode and one for all modes pooled."""
    if report.get("map", FIGURE_EIGHT_MAP) != FIGURE_EIGHT_MAP:
        return _city_markdown_table(report)
    lines = [f"Safety evaluation: detector `{report['detector']}`, {report['runs_per_mode']} paired runs per mode "
             f"(warnings off / on), seed {report['seed']}; collision = car B (failing) touches car A at the box; "
             f"near miss = closer than {report['near_miss_m']} m without contact. Rates with Wilson 95% CI, "
             "reduction with paired bootstrap 95% CI; lead time = first warning at car A before car B enters the box; "
             "A falsely flagged = the nominal car was flagged (warnings on); time limit = sessions that ended "
             "with a car still waiting.",
             "",
             "| mode | runs | collisions off | collisions on | near misses off | near misses on | reduction | "
             "median lead time (s) | B flagged before box | A falsely flagged | time limit off/on |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = list(report["per_mode"].items()) + [("all", report["all"])]
    for mode, m in rows:
        n = m["runs"]
        red, lead, fb, fa = _shared_cells(m)
        stuck = f"{m['off']['time_limit']}/{m['on']['time_limit']}"
        name = f"**{mode}**" if mode == "all" else mode
        lines.append(f"| {name} | {n} | {_rate_cells(m)} | {red} | {lead} | {fb} | {fa} | {stuck} |")
    return "\n".join(lines) + "\n"


def _rate_cells(m) -> str:
    """Collisions off | on | near misses off | on, each k/n (rate [Wilson CI])."""
    n = m["runs"]
    return " | ".join(_fmt_rate(m[side][key], n, m[side][ci]) for key, ci in
                      (("collisions", "collision_ci"), ("near_misses", "near_miss_ci")) for side in ("off", "on"))


def _shared_cells(m) -> tuple:
    """(reduction, median lead time, B flagged before box, A falsely flagged) cells of a row."""
    red = "n/a (no collision off)" if m["reduction"] is None else f"{100 * m['reduction']:.0f}%"
    if m["reduction_ci"] is not None:
        red += f" [{100 * m['reduction_ci'][0]:.0f}, {100 * m['reduction_ci'][1]:.0f}]"
    lead = m["lead_time_s"]["median"]
    lead = "-" if lead is None else f"{lead:.1f} (n={m['lead_time_s']['n_warned']})"
    fb = "-" if m["flagged_before_box"] is None else f"{100 * m['flagged_before_box']:.0f}%"
    fa = "-" if m["nominal_flagged"] is None else f"{100 * m['nominal_flagged']:.0f}%"
    return red, lead, fb, fa


def _city_markdown_table(report: dict) -> str:
    """The safety table of a city run: the figure-eight's columns plus how often B threatened anyone."""
    lines = [f"Safety evaluation on map `{report['map']}`: detector `{report['detector']}`, {report['cars']} cars per "
             f"session, {report['runs_per_mode']} paired runs per mode (warnings off / on), seed {report['seed']}. "
             "Car A nominal cross traffic on green, car B failing runs its red light on a perpendicular approach, "
             "car C queued behind A, the others nominal on missions. Collision = car B touches any car near a box; "
             f"near miss = closer than {report['near_miss_m']} m without contact; B threatened = B inside a box "
             "together with a nominal car, or a collision (warnings off). Rates with Wilson 95% CI, reduction with "
             "paired bootstrap 95% CI; lead time = first warning at car A before car B enters the box; falsely "
             "flagged = car A / any nominal car was flagged (warnings on); nominal red entries / nominal-only "
             "collisions: off/on.",
             "",
             "| mode | runs | B threatened (off) | B ran red (off) | collisions off | collisions on | near misses off | "
             "near misses on | reduction | median lead time (s) | B flagged before box | A / any nominal falsely flagged | "
             "nominal red entries | nominal-only collisions | time limit off/on |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    rows = list(report["per_mode"].items()) + [("all", report["all"])]
    for mode, m in rows:
        n = m["runs"]
        c = m["city"]
        red, lead, fb, fa = _shared_cells(m)
        name = f"**{mode}**" if mode == "all" else mode
        lines.append(f"| {name} | {n} | {_fmt_rate(c['threatened_off'], n, c['threatened_off_ci'])} | "
                     f"{c['failing_ran_red_off']}/{n} | {_rate_cells(m)} | {red} | "
                     f"{lead} | {fb} | {fa} / {100 * c['any_nominal_flagged_on']:.0f}% | "
                     f"{c['nominal_red_entries'][0]}/{c['nominal_red_entries'][1]} | "
                     f"{c['nominal_collisions'][0]}/{c['nominal_collisions'][1]} | "
                     f"{m['off']['time_limit']}/{m['on']['time_limit']} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------------
def add_arguments(parser):
    parser.add_argument("--runs", type=int, default=20, help="paired sessions per mode (default 20)")
    parser.add_argument("--modes", nargs="+", default=None,
                        help="failure modes of car B (default: every failure mode)")
    parser.add_argument("--detector", default=None,
                        help="shipped model name or checkpoint/baseline path (default: the deployed one, "
                             "failure_detector.yaml's model)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every session (default 0)")
    parser.add_argument("--duration", type=float, default=None,
                        help=f"time limit of one session, sim s (default {DEFAULT_DURATION_S:g} on the figure-eight, "
                             f"{CITY_DURATION_S:g} on a city)")
    parser.add_argument("--map", default=CITY_MAP,
                        help=f"map name (default {CITY_MAP}: a map with signalized intersections, the red-light "
                             f"scenario with --cars cars; {FIGURE_EIGHT_MAP}: the two-car figure-eight crossing)")
    parser.add_argument("--cars", type=int, default=None,
                        help="cars per session (default 4 on a city; the figure-eight takes exactly 2)")
    parser.add_argument("--near-miss-m", type=float, default=DEFAULT_NEAR_MISS_M,
                        help=f"near-miss footprint distance, m (default {DEFAULT_NEAR_MISS_M})")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
    parser.add_argument("--json", default=None, help="write the full report (with every session) here")
    parser.add_argument("--markdown", default=None, help="write the markdown table here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    from intersection_manager.intersection_step import load_detector_params

    try:
        detector = args.detector or load_detector_params().model
        report = safety_eval(args.runs, args.modes, detector, args.seed, args.workers, args.duration,
                             args.near_miss_m, progress=not args.no_progress, map_name=args.map,
                             cars=args.cars if args.cars is not None
                             else (2 if args.map == FIGURE_EIGHT_MAP else CITY_DEFAULT_CARS))
    except (ValueError, OSError) as exc:
        print(f"minicity safety-eval: {exc}", file=sys.stderr)
        return 2
    table = markdown_table(report)
    print(table)
    print(f"{len(report['sessions'])} sessions, {report['sim_s']:.0f} sim s in {report['wall_s']:.0f} s wall")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(report, indent=1, default=float))
        print(f"wrote {args.json}")
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(table)
        print(f"wrote {args.markdown}")
    return 0
