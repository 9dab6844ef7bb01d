"""The batch SIL's speed, side by side with a reference revision in one run, and where its time goes.

Workloads (``bench/seeded_sil_run.py``, each in a process of its own, one after another):

* ``generate``: one city-traffic run of ``minicity generate`` at the detection benchmark's settings
  (8 cars on the city map, a 5-minute run, training modes and severities, bag written);
* ``closed_loop``: the batch city of the closed-loop false-flag count (4 nominal cars on missions,
  every intersection computer with the deployed CfC online, warnings on).

Each runs on this tree and on ``REFERENCE_REV`` (``git archive`` into a temporary directory, its
packages first on ``PYTHONPATH``), ``REPEATS`` times each, interleaved, the best run of each
counted. Speed is car-seconds simulated per CPU second of the process (x real time per busy core;
start-up apart), so a loaded machine changes it little. The outputs
of the two revisions are compared (``bench/sil_equivalence.py``: the same poses to 1e-6). The
last rows are a cProfile of this tree's ``generate`` run, by component (share of the run's time).
"""
import json
import os
import pstats
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REFERENCE_REV = "4c76708"       # the batch SIL before the single composition and its speed-up
SIM_S = {"generate": 300.0, "closed_loop": 300.0}
REPEATS = 2                     # runs of each revision, interleaved
TARGET = 5.0                    # x the reference's speed per busy core

# cProfile functions -> components, by the first matching (path part, function name or "") rule
COMPONENTS = [
    ("planner", ("minicity_autonomy/planner.py", "")),
    ("controller, mux, noisy driver", ("minicity_autonomy/controller.py", ""), ("minicity_autonomy/mux.py", ""),
     ("failure_injection/", "")),
    ("car step, localization, perception, intersection client",
     ("minicity_autonomy/", "")),
    ("map queries", ("minicity_common/map.py", "")),
    ("geometry", ("minicity_common/geometry.py", "")),
    ("lane observation", ("minicity_experiments/lane_observation.py", "")),
    ("mocap", ("minicity_sim/mocap.py", "")),
    ("vehicle model, world", ("minicity_sim/", "")),
    ("intersection computers", ("intersection_manager/", "")),
    ("bag writing", ("minicity_learning/bagio.py", ""), ("rosbags/", "")),
    ("batch SIL loop, handovers", ("minicity_experiments/", "")),
]


def _tree(rev: str, into: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], stdout=subprocess.PIPE, check=False)
    if archive.returncode != 0:
        raise RuntimeError(f"bench_batch_sil: revision {rev} is not in this clone's history "
                           f"(git archive failed); fetch it or change REFERENCE_REV")
    into.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive.stdout, check=True)
    return into


def _pythonpath(tree: Path) -> str:
    dirs = sorted(str(p) for p in (tree / "src").glob("*/src"))
    return os.pathsep.join(dirs + [os.environ.get("PYTHONPATH", "")])


def _run(kind: str, out: Path, tree: Path = None, profile: Path = None) -> dict:
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = _pythonpath(tree)
    cmd = [sys.executable]
    if profile is not None:
        cmd += ["-m", "cProfile", "-o", str(profile)]
    cmd += [str(HERE / "seeded_sil_run.py"), kind, str(out), str(SIM_S[kind])]
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=env, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _equal(kind: str, ref: dict, new: dict) -> bool:
    sys.path.insert(0, str(HERE))
    from sil_equivalence import compare

    key = "bag" if kind.startswith("generate") else "poses"
    return compare(ref[key], new[key])["equal"]


def component_shares(profile: Path) -> dict:
    """{component: share of the profiled run's time} from a cProfile dump (exclusive times)."""
    stats = pstats.Stats(str(profile)).stats
    total = sum(v[2] for v in stats.values())
    shares = {name: 0.0 for name, *_ in COMPONENTS}
    shares["numpy, python, other"] = 0.0
    for (path, _line, func), v in stats.items():
        path = path.replace(os.sep, "/")
        for name, *rules in COMPONENTS:
            if any(part in path and (not fn or fn == func) for part, fn in rules):
                shares[name] += v[2]
                break
        else:
            shares["numpy, python, other"] += v[2]
    return {k: v / total for k, v in shares.items()}


def bench() -> list:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        ref_tree = _tree(REFERENCE_REV, tmp / "reference")
        for kind in ("generate", "closed_loop"):
            # interleaved repeats, the best of each: a neighbour's load only ever adds CPU time
            refs, news = [], []
            for k in range(REPEATS):
                refs.append(_run(kind, tmp / f"ref_{kind}_{k}", ref_tree))
                news.append(_run(kind, tmp / f"new_{kind}_{k}"))
            ref, new = min(refs, key=lambda r: r["cpu_s"]), min(news, key=lambda r: r["cpu_s"])
            ref_x, new_x = ref["car_s"] / ref["cpu_s"], new["car_s"] / new["cpu_s"]
            what = ("city traffic, 8 cars, 5-min run, bag written" if kind == "generate"
                    else "closed-loop batch city, 4 nominal cars, CfC online at 3 intersections")
            rows += [
                {"benchmark": "batch SIL", "metric": f"{what}: reference {REFERENCE_REV}", "value": round(ref_x, 1),
                 "unit": "x real time per busy core", "target": ""},
                {"benchmark": "batch SIL", "metric": f"{what}: this tree", "value": round(new_x, 1),
                 "unit": "x real time per busy core", "target": ">= 360" if kind == "generate" else ""},
                {"benchmark": "batch SIL", "metric": f"{what}: speed-up over {REFERENCE_REV}",
                 "value": round(new_x / ref_x, 2), "unit": "x", "target": f">= {TARGET:g}"},
                {"benchmark": "batch SIL", "metric": f"{what}: CPU s per car-hour, this tree",
                 "value": round(3600.0 * new["cpu_s"] / new["car_s"], 1), "unit": "s", "target":
                 "< 10" if kind == "generate" else ""},
                {"benchmark": "batch SIL", "metric": f"{what}: start-up (imports, map, models), this tree",
                 "value": new["startup_cpu_s"], "unit": "CPU s", "target": ""},
                {"benchmark": "batch SIL", "metric": f"{what}: same poses as {REFERENCE_REV} (1 = yes)",
                 "value": int(_equal(kind, ref, new)), "unit": "", "target": "1"},
            ]
        profile = tmp / "generate.prof"
        _run("generate", tmp / "profiled", profile=profile)
        for name, share in sorted(component_shares(profile).items(), key=lambda kv: -kv[1]):
            rows.append({"benchmark": "batch SIL profile", "metric": f"city traffic generate, this tree: {name}",
                         "value": round(100.0 * share, 1), "unit": "% of the run (cProfile)", "target": ""})
    return rows


if __name__ == "__main__":
    for r in bench():
        print(r)
