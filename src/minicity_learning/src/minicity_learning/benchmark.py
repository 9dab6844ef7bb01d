"""The detection benchmark of issue 16: accuracy with run-bootstrap CIs, delay, false flags, severity.

Every method is scored on the windows of a dataset split (``minicity dataset`` from the bags of
``minicity generate --scenario city_traffic``) at its DEPLOYED decision: flagged iff
``predict_proba >= threshold`` (failure_detector.yaml ``threshold``, 0.5; a fitted baseline's
``predict_proba`` is already its own decision ``score >= fitted threshold``, 0/1). Per run (one bag
x one car) the bags give the label timeline (FailureStatus: onset = the first unsafe status, not
before the car's first pose; the failing phase ends at the next safe status) and the failure
profile; the bags' ``generate_manifest.json`` gives the run's severity.

Columns (share of the column's windows classified correctly, %):

- ``all``: every window of the split;
- ``nominal`` .. ``manual``: the windows of that class, without the unseen profiles' windows;
- ``unseen``: the failing windows of runs whose profile is unseen in training (``steering_bias``,
  class periodic), in no class column;
- ``below_train_severity``: failing windows (seen profiles) of runs whose severity is below the
  training range (``--train-severity LO HI``, default each profile's own yaml range, the range the
  shipped models were trained on); these windows are ALSO in their class column.

Confidence intervals: 95 % percentile bootstrap over RUNS (runs drawn with replacement, every
metric recomputed from the drawn runs' windows; the same draws for every method).

Detection delay: per failing run, t_end of its first flagged window in the failing phase minus the
onset; a run with failing windows but none flagged is a miss. The dataset has no window spanning a
label change and none near an intersection, so the first failing window ends at least (L - 1) /
rate_hz (9.5 s) after the onset: ``floor_s`` is that earliest possible delay per run.

False flags: on windows labelled nominal, in time order within each run's nominal phase, every
flagged window after an unflagged one (or first in the phase) starts a new false-flag episode;
windows removed near intersections do not split an episode. Nominal hours = nominal windows x
stride / rate_hz (the driving the windows cover; time near intersections is not counted).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES

CLASS_COLUMNS = ("nominal", "periodic", "lane_shift", "speeding", "manual")
COLUMNS = ("all", *CLASS_COLUMNS, "unseen", "below_train_severity")
TITLES = {"all": "All", "nominal": "Nominal", "periodic": "Periodic", "lane_shift": "Lane Shift",
          "speeding": "Speeding", "manual": "Manual", "unseen": "Unseen variant",
          "below_train_severity": "Below train severity"}
GENERATE_MANIFEST = "generate_manifest.json"


@dataclass
class RunLabels:
    """Ground truth of one run (one bag x one car) beyond its windows' labels."""

    run: int
    vehicle: str
    bag: str                         # file name
    profile: str = "nominal"         # profile of its first failing phase ("nominal": never fails)
    severity: float | None = None    # the run's drawn severity (None: nominal or unknown)
    onset: float | None = None       # s, first unsafe status (not before the first pose)
    failure_end: float = math.inf    # s, end of the first failing phase
    changes: np.ndarray = field(default_factory=lambda: np.zeros(0))  # s, times the label changes
    # the windows an online detector sees from the onset to the end of the failing phase, built from
    # the raw stream as the dataset builds its own but keeping those that span the onset or lie
    # near a box (the dataset drops both): X [M, L, 3], t_end [M] (s)
    onset_X: np.ndarray | None = None
    onset_t_end: np.ndarray | None = None


@dataclass
class BenchmarkConfig:
    unseen_profiles: tuple = ("steering_bias",)
    train_severity: tuple | None = None     # (lo, hi) for every profile; None: each profile's yaml range
    severity_bins: int = 5
    bootstrap: int = 1000
    seed: int = 0
    window_step_s: float = 0.5              # stride / rate_hz: time between a run's consecutive windows

    def validate(self) -> None:
        if self.train_severity is not None:
            lo, hi = self.train_severity
            if not (0.0 <= lo <= hi <= 1.0):
                raise ValueError(f"--train-severity: need 0 <= LO <= HI <= 1, got {lo} {hi}")
        if isinstance(self.severity_bins, bool) or int(self.severity_bins) != self.severity_bins or self.severity_bins < 1:
            raise ValueError(f"--severity-bins: must be an integer >= 1, got {self.severity_bins!r}")
        if isinstance(self.bootstrap, bool) or int(self.bootstrap) != self.bootstrap or self.bootstrap < 0:
            raise ValueError(f"--bootstrap: must be an integer >= 0 (0: no intervals), got {self.bootstrap!r}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed or self.seed < 0:
            raise ValueError(f"--seed: must be an integer >= 0, got {self.seed!r}")
        if not self.window_step_s > 0:
            raise ValueError(f"window step must be > 0 s, got {self.window_step_s!r}")


# ------------------------------------------------------------------ ground truth from the bags

def split_runs_info(manifest: dict, split: str) -> list:
    """The manifest's ``runs`` entries of ``split`` ("all": every split)."""
    runs = manifest.get("runs")
    if not isinstance(runs, dict):
        raise ValueError("dataset manifest has no per-split `runs` list (not made by `minicity dataset`?)")
    splits = list(runs) if split == "all" else [split]
    return [r for s in splits for r in runs.get(s, [])]


def check_bags(manifest: dict, split: str, bags_dir) -> dict:
    """{bag name: path in ``bags_dir``} for every run of ``split``; errors name what is missing."""
    bags_dir = Path(bags_dir)
    if not bags_dir.is_dir():
        raise FileNotFoundError(f"--bags: not a directory: {bags_dir}")
    names = sorted({Path(r["file"]).name for r in split_runs_info(manifest, split)})
    missing = [n for n in names if not (bags_dir / n).is_file()]
    if missing:
        raise FileNotFoundError(f"--bags {bags_dir}: missing {len(missing)} bag(s) of the dataset's runs: "
                                f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}")
    return {n: bags_dir / n for n in names}


def _generate_cars(bags_dir) -> dict:
    """{(bag name, car): car entry} from ``bags_dir/generate_manifest.json`` ({} if there is none)."""
    path = Path(bags_dir) / GENERATE_MANIFEST
    if not path.is_file():
        return {}
    try:
        doc = json.loads(path.read_text())
        return {(r["bag"], c["name"]): c for r in doc.get("runs", []) for c in r.get("cars", [])}
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: not a generate manifest ({type(exc).__name__}: {exc})") from None


def run_labels_from_bags(manifest: dict, split: str, bags_dir, notes: list | None = None) -> dict:
    """{run id: :class:`RunLabels`} of the split's runs, from their bags (labels, first poses) and
    the generate manifest (severity)."""
    from minicity_learning.bagio import normalize_topic, read_bag

    notes = notes if notes is not None else []
    paths = check_bags(manifest, split, bags_dir)
    params = manifest.get("params") or {}
    pose_t = params.get("pose_topic", "/vrpn_client_node/{car}/pose")
    label_t = params.get("label_topic", "/{car}/failure_status")
    time_source = params.get("time_source", "header")
    cars = _generate_cars(bags_dir)
    if not cars:
        notes.append(f"no {GENERATE_MANIFEST} in the bag directory: severities unknown")
    by_bag: dict = {}
    for r in split_runs_info(manifest, split):
        by_bag.setdefault(Path(r["file"]).name, []).append(r)
    out = {}
    for name, runs in sorted(by_bag.items()):
        vehicles = [r["vehicle"] for r in runs]
        contents = read_bag(paths[name], pose_topics=[pose_t.format(car=v) for v in vehicles],
                            label_topics=None, time_source=time_source)
        streams = {normalize_topic(k): s for k, s in contents.streams.items()}
        by_topic = {normalize_topic(tl.topic): tl for tl in contents.labels.values()}
        for r in runs:
            v = r["vehicle"]
            tl = contents.labels.get(v) or by_topic.get(normalize_topic(label_t.format(car=v)))
            stream = streams.get(normalize_topic(pose_t.format(car=v)))
            if tl is None or stream is None or len(stream) == 0:
                raise ValueError(f"{name}: no label timeline or poses for {v} (run {r['run']} of the dataset)")
            keep = np.r_[True, tl.mode[1:] != tl.mode[:-1]]
            lab = RunLabels(int(r["run"]), v, name, changes=tl.t[keep][1:].astype(float))
            unsafe = np.flatnonzero(tl.unsafe)
            if len(unsafe):
                i = int(unsafe[0])
                lab.profile = tl.profile[i] or MODES[int(tl.mode[i])]
                lab.onset = max(float(tl.t[i]), float(stream.t[0]))
                later_safe = np.flatnonzero(~tl.unsafe[i:])
                lab.failure_end = float(tl.t[i + later_safe[0]]) if len(later_safe) else math.inf
                lab.onset_X, lab.onset_t_end = onset_windows(stream.t, stream.poses, lab.onset, lab.failure_end,
                                                             manifest)
                car = cars.get((name, v))
                sev = (car or {}).get("parameters", {}).get("severity")
                lab.severity = None if sev is None else float(sev)
                if cars and car is None:
                    notes.append(f"{name} {v}: not in {GENERATE_MANIFEST}: severity unknown")
            out[lab.run] = lab
    return out


def onset_windows(t, poses, onset: float, end: float, manifest: dict) -> tuple:
    """(X [M, L, 3], t_end [M]) of the windows ending in [onset, end) of one raw pose stream, with
    the dataset's resampling and gap rule (its manifest's L, rate_hz and params), none dropped."""
    from intersection_manager.windows import resample, sliding_windows, window_end_indices

    L, rate = int(manifest["L"]), float(manifest["rate_hz"])
    p = manifest.get("params") or {}
    xs, ends = [], []
    for t2, p2 in resample(np.asarray(t, float), np.asarray(poses, float), rate, float(p.get("max_gap_s", 0.5)),
                           p.get("bridge_gap_s"), p.get("max_plausible_speed_mps")):
        if len(t2) < L:
            continue
        e = t2[window_end_indices(len(t2), L, 1)]
        keep = (e >= onset) & (e < end)
        if keep.any():
            xs.append(sliding_windows(p2, L, 1)[keep])
            ends.append(e[keep])
    if not xs:
        return np.empty((0, L, 3), np.float32), np.empty(0)
    return np.concatenate(xs).astype(np.float32), np.concatenate(ends)


def onset_delays(detector, runs: dict, threshold: float) -> dict:
    """Detection delay as the online detector would have it: per failing run, the first of its
    :func:`onset_windows` at the deployed decision, minus the onset (windows spanning the onset
    count; the online hold rules near a box and for standing cars are not applied)."""
    failing = [lab for _, lab in sorted(runs.items()) if lab.onset is not None and lab.onset_X is not None]
    per_run = []
    if failing:
        X = np.concatenate([lab.onset_X for lab in failing])
        flags = deployed_flags(detector, X, np.asarray(detector.score(X), np.float64), threshold) if len(X) else \
            np.zeros(0, bool)
        k = 0
        for lab in failing:
            n = len(lab.onset_t_end)
            f, e = flags[k:k + n], lab.onset_t_end
            k += n
            entry = {"run": lab.run, "bag": lab.bag, "vehicle": lab.vehicle, "profile": lab.profile,
                     "severity": lab.severity, "onset_s": round(lab.onset, 3), "windows": int(n)}
            if n:
                entry["floor_s"] = round(float(e.min() - lab.onset), 3)
                entry["delay_s"] = round(float(e[f].min() - lab.onset), 3) if f.any() else None
            per_run.append(entry)
    return {"summary": summarize_delays(per_run), "per_run": per_run}


def training_severity_ranges(profiles, train_severity=None) -> dict:
    """{profile: (lo, hi)}: ``train_severity`` for all, else each profile's yaml ``severity``."""
    from failure_injection.profiles import load_profile

    out = {}
    for p in sorted(set(profiles)):
        if train_severity is not None:
            out[p] = tuple(map(float, train_severity))
            continue
        try:
            sev = load_profile(p).severity
        except (ValueError, FileNotFoundError):
            sev = None
        out[p] = tuple(map(float, sev)) if sev else None
    return out


# ------------------------------------------------------------------ metrics

def column_masks(y, mode, run, runs: dict, cfg: BenchmarkConfig) -> dict:
    """{column or ``sev_bin_i``: bool [N]} of the windows each column scores."""
    y, mode, run = np.asarray(y).astype(bool), np.asarray(mode), np.asarray(run)
    missing = sorted(set(np.unique(run).tolist()) - set(runs))
    if missing:
        raise ValueError(f"no ground truth for run(s) {missing[:5]} of the windows")
    ids = np.array(sorted(runs))
    pos = np.searchsorted(ids, run)
    prof = np.array([runs[i].profile for i in ids], dtype=object)[pos]
    sev = np.array([np.nan if runs[i].severity is None else runs[i].severity for i in ids])[pos]
    unseen = y & np.isin(prof, list(cfg.unseen_profiles))
    ranges = training_severity_ranges({runs[i].profile for i in ids if runs[i].profile != "nominal"},
                                      cfg.train_severity)
    lo = np.array([(ranges.get(runs[i].profile) or (np.nan, np.nan))[0] for i in ids])[pos]
    seen_fail = y & ~unseen
    masks = {"all": np.ones(len(y), bool)}
    for k in CLASS_COLUMNS:
        masks[k] = (mode == MODES.index(k)) & ~unseen
    masks["unseen"] = unseen
    masks["below_train_severity"] = seen_fail & (sev < lo)    # NaN (unknown) compares False
    edges = np.linspace(0.0, 1.0, int(cfg.severity_bins) + 1)
    b = np.clip(np.searchsorted(edges, sev, side="right") - 1, 0, len(edges) - 2)
    for i in range(len(edges) - 1):
        masks[f"sev_bin_{i}"] = seen_fail & np.isfinite(sev) & (b == i)
    return masks


def poisson_interval(k: int, exposure: float, level: float = 0.95) -> tuple:
    """Exact (Garwood) ``level`` interval of a Poisson rate from ``k`` events in ``exposure``."""
    from scipy.stats import chi2

    tail = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else chi2.ppf(tail, 2 * k) / 2.0
    hi = chi2.ppf(1.0 - tail, 2 * k + 2) / 2.0
    return float(lo / exposure), float(hi / exposure)


def bootstrap_weights(n_runs: int, n_boot: int, seed: int) -> np.ndarray:
    """[B, R] how often each run is drawn in each of B resamples (runs drawn with replacement)."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n_runs, size=(n_boot, n_runs))
    w = np.zeros((n_boot, n_runs))
    np.add.at(w, (np.repeat(np.arange(n_boot), n_runs), idx.ravel()), 1.0)
    return w


def _ratio_ci(num_r, den_r, W, scale=100.0):
    """Point value and 95 % CI of sum(num) / sum(den) with runs reweighted by each row of W."""
    den = float(np.sum(den_r))
    if den == 0:
        return None, None
    value = scale * float(np.sum(num_r)) / den
    if W is None or len(W) == 0:
        return value, None
    with np.errstate(invalid="ignore", divide="ignore"):
        b = scale * (W @ num_r) / (W @ den_r)
    b = b[np.isfinite(b)]
    return value, ([float(np.percentile(b, 2.5)), float(np.percentile(b, 97.5))] if len(b) else None)


def weighted_auc(scores, y, weights=None) -> float | None:
    """ROC AUC (ties count half: the trapezoid AUC of ``evaluation.roc_curve``), windows weighted."""
    scores, y = np.asarray(scores, float), np.asarray(y).astype(bool)
    w = np.ones(len(y)) if weights is None else np.asarray(weights, float)
    _, g = np.unique(scores, return_inverse=True)
    gp = np.bincount(g, w * y)
    gn = np.bincount(g, w * ~y)
    P, N = gp.sum(), gn.sum()
    if P == 0 or N == 0:
        return None
    below = np.cumsum(gn) - gn
    return float(np.sum(gp * (below + 0.5 * gn)) / (P * N))


def detection_delays(flags, y, run, t_end, runs: dict) -> dict:
    """Per failing run: onset, first failing window (floor) and first flagged window -> delay."""
    flags, y = np.asarray(flags).astype(bool), np.asarray(y).astype(bool)
    run, t_end = np.asarray(run), np.asarray(t_end, float)
    per_run = []
    for rid in sorted(runs):
        lab = runs[rid]
        if lab.onset is None:
            continue
        sel = (run == rid) & y & (t_end >= lab.onset) & (t_end < lab.failure_end)
        entry = {"run": rid, "bag": lab.bag, "vehicle": lab.vehicle, "profile": lab.profile,
                 "severity": lab.severity, "onset_s": round(lab.onset, 3), "windows": int(sel.sum())}
        if sel.any():
            entry["floor_s"] = round(float(t_end[sel].min() - lab.onset), 3)
            hit = sel & flags
            entry["delay_s"] = round(float(t_end[hit].min() - lab.onset), 3) if hit.any() else None
        per_run.append(entry)
    return {"summary": summarize_delays(per_run), "per_run": per_run}


def summarize_delays(per_run) -> dict:
    scored = [e for e in per_run if e["windows"] > 0]
    d = np.array([e["delay_s"] for e in scored if e["delay_s"] is not None], float)
    floors = np.array([e["floor_s"] for e in scored], float)
    misses = sum(e["delay_s"] is None for e in scored)
    return {"failing_runs": len(per_run), "runs_with_failing_windows": len(scored),
            "detected": int(len(d)), "misses": int(misses),
            "miss_share": round(misses / len(scored), 4) if scored else None,
            "median_s": round(float(np.median(d)), 3) if len(d) else None,
            "p90_s": round(float(np.percentile(d, 90)), 3) if len(d) else None,
            "floor_median_s": round(float(np.median(floors)), 3) if len(floors) else None}


def false_flag_episodes(flags, y, run, t_end, runs: dict) -> dict:
    """{run id: (episodes, nominal windows)}: nominal -> flagged transitions per run's nominal phases."""
    flags, y = np.asarray(flags).astype(bool), np.asarray(y).astype(bool)
    run, t_end = np.asarray(run), np.asarray(t_end, float)
    out = {}
    for rid in sorted(runs):
        sel = np.flatnonzero((run == rid) & ~y)
        if len(sel) == 0:
            out[rid] = (0, 0)
            continue
        sel = sel[np.argsort(t_end[sel], kind="stable")]
        phase = np.searchsorted(runs[rid].changes, t_end[sel], side="right")
        f = flags[sel]
        start = f & (np.r_[True, phase[1:] != phase[:-1]] | ~np.r_[False, f[:-1]])
        out[rid] = (int(start.sum()), int(len(sel)))
    return out


def score_method(flags, scores, y, mode, run, t_end, runs: dict, cfg: BenchmarkConfig, W=None,
                 masks=None) -> dict:
    """Every metric of one method (see the module doc); W from :func:`bootstrap_weights`."""
    flags, y, run = np.asarray(flags).astype(bool), np.asarray(y).astype(bool), np.asarray(run)
    masks = masks if masks is not None else column_masks(y, mode, run, runs, cfg)
    ids = np.array(sorted(runs))
    R = len(ids)
    pos = np.searchsorted(ids, run)
    correct = flags == y
    out = {"accuracy": {}}
    for key, m in masks.items():
        num = np.bincount(pos[m & correct], minlength=R).astype(float)
        den = np.bincount(pos[m], minlength=R).astype(float)
        value, ci = _ratio_ci(num, den, W)
        entry = {"value": None if value is None else round(value, 2),
                 "ci95": None if ci is None else [round(c, 2) for c in ci],
                 "windows": int(den.sum()), "runs": int((den > 0).sum())}
        out["accuracy"][key] = entry
    auc = weighted_auc(scores, y)
    auc_ci = None
    if auc is not None and W is not None and len(W):
        b = np.array([weighted_auc(scores, y, W[i][pos]) for i in range(len(W))], dtype=object)
        b = np.array([v for v in b if v is not None], float)
        auc_ci = [round(float(np.percentile(b, 2.5)), 4), round(float(np.percentile(b, 97.5)), 4)] if len(b) else None
    out["auc"] = {"value": None if auc is None else round(auc, 4), "ci95": auc_ci}
    out["delay"] = detection_delays(flags, y, run, t_end, runs)
    ep = false_flag_episodes(flags, y, run, t_end, runs)
    E = np.array([ep[i][0] for i in ids], float)
    H = np.array([ep[i][1] for i in ids], float) * cfg.window_step_s / 3600.0
    rate, rate_ci = _ratio_ci(E, H, W, scale=1.0)
    out["false_flags"] = {"episodes": int(E.sum()), "nominal_windows": int(sum(ep[i][1] for i in ids)),
                          "nominal_hours": round(float(H.sum()), 5),
                          "per_nominal_hour": None if rate is None else round(rate, 3),
                          "ci95": None if rate_ci is None else [round(c, 3) for c in rate_ci]}
    edges = np.linspace(0.0, 1.0, int(cfg.severity_bins) + 1)
    bins = [out["accuracy"].pop(f"sev_bin_{i}") for i in range(len(edges) - 1)]
    out["detection_vs_severity"] = {"edges": [round(e, 4) for e in edges.tolist()],
                                    "rate": [b["value"] for b in bins], "ci95": [b["ci95"] for b in bins],
                                    "windows": [b["windows"] for b in bins], "runs": [b["runs"] for b in bins]}
    return out


def compare_reports(report: dict, reference: dict) -> dict:
    """Every figure of ``report`` with a 95 % CI (accuracy per column, AUC, false flags per nominal
    hour) against the same method's figure in ``reference`` (another seed's report): is the value
    inside the reference's interval, and do the two intervals overlap? Methods or figures missing
    from either side are listed under ``skipped``.

    For two independent test sets of the same size and a calibrated interval, a value falls outside
    the other's 95 % interval about 17 % of the time (the difference of two estimates has sqrt(2)
    times the spread of one); overlapping intervals are the weaker, seed-symmetric check."""
    rows, skipped = [], []

    def figures(m):
        out = {f"accuracy.{c}": m["accuracy"].get(c) for c in COLUMNS}
        out["auc"] = m.get("auc")
        ff = m.get("false_flags") or {}
        out["false_flags_per_nominal_hour"] = {"value": ff.get("per_nominal_hour"), "ci95": ff.get("ci95")}
        return out

    for name, m in report["methods"].items():
        ref = reference["methods"].get(name)
        if ref is None:
            skipped.append(f"{name}: not in the reference")
            continue
        ours, theirs = figures(m), figures(ref)
        for key, entry in ours.items():
            other = theirs.get(key)
            if not entry or entry.get("value") is None or not other or other.get("value") is None \
                    or other.get("ci95") is None or entry.get("ci95") is None:
                skipped.append(f"{name} {key}: no value or interval on one side")
                continue
            lo, hi = other["ci95"]
            v, (vlo, vhi) = float(entry["value"]), entry["ci95"]
            rows.append({"method": name, "figure": key, "value": v, "ci95": [vlo, vhi], "reference": other["value"],
                         "reference_ci95": [lo, hi], "inside": bool(lo <= v <= hi),
                         "overlap": bool(vlo <= hi and lo <= vhi)})
    overall = [r for r in rows if r["figure"] == "accuracy.all"]
    return {"figures": len(rows), "inside": sum(r["inside"] for r in rows), "overlap": sum(r["overlap"] for r in rows),
            "overall_inside": sum(r["inside"] for r in overall), "overall": len(overall),
            "outside": [r for r in rows if not r["inside"]], "rows": rows, "skipped": skipped}


def comparison_text(comparison: dict, reference_name: str) -> list:
    """Markdown lines summarising :func:`compare_reports`."""
    c = comparison
    lines = [f"against {reference_name}: {c['inside']} of {c['figures']} figures inside the reference's 95 % "
             f"interval ({c['overall_inside']} of {c['overall']} overall accuracies), {c['overlap']} of "
             f"{c['figures']} intervals overlap it"]
    for r in c["outside"]:
        lines.append(f"outside: {r['method']} {r['figure']} {r['value']:.4g} [{r['ci95'][0]:.4g}, {r['ci95'][1]:.4g}] "
                     f"vs {r['reference']:.4g} [{r['reference_ci95'][0]:.4g}, {r['reference_ci95'][1]:.4g}]"
                     + ("" if r["overlap"] else " (no overlap)"))
    return lines


# ------------------------------------------------------------------ output

def _fmt_ci(entry, digits=1):
    if entry is None or entry.get("value") is None:
        return "n/a"
    v = f"{entry['value']:.{digits}f}"
    ci = entry.get("ci95")
    return v if ci is None else f"{v} [{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def markdown_table(methods: dict, title: str, notes=()) -> str:
    """One row per method: accuracies [CI], AUC [CI], delay, misses, false flags per nominal hour."""
    cols = COLUMNS
    head = ["Method", *(TITLES[c] for c in cols), "AUC", "Delay median / p90 [s]", "Misses",
            "Online delay median / p90 [s]", "Online misses", "False flags / nominal h"]
    lines = [f"**{title}**", "", "| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for name, m in methods.items():
        delays = []
        for key in ("delay", "delay_online"):
            d = (m.get(key) or {}).get("summary")
            if d is None:
                delays += ["n/a", "n/a"]
                continue
            delays.append("n/a" if d["median_s"] is None else f"{d['median_s']:.1f} / {d['p90_s']:.1f}")
            delays.append(f"{d['misses']} / {d['runs_with_failing_windows']}" if d["runs_with_failing_windows"]
                          else "n/a")
        ff = m["false_flags"]
        ff_s = "n/a" if ff["per_nominal_hour"] is None else _fmt_ci(
            {"value": ff["per_nominal_hour"], "ci95": ff["ci95"]}, 2)
        row = [name, *(_fmt_ci(m["accuracy"][c]) for c in cols), _fmt_ci(m["auc"], 3), *delays, ff_s]
        lines.append("| " + " | ".join(row) + " |")
    if notes:
        lines += [""] + [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def plot_detection_vs_severity(methods: dict, path) -> Path:
    """One line per method: share of failing windows flagged per severity bin (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name, m in methods.items():
        s = m["detection_vs_severity"]
        e = np.array(s["edges"])
        mid = 0.5 * (e[:-1] + e[1:])
        rate = np.array([np.nan if r is None else r for r in s["rate"]], float)
        ax.plot(mid, rate, marker="o", label=name)
    ax.set(xlabel="run severity s (0 subtle .. 1 gross)", ylabel="failing windows flagged [%]",
           xlim=(0, 1), ylim=(-2, 102), title="Detection rate against severity (seen profiles)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ the whole benchmark

def deployed_flags(detector, X, scores, threshold: float) -> np.ndarray:
    """The online decision ``predict_proba >= threshold`` (a network's score is its probability)."""
    proba = scores if detector.score == detector.predict_proba else detector.predict_proba(X)
    return np.asarray(proba, float) >= float(threshold)


def load_split_windows(dataset_dir, split: str) -> dict:
    """The five arrays of ``split`` ("all": every split concatenated)."""
    from minicity_learning.dataset_format import SPLITS, load_split

    parts = [load_split(dataset_dir, s, with_arrays=True) for s in (SPLITS if split == "all" else [split])]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def run_benchmark(dataset_dir, bags_dir, specs=None, *, split="test", models_dir=None, config_path=None,
                  map_name=None, threshold=0.5, cfg: BenchmarkConfig | None = None, runs=None, echo=print):
    """Score every detector -> (report dict, [evaluation.MethodResult] for plots, arrays, detectors).

    ``runs``: {run id: RunLabels} (default: read from the bags in ``bags_dir``)."""
    from minicity_learning.dataset_format import load_manifest
    from minicity_learning.evaluation import TABLE_ORDER, MethodResult, accuracy_by_class, resolve_detectors

    cfg = cfg or BenchmarkConfig()
    manifest = load_manifest(dataset_dir)
    params = manifest.get("params") or {}
    cfg.window_step_s = float(params.get("stride", 1)) / float(manifest["rate_hz"])
    cfg.validate()
    if not 0.0 <= float(threshold) <= 1.0:
        raise ValueError(f"--threshold: must be a probability in [0, 1], got {threshold}")
    notes = []
    if runs is None:
        check_bags(manifest, split, bags_dir)          # before any model is loaded
    map_name = map_name or params.get("map_name")
    detectors, fit_notes = resolve_detectors(specs, dataset_dir, config_path, models_dir, map_name)
    if not detectors:
        raise ValueError("no models to evaluate")
    notes += fit_notes
    a = load_split_windows(dataset_dir, split)
    if len(a["y"]) == 0:
        raise ValueError(f"{dataset_dir}: the {split} split is empty")
    if runs is None:
        echo(f"[benchmark] reading the label timelines of {len(set(a['run'].tolist()))} runs from the bags")
        runs = run_labels_from_bags(manifest, split, bags_dir, notes)
    present = set(a["run"].tolist())
    runs = {r: runs[r] for r in sorted(present) if r in runs}     # column_masks refuses a run without
    masks = column_masks(a["y"], a["mode"], a["run"], runs, cfg)
    W = bootstrap_weights(len(runs), int(cfg.bootstrap), int(cfg.seed)) if cfg.bootstrap else None
    rank = {n: i for i, n in enumerate(TABLE_ORDER)}
    detectors = sorted(detectors, key=lambda d: (rank.get(d.name.split(" (")[0], len(rank)), d.name))
    methods, results = {}, []
    for det in detectors:
        echo(f"[benchmark] {det.name}")
        scores = np.asarray(det.score(a["X"]), dtype=np.float64)
        flags = deployed_flags(det, a["X"], scores, threshold)
        m = score_method(flags, scores, a["y"], a["mode"], a["run"], a["t_end"], runs, cfg, W, masks)
        is_net = det.score == det.predict_proba
        m["delay_online"] = onset_delays(det, runs, threshold)
        m["decision"] = (f"probability >= {threshold:g}" if is_net
                         else f"score >= fitted threshold {float(det.threshold):.6g}")
        m["params"] = int(det.n_params)
        methods[det.name] = m
        results.append(MethodResult(det.name, int(det.n_params), accuracy_by_class(flags, a["y"], a["mode"]),
                                    scores, flags.astype(np.uint8), float(threshold)))
    profiles = {}
    for lab in runs.values():
        p = profiles.setdefault(lab.profile, {"runs": 0, "severity": []})
        p["runs"] += 1
        if lab.severity is not None:
            p["severity"].append(lab.severity)
    for p in profiles.values():
        s = p.pop("severity")
        p["severity_range"] = [round(min(s), 4), round(max(s), 4)] if s else None
    ranges = training_severity_ranges([p for p in profiles if p != "nominal" and p not in cfg.unseen_profiles],
                                      cfg.train_severity)
    report = {
        "split": split, "threshold": float(threshold), "map_name": map_name,
        "config": {"unseen_profiles": list(cfg.unseen_profiles), "train_severity": ranges,
                   "train_severity_source": "--train-severity" if cfg.train_severity else "profile yaml",
                   "severity_bins": int(cfg.severity_bins), "bootstrap": int(cfg.bootstrap), "seed": int(cfg.seed),
                   "window_step_s": cfg.window_step_s},
        "windows": {k: int(v.sum()) for k, v in masks.items() if not k.startswith("sev_bin_")},
        "runs": len(runs), "profiles": profiles, "notes": notes, "methods": methods,
    }
    return report, results, a, detectors
