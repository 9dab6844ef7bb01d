"""The failure_detector node runs torch on one OpenMP/MKL thread in every thread of its process
(rosutil.single_threaded_numerics_before_import; bench/bench_detector_node.py measures the CPU)."""
import ast
import os
import subprocess
import sys

import pytest
from hang_guard import hang_guard

from minicity_experiments.ros_session import ROOT


# inference on a thread of its own, as the node's worker does; prints the env and the OpenMP team
# size a parallel region of that thread gets (libgomp's, as loaded by torch; torch.set_num_threads
# on the main thread does not reach it)
PROBE = """
import ctypes, os, sys, threading
if sys.argv[1] == "call":
    from minicity_common.rosutil import single_threaded_numerics_before_import
    single_threaded_numerics_before_import()
import torch
torch.set_num_threads(1)            # what one_numeric_thread does, on the main thread only
net = torch.nn.Linear(256, 256)
x = torch.zeros(64, 256)
gomp = next(line.split()[-1] for line in open("/proc/self/maps") if "libgomp" in line)
team = []
def infer():
    with torch.inference_mode():
        net(x)
    team.append(ctypes.CDLL(gomp).omp_get_max_threads())
t = threading.Thread(target=infer)
t.start(); t.join()
print(os.environ.get("OMP_NUM_THREADS"), os.environ.get("MKL_NUM_THREADS"), team[0])
"""


def _probe(mode):
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE, mode], env=env, capture_output=True, text=True, timeout=hang_guard(120))
    assert out.returncode == 0, out.stderr
    omp, mkl, team = out.stdout.split()
    return omp, mkl, int(team)


def test_inference_thread_runs_one_openmp_thread():
    assert _probe("call") == ("1", "1", 1)
    # the mechanism the call prevents: without it the thread's parallel regions get every core
    assert _probe("skip")[2] == len(os.sched_getaffinity(0))


def test_refuses_once_torch_is_loaded():
    code = ("import torch; from minicity_common.rosutil import single_threaded_numerics_before_import as f; f()")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=hang_guard(120))
    assert out.returncode != 0 and "before torch is imported" in out.stderr


def test_failure_detector_calls_it_before_loading_torch():
    tree = ast.parse((ROOT / "src/intersection_manager/nodes/failure_detector").read_text())
    body = tree.body
    call = next(i for i, node in enumerate(body) if isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)
                and getattr(node.value.func, "id", "") == "single_threaded_numerics_before_import")
    torch_users = [i for i, node in enumerate(body) if isinstance(node, ast.ImportFrom)
                   and (node.module or "").startswith(("intersection_manager", "torch"))]
    assert torch_users and call < min(torch_users)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
