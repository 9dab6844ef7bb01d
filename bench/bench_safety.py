"""Safety evaluation: intersection collisions caused by failing cars, warnings off vs on.

Runs ``minicity safety-eval`` (minicity_experiments.cli_safety_eval) in the headless batch SIL:
``BENCH_SAFETY_RUNS`` paired sessions per mode (default 20) for the modes periodic, lane_shift,
speeding, manual, with the detector ``BENCH_SAFETY_DETECTOR`` (default: the shipped ``cfc``) and
``BENCH_SAFETY_WORKERS`` processes (default: all cores). A session is ~25-30 s of sim time, about
1 s of CPU, so the default is ~160 sessions, ~3-4 min on 2 cores.
Target (issue 9): warnings cut intersection collisions caused by failing cars by >= 90%.
Run: PYTHONPATH=... python bench/bench_safety.py
"""
from __future__ import annotations

import os

MODES = ("periodic", "lane_shift", "speeding", "manual")


def bench() -> list:
    from minicity_experiments.cli_safety_eval import safety_eval

    runs = int(os.environ.get("BENCH_SAFETY_RUNS", "20"))
    detector = os.environ.get("BENCH_SAFETY_DETECTOR", "cfc")
    workers = int(os.environ.get("BENCH_SAFETY_WORKERS", "0")) or None
    try:
        report = safety_eval(runs, MODES, detector, seed=0, workers=workers)
    except FileNotFoundError as exc:     # no shipped model yet: report it instead of failing the suite
        return [{"benchmark": "safety", "metric": f"skipped: {exc}".splitlines()[0][:120], "value": float("nan"),
                 "unit": "", "target": ">= 90% collision reduction"}]
    rows = []
    for mode, m in list(report["per_mode"].items()) + [("all", report["all"])]:
        tag = f"safety {mode} ({m['runs']} runs, {report['detector']})"
        red = m["reduction"]
        ci = m["reduction_ci"]
        rows.append({"benchmark": tag, "metric": "collision reduction warnings on vs off"
                     + (f" (95% CI {100 * ci[0]:.0f}-{100 * ci[1]:.0f}%)" if ci else ""),
                     "value": round(100 * red, 1) if red is not None else float("nan"), "unit": "%",
                     "target": ">= 90"})
        rows.append({"benchmark": tag, "metric": "collision rate warnings off",
                     "value": round(100 * m["off"]["collision_rate"], 1), "unit": "%", "target": ""})
        rows.append({"benchmark": tag, "metric": "collision rate warnings on",
                     "value": round(100 * m["on"]["collision_rate"], 1), "unit": "%", "target": ""})
        rows.append({"benchmark": tag, "metric": "near-miss rate warnings on",
                     "value": round(100 * m["on"]["near_miss_rate"], 1), "unit": "%", "target": ""})
        lead = m["lead_time_s"]["median"]
        rows.append({"benchmark": tag, "metric": "median warning lead time",
                     "value": round(lead, 2) if lead is not None else float("nan"), "unit": "s", "target": "> 0"})
    rows.append({"benchmark": "safety", "metric": f"wall time ({len(report['sessions'])} sessions, "
                 f"{report['sim_s']:.0f} sim s)", "value": report["wall_s"], "unit": "s", "target": ""})
    return rows


if __name__ == "__main__":
    for row in bench():
        print(row)
