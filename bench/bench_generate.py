"""Batch SIL data generation speed (minicity generate): simulated car-seconds per wall second.

Rows: the lane-observation model and camera in the loop (render + real detector), each with 1
worker and with all cores. Every row runs whole runs through minicity_experiments.generate (bags
written to a temporary directory), one run per mode and worker (the default dataset's 2-minute
runs, balanced over the workers as in a 3-hour generation), so the x-real-time includes bag
writing, mocap and process start-up.
"""
import os
import tempfile

from failure_injection.modes import MODES
from minicity_experiments.generate import DEFAULT_CONFIG, GenerateParams, generate

RUN_S = {False: 120.0, True: 20.0}   # simulated seconds per run (camera in the loop is slow)


def _speed(camera: bool, workers: int) -> float:
    params = GenerateParams.from_yaml(DEFAULT_CONFIG, run_minutes=RUN_S[camera] / 60.0)
    n_runs = len(MODES) * workers      # whole rounds: no worker idles while another finishes
    with tempfile.TemporaryDirectory() as out:
        m = generate(out, hours=n_runs * RUN_S[camera] / 3600.0, modes=MODES, seed=0, workers=workers,
                     params=params, camera=camera, progress=False)
    if m["runs_failed"]:
        raise RuntimeError(f"bench_generate: {m['runs_failed']} run(s) failed")
    return m["car_hours"] * 3600.0 / m["wall_s"], m["x_real_time_per_core"]


def bench():
    cores = os.cpu_count() or 1
    rows = []
    for camera in (False, True):
        for workers in sorted({1, cores}):
            wall_x, core_x = _speed(camera, workers)
            name = f"{'camera in the loop' if camera else 'lane-observation model'}, {workers} worker(s), 1 car/run"
            rows.append({"benchmark": "generate", "metric": name + " (wall)", "value": round(wall_x, 1),
                         "unit": "x real time", "target": ">= 100" if (not camera and workers == cores) else ""})
            rows.append({"benchmark": "generate", "metric": name + " (per CPU-second of the workers)",
                         "value": core_x, "unit": "x real time per core", "target": ""})
    return rows


if __name__ == "__main__":
    for row in bench():
        print(row)
