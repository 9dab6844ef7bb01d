"""Tiny synthetic FailureNet datasets in the exact on-disk dataset format (for tests and benchmarks).

A run is one car driving a circular or straight road with a simple heading/lateral-error
controller, simulated at ``sim_hz`` and sampled at ``rate_hz``; each failure mode perturbs it:

- nominal: 0.3 m/s, small steering noise;
- periodic: piecewise-constant random additive steering and speed noise (paper eq. 1);
- lane_shift: the tracked lateral offset jumps between +-0.3 m every few seconds;
- speeding: 0.5 m/s with a weaving steering oscillation;
- manual: jerky joystick driving, random speed levels and steering impulses.

Runs are split whole into train/val/test (no window of a run leaks into another split), then cut
into sliding windows of L poses, written by :func:`minicity_learning.dataset_format.write_dataset`
(the format ``minicity dataset`` writes; theta wrapped to [-pi, pi)).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES, is_unsafe, mode_index
from intersection_manager.windows import sliding_windows, wrap_angle
from minicity_learning.dataset_format import SPLITS, empty_split, write_dataset


def _road(rng: np.random.Generator):
    """A random road: returns f(x, y, theta, offset) -> (lateral error left-positive, heading error, curvature)."""
    if rng.random() < 0.7:
        radius = rng.uniform(1.0, 3.0)
        center = rng.uniform(-5.0, 5.0, size=2)
        turn = 1.0 if rng.random() < 0.5 else -1.0  # +1 counter-clockwise
        start_angle = rng.uniform(-math.pi, math.pi)
        start = center + radius * np.array([math.cos(start_angle), math.sin(start_angle)])
        start_heading = start_angle + turn * math.pi / 2

        def errors(x, y, theta, offset):
            dx, dy = x - center[0], y - center[1]
            dist = math.hypot(dx, dy)
            lateral_left = turn * ((radius + offset) - dist)
            tangent = math.atan2(dy, dx) + turn * math.pi / 2
            return lateral_left, float(wrap_angle(theta - tangent)), turn / (radius + offset)
    else:
        start = rng.uniform(-5.0, 5.0, size=2)
        start_heading = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(start_heading), math.sin(start_heading)])

        def errors(x, y, theta, offset):
            rel = np.array([x, y]) - start
            lateral_left = direction[0] * rel[1] - direction[1] * rel[0] - offset
            return float(lateral_left), float(wrap_angle(theta - start_heading)), 0.0
    return start, start_heading, errors


def simulate_run(mode: str, rng: np.random.Generator, duration_s: float = 30.0,
                 rate_hz: float = 2.0, sim_hz: float = 20.0) -> np.ndarray:
    """One run of ``mode``: poses [M, 3] sampled at ``rate_hz`` (theta wrapped to [-pi, pi))."""
    mode_index(mode)
    start, heading, errors = _road(rng)
    x, y, theta = float(start[0]), float(start[1]), float(heading)
    dt = 1.0 / sim_hz
    steps = int(round(duration_s * sim_hz))
    every = int(round(sim_hz / rate_hz))
    v_target = 0.5 if mode == "speeding" else 0.3
    offset, v_noise, w_noise = 0.0, 0.0, 0.0
    weave_phase = rng.uniform(0, 2 * math.pi)
    next_change = 0.0
    out = []
    for k in range(steps):
        t = k * dt
        if t >= next_change:  # piecewise-constant disturbances
            if mode == "periodic":
                v_noise, w_noise = rng.normal(0, 0.1), rng.normal(0, 0.8)
                next_change = t + rng.uniform(0.5, 1.0)
            elif mode == "lane_shift":
                offset = rng.choice([-0.3, 0.3])
                next_change = t + rng.uniform(3.0, 6.0)
            elif mode == "manual":
                v_noise = rng.uniform(-0.2, 0.25)
                w_noise = rng.normal(0, 1.2) if rng.random() < 0.5 else 0.0
                next_change = t + rng.uniform(0.5, 2.0)
            else:
                next_change = math.inf
        lateral, heading_err, curvature = errors(x, y, theta, offset)
        v = max(0.02, v_target + v_noise)
        omega = v * curvature - 2.0 * v * lateral - 1.5 * heading_err + w_noise
        omega += rng.normal(0, 0.03)
        if mode == "speeding":
            omega += 0.35 * math.sin(2 * math.pi * 0.4 * t + weave_phase)
        if k % every == 0:
            out.append((x, y, theta))
        x += v * math.cos(theta) * dt
        y += v * math.sin(theta) * dt
        theta = float(wrap_angle(theta + omega * dt))
    return np.asarray(out, dtype=np.float64)


def make_synthetic_dataset(out_dir, runs_per_split: dict | None = None, L: int = 20,
                           rate_hz: float = 2.0, duration_s: float = 30.0, stride: int = 2,
                           seed: int = 0, modes=MODES) -> Path:
    """Write a synthetic dataset directory and return its path.

    Args:
        out_dir: directory to create (may exist; its dataset files are overwritten).
        runs_per_split: runs of EACH mode per split, default {"train": 3, "val": 1, "test": 1}.
        L: window length (poses); rate_hz: sampling rate (Hz); duration_s: length of a run (s);
        stride: window stride (samples); seed: RNG seed (the output is a pure function of it);
        modes: the failure modes to simulate (default all of MODES).
    """
    for mode in modes:
        mode_index(mode)
    runs_per_split = runs_per_split or {"train": 3, "val": 1, "test": 1}
    rng = np.random.default_rng(seed)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    arrays, counts, run_id = {}, {}, 0
    for split in SPLITS:
        parts = {k: [] for k in ("X", "y", "mode", "run", "t_end")}
        for mode in modes:
            for _ in range(int(runs_per_split.get(split, 0))):
                poses = simulate_run(mode, rng, duration_s, rate_hz)
                windows = sliding_windows(poses, L, stride)
                n = len(windows)
                parts["X"].append(windows.astype(np.float32))
                parts["y"].append(np.full(n, int(is_unsafe(mode)), np.uint8))
                parts["mode"].append(np.full(n, mode_index(mode), np.uint8))
                parts["run"].append(np.full(n, run_id, np.int32))
                parts["t_end"].append((np.arange(n) * stride + L - 1) / rate_hz)
                run_id += 1
        arrays[split] = ({k: np.concatenate(v) for k, v in parts.items()} if parts["X"]
                         else empty_split(L))
        counts[split] = {m: int((arrays[split]["mode"] == i).sum()) for i, m in enumerate(MODES)}
    write_dataset(out_dir, arrays, L, rate_hz, {
        "counts": counts,
        "source": {"generator": "minicity_learning.synthetic", "seed": int(seed),
                   "runs_per_split": runs_per_split, "duration_s": duration_s, "stride": stride,
                   "modes": list(modes)}})
    return out_dir
