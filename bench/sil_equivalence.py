"""Compare two seeded batch-SIL outputs of ``seeded_sil_run.py``: the same poses to float tolerance?

    python bench/sil_equivalence.py REFERENCE_BAG CANDIDATE_BAG
    python bench/sil_equivalence.py REFERENCE.npz CANDIDATE.npz

Prints one json line: per stream the message counts and the largest position / yaw difference
over the common messages, and ``equal`` (same counts, same stamps, positions within ``TOL_M`` and
yaw within ``TOL_RAD``).
"""
import json
import sys

import numpy as np

TOL_M = 1e-6       # m
TOL_RAD = 1e-6     # rad


def _streams(path):
    if str(path).endswith(".npz"):
        d = np.load(path)
        poses = d["poses"]
        out = {f"car{j + 1}": (d["t"], poses[:, j]) for j in range(poses.shape[1])}
        out["estimates"] = (np.arange(len(d["p"]), dtype=float), np.c_[d["p"], d["p"], d["p"]])
        return out
    from minicity_learning.bagio import read_pose_streams

    return {k: (s.t, s.poses) for k, s in read_pose_streams(path).items()}


def compare(reference, candidate) -> dict:
    a, b = _streams(reference), _streams(candidate)
    rows, equal = {}, set(a) == set(b)
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            rows[k] = {"missing_in": "candidate" if k not in b else "reference"}
            continue
        (ta, pa), (tb, pb) = a[k], b[k]
        n = min(len(ta), len(tb))
        same_t = len(ta) == len(tb) and bool(np.array_equal(ta, tb))
        dpos = float(np.max(np.hypot(*(pa[:n, :2] - pb[:n, :2]).T))) if n else 0.0
        dyaw = float(np.max(np.abs(np.angle(np.exp(1j * (pa[:n, 2] - pb[:n, 2])))))) if n else 0.0
        ok = same_t and dpos <= TOL_M and dyaw <= TOL_RAD
        equal &= ok
        first = None
        if not ok and n:
            bad = np.flatnonzero((np.hypot(*(pa[:n, :2] - pb[:n, :2]).T) > TOL_M))
            first = float(ta[bad[0]]) if len(bad) else None
        rows[k] = {"n_ref": len(ta), "n_new": len(tb), "same_stamps": same_t, "max_dpos_m": dpos,
                   "max_dyaw_rad": dyaw, "first_diff_t": first}
    return {"equal": bool(equal), "tol_m": TOL_M, "tol_rad": TOL_RAD, "streams": rows}


if __name__ == "__main__":
    print(json.dumps(compare(sys.argv[1], sys.argv[2])))
