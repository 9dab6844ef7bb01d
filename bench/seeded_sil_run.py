"""One seeded batch-SIL workload, timed in this process (used by ``bench_batch_sil.py``).

Run with a tree's packages first on ``PYTHONPATH`` so the same workload can be timed on two
revisions side by side:

    python bench/seeded_sil_run.py generate OUT_DIR SIM_SECONDS    # city traffic, 8 cars -> OUT_DIR/*.bag
    python bench/seeded_sil_run.py generate_free OUT_DIR SIM_SECONDS  # free scenario, figure-eight, 2 cars
    python bench/seeded_sil_run.py closed_loop OUT_DIR SIM_SECONDS # 4 nominal cars, online CfC everywhere

Prints one json line: what ran, its sim seconds, car-seconds, wall and CPU seconds (start-up
excluded; start-up is reported apart) and, for the closed loop, the estimates' count and the
recorded poses' file. Only the public API of ``minicity_experiments`` is used, so older
revisions run it unchanged.
"""
import json
import sys
import time
from pathlib import Path

# the benchmark's settings (scripts/benchmark.sh): 8 cars, city traffic, training severities
CARS = 8
MODES = "nominal,nominal,nominal,nominal,periodic,lane_shift,speeding,manual".split(",")
SEVERITY = [0.3, 1.0]
SEED = 16
CLOSED_LOOP_CARS = 4


def generate(out_dir: Path, sim_s: float) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    from minicity_experiments.generate import GenerateParams, plan_runs, simulate_run

    params = GenerateParams.from_yaml(scenario="city_traffic", map_name="city", run_minutes=sim_s / 60.0,
                                      severity=SEVERITY)
    spec = plan_runs(CARS * sim_s / 3600.0, MODES, CARS, SEED, sim_s / 60.0)[0]
    startup_wall, startup_cpu = time.perf_counter() - t0, time.process_time() - c0
    entry = simulate_run(spec, params, out_dir)
    if entry["status"] != "ok":
        raise SystemExit(f"seeded_sil_run: the run failed: {entry.get('error')}")
    return {"workload": "generate", "sim_s": entry["duration_s"], "car_s": entry["duration_s"] * CARS,
            "wall_s": entry["wall_s"], "cpu_s": entry["cpu_s"], "startup_wall_s": round(startup_wall, 3),
            "startup_cpu_s": round(startup_cpu, 3), "bag": str(Path(out_dir) / spec.bag)}


def generate_free(out_dir: Path, sim_s: float) -> dict:
    """The free scenario (the figure-eight data): two cars per run on the all-way stop."""
    t0, c0 = time.perf_counter(), time.process_time()
    from minicity_experiments.generate import GenerateParams, plan_runs, simulate_run

    params = GenerateParams.from_yaml(run_minutes=sim_s / 60.0)
    spec = plan_runs(2 * sim_s / 3600.0, ["periodic", "nominal"], 2, SEED, sim_s / 60.0)[0]
    startup_wall, startup_cpu = time.perf_counter() - t0, time.process_time() - c0
    entry = simulate_run(spec, params, out_dir)
    if entry["status"] != "ok":
        raise SystemExit(f"seeded_sil_run: the run failed: {entry.get('error')}")
    return {"workload": "generate_free", "sim_s": entry["duration_s"], "car_s": entry["duration_s"] * 2,
            "wall_s": entry["wall_s"], "cpu_s": entry["cpu_s"], "startup_wall_s": round(startup_wall, 3),
            "startup_cpu_s": round(startup_cpu, 3), "bag": str(Path(out_dir) / spec.bag)}


def closed_loop(out_dir: Path, sim_s: float) -> dict:
    import numpy as np

    t0, c0 = time.perf_counter(), time.process_time()
    from minicity_experiments.city_eval import CityEvalConfig, build_city

    city = build_city(CityEvalConfig(map_name="city", cars=CLOSED_LOOP_CARS, minutes=sim_s / 60.0, seed=SEED,
                                     detector="cfc"))
    startup_wall, startup_cpu = time.perf_counter() - t0, time.process_time() - c0
    w0, p0 = time.perf_counter(), time.process_time()
    result = city.run(sim_s, stop_when=None)
    wall, cpu = time.perf_counter() - w0, time.process_time() - p0
    poses = Path(out_dir) / "closed_loop_poses.npz"
    np.savez(poses, t=result.t, poses=result.poses,
             p=np.array([e["probability"] for e in result.estimates], float))
    return {"workload": "closed_loop", "sim_s": result.duration_s, "car_s": result.duration_s * CLOSED_LOOP_CARS,
            "wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "startup_wall_s": round(startup_wall, 3),
            "startup_cpu_s": round(startup_cpu, 3), "estimates": len(result.estimates), "poses": str(poses)}


if __name__ == "__main__":
    kind, out, seconds = sys.argv[1], Path(sys.argv[2]), float(sys.argv[3])
    out.mkdir(parents=True, exist_ok=True)
    row = {"generate": generate, "generate_free": generate_free, "closed_loop": closed_loop}[kind](out, seconds)
    print(json.dumps(row))
