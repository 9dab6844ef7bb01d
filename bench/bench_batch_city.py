"""Batch city speed (issue 15): 12 nominal cars on missions on the city map, 2 sim minutes of
``minicity drive-eval --batch`` (CarStep per car with mocap and stamped perception, lane observation
model, one signal controller per intersection, the evaluation's monitor), sim seconds per wall
second and per CPU second of the process.

Target >= 2 x real time on the wall: the 30-minute 12-car evaluation of issue 15 then takes at most
15 minutes on this 2-core machine and leaves the other core to a live SIL or the tests. The CPU
figure does not depend on what else runs; the wall figure does (the row names the 1-minute load
average at the start)."""
import os

ROWS_CARS, ROWS_MINUTES = 12, 2.0


def bench() -> list:
    from minicity_experiments.city_eval import CityEvalConfig, run_city_eval

    load = os.getloadavg()[0]
    result = run_city_eval(CityEvalConfig(map_name="city", cars=ROWS_CARS, minutes=ROWS_MINUTES, seed=0))
    o = result["overall"]
    what = f"{ROWS_CARS} cars, city, {ROWS_MINUTES:g} sim min"
    return [
        {"benchmark": "batch city", "metric": f"{what}: sim s per wall s (load {load:.1f} at start)",
         "value": o["x_real_time"], "unit": "x real time", "target": ">= 2"},
        {"benchmark": "batch city", "metric": f"{what}: sim s per CPU s of the process",
         "value": o["x_real_time_per_cpu_s"], "unit": "x real time per core", "target": ">= 2"},
    ]


if __name__ == "__main__":
    for r in bench():
        print(r)
