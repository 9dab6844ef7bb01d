"""Delay against false alarms on a dataset split's continuous tracks, streaming and windowed alike.

Every method turns a split's tracks into one score per sample, then into alarms:

- a streaming network (``stream-*`` checkpoint): its logit per sample, from a zero state at the
  start of each segment; alarms by its own calibrated CUSUM rule (the deployed operating point);
- a windowed network or baseline (the paper's formulation): the probability of the window of the
  last L samples, at every sample with L samples behind it in its segment (near intersections
  too, as the node sees them); alarms when its score reaches the detector's threshold (a network's
  probability 0.5; a baseline's fitted threshold on its statistic).

Tracks are cut as the intersection computers watch them (:func:`minicity_learning.tracks.watched_tracks`:
per box, each stretch within its watch radius starts from a zero state), so the figures include the
cold starts a computer makes when a car enters its radius.

The curve: the alarm threshold swept (CUSUM threshold at the calibrated drift; the probability
threshold for windowed methods), each point giving false alarms per nominal car-hour and the median
and p90 delay from onset (:func:`minicity_learning.tracks.alarm_figures`). The headline is the
delay at the lowest threshold with at most ``fa_per_hour`` false alarms per nominal car-hour, and the
margin of the first method over the best windowed one there (the difference of median delays, with a
run-bootstrap 95 % interval).
Run-bootstrap 95 % intervals of the operating point's per-step accuracy; false-alarm counts carry a
Poisson (Garwood) 95 % interval.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from intersection_manager.streaming import CusumRule
from minicity_learning.benchmark import poisson_interval
from minicity_learning.dataset_format import load_manifest, load_tracks, track_segments
from minicity_learning.tracks import (TrackRows, alarm_figures, alarms, entries_flagged_ahead, handed_over_tracks,
                                     score_rows, track_rows, watched_tracks)


def windowed_scores(detector, tracks: dict, rows: TrackRows) -> np.ndarray:
    """The windowed detector's score at every row (a network's probability, a baseline's statistic;
    NaN before L samples in the segment)."""
    from intersection_manager.windows import sliding_windows

    L = int(detector.L)
    out = np.full(len(rows.t), np.nan)
    segs = [(a, b) for a, b in track_segments(tracks) if b - a >= 2]
    for (a, b), (ra, rb) in zip(segs, rows.bounds):
        if b - a < L:
            continue
        X = sliding_windows(tracks["poses"][a:b].astype(np.float64), L)      # windows ending at samples L-1..
        p = np.asarray(detector.score(X), float)          # compared with detector.threshold
        out[ra + L - 2:rb] = p                # row r is sample r+1 of its segment
    return out


def _threshold_alarms(scores, threshold: float) -> np.ndarray:
    return np.nan_to_num(scores, nan=-np.inf) >= threshold


def curve(alarm_of, thresholds, rows: TrackRows) -> list:
    out = []
    for h in thresholds:
        fig = alarm_figures(alarm_of(float(h)), rows)
        out.append({"threshold": float(h), "false_alarms": fig["false_alarms"],
                    "false_alarms_per_hour": fig["false_alarms_per_hour"], "median_delay_s": fig["median_delay_s"],
                    "p90_delay_s": fig["p90_delay_s"], "detected": fig["detected"], "missed": fig["missed"],
                    "delay_by_run": fig["delay_by_run"]})
    return out


def delay_margin(a: dict, b: dict, n_boot: int, seed: int) -> dict:
    """Median delay of B minus A over the failing runs both scored (``delay_by_run`` of each
    method's point at the headline rate), with a 95 % run-bootstrap interval; positive: A faster."""
    runs = sorted(set(a) & set(b))
    da, db = np.array([a[r] for r in runs], float), np.array([b[r] for r in runs], float)
    point = float(np.median(db) - np.median(da))
    if n_boot <= 0 or not runs:
        return {"runs": len(runs), "margin_s": point, "ci95": [math.nan, math.nan]}
    idx = np.random.default_rng(seed).integers(0, len(runs), size=(n_boot, len(runs)))
    with np.errstate(invalid="ignore"):
        diffs = np.median(db[idx], axis=1) - np.median(da[idx], axis=1)
    diffs = diffs[np.isfinite(diffs)]
    lo, hi = (np.percentile(diffs, [2.5, 97.5]) if len(diffs) else (math.nan, math.nan))
    return {"runs": len(runs), "margin_s": point, "ci95": [float(lo), float(hi)], "resamples": int(len(diffs))}


def at_rate(points: list, fa_per_hour: float) -> dict | None:
    """The point of lowest threshold with at most ``fa_per_hour`` false alarms per nominal hour."""
    ok = [p for p in points if p["false_alarms_per_hour"] <= fa_per_hour]
    return min(ok, key=lambda p: p["threshold"]) if ok else None


def bootstrap_accuracy(correct, run, n_boot: int, seed: int) -> tuple:
    """95 % run-bootstrap interval of the mean of ``correct`` (bool per row)."""
    if n_boot <= 0 or len(correct) == 0:
        return math.nan, math.nan
    runs, inv = np.unique(run, return_inverse=True)
    n_ok = np.bincount(inv, weights=correct.astype(float), minlength=len(runs))
    n = np.bincount(inv, minlength=len(runs)).astype(float)
    W = np.random.default_rng(seed).multinomial(len(runs), np.full(len(runs), 1.0 / len(runs)), size=n_boot)
    acc = (W @ n_ok) / np.maximum(W @ n, 1.0)
    return float(np.percentile(acc, 2.5)), float(np.percentile(acc, 97.5))


def evaluate_method(name: str, detector, tracks: dict, rows: TrackRows, fa_per_hour: float = 1.0,
                    n_boot: int = 1000, seed: int = 0, entry_runs=None) -> dict:
    """Operating point, curve and headline of one method (module doc)."""
    if getattr(detector, "streaming", False):
        logits = score_rows(detector.model, detector.features, rows).astype(float)
        rule = detector.alarm
        operating = alarms(rule, logits, rows)
        thresholds = np.geomspace(0.25, 400.0, 48)
        points = curve(lambda h: alarms(CusumRule(rule.drift, h, rule.cap), logits, rows), thresholds, rows)
        rule_text = f"CUSUM drift {rule.drift:g}, threshold {rule.threshold:.3g} (calibrated on val)"
    else:
        scores = windowed_scores(detector, tracks, rows)
        threshold = float(getattr(detector, "threshold", 0.5))
        operating = _threshold_alarms(scores, threshold)
        finite = scores[np.isfinite(scores)]
        grid = np.quantile(finite, np.linspace(0.5, 1.0, 51)) if len(finite) else np.array([threshold])
        if getattr(detector, "streaming", None) is None and threshold == 0.5:      # a probability
            grid = np.concatenate([grid, np.linspace(0.05, 0.95, 19), 1 - np.geomspace(1e-5, 0.05, 20)])
        grid = np.unique(np.append(grid, threshold))
        points = curve(lambda h: _threshold_alarms(scores, h), grid, rows)
        rule_text = f"score >= {threshold:g} (the detector's threshold)"
    fig = alarm_figures(operating, rows)
    lab = rows.labelled
    correct = operating[lab] == rows.unsafe[lab]
    lo, hi = bootstrap_accuracy(correct, rows.run[lab], n_boot, seed)
    h = fig["nominal_hours"]
    fa_ci = list(poisson_interval(fig["false_alarms"], h)) if h else [math.nan, math.nan]
    headline = at_rate(points, fa_per_hour)
    entries = entries_flagged_ahead(operating, rows, 1.0, entry_runs) if rows.in_box is not None else None
    return {"name": name, "rule": rule_text, "entries": entries, "operating_point": {
        **{k: v for k, v in fig.items() if k != "delays_s"},
        "false_alarms_per_hour_ci95": fa_ci,
        "accuracy_ci95": [lo, hi]}, "curve": points, "fa_per_hour": fa_per_hour, "at_rate": headline}


def severe_runs(manifest: dict, split: str, bags_dir, min_severity: float) -> set:
    """Run ids of the split whose car's drawn severity (the bags' generate manifest) is at least
    ``min_severity``."""
    from minicity_learning.benchmark import _generate_cars, split_runs_info

    cars = _generate_cars(bags_dir)
    if not cars:
        raise FileNotFoundError(f"{bags_dir}: no generate_manifest.json (the severities of the runs)")
    out = set()
    for r in split_runs_info(manifest, split):
        sev = (cars.get((Path(r["file"]).name, r["vehicle"])) or {}).get("parameters", {}).get("severity")
        if sev is not None and float(sev) >= min_severity:
            out.add(int(r["run"]))
    return out


def evaluate_streams(dataset_dir, specs, split: str = "test", fa_per_hour: float = 1.0, n_boot: int = 1000,
                     models_dir=None, seed: int = 0, watch_radius_m: float | None = None, bags_dir=None,
                     min_severity: float = 0.2, handover_max_age_s: float | None = None, echo=print) -> dict:
    """Every method of ``specs`` on the split's tracks as the intersection computers watch them
    (``watch_radius_m``: None = failure_detector.yaml's, 0 = whole tracks); the report dict. With
    ``bags_dir`` (the split's bags and their generate manifest), the entries figure counts only
    runs of severity >= ``min_severity``. With ``handover_max_age_s`` > 0 the tracks are those of a
    city whose computers hand a car's state over (:func:`handed_over_tracks`)."""
    from intersection_manager.streaming import StepFeatures
    from minicity_common.map import load_map
    from minicity_learning.stream_training import deployed_watch_radius

    manifest = load_manifest(dataset_dir)
    map_name = manifest.get("params", {}).get("map_name", "minicity")
    radius = deployed_watch_radius(watch_radius_m)
    from intersection_manager.checkpoint import load_detector

    detectors = [(spec, load_detector(spec, models_dir=models_dir, map_name=map_name))
                 for spec in specs]                                                   # all refused before work
    if handover_max_age_s:
        tracks = handed_over_tracks(load_tracks(dataset_dir, split), load_map(map_name), radius, handover_max_age_s)
    else:
        tracks = watched_tracks(load_tracks(dataset_dir, split), load_map(map_name), radius)
    rows = track_rows(tracks, StepFeatures(map_name, float(manifest["rate_hz"])))
    entry_runs = severe_runs(manifest, split, bags_dir, min_severity) if bags_dir is not None else None
    methods = []
    for spec, det in detectors:
        name = getattr(det, "name", str(spec))
        echo(f"[stream-eval] {name} on {split} ({len(rows.t)} samples)")
        methods.append(evaluate_method(name, det, tracks, rows, fa_per_hour, n_boot, seed, entry_runs))
    margin = None
    first = methods[0] if methods else None
    others = [m for m, (_, det) in zip(methods[1:], detectors[1:]) if not getattr(det, "streaming", False)
              and m["at_rate"] is not None]
    if first is not None and first["at_rate"] is not None and others:
        best = min(others, key=lambda m: (m["at_rate"]["missed"], m["at_rate"]["median_delay_s"]))
        margin = {"method": first["name"], "baseline": best["name"],
                  **delay_margin(first["at_rate"]["delay_by_run"], best["at_rate"]["delay_by_run"], n_boot, seed)}
    nominal_h = float((rows.mode == 0).sum()) / rows.rate_hz / 3600.0
    return {"split": split, "watch_radius_m": radius, "handover_max_age_s": handover_max_age_s or 0.0, "samples": int(len(rows.t)), "nominal_hours": nominal_h,
            "failing_runs": len(rows.onsets()), "fa_per_hour": fa_per_hour,
            "entries_min_severity": min_severity if bags_dir is not None else None, "methods": methods,
            "margin": margin}


def _f(v, digits=1):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"


def _entries(e) -> str:
    return "-" if not e or not e["entries"] else f"{e['flagged_ahead']}/{e['entries']} = {100 * e['share']:.0f} %"


def markdown(report: dict, title: str = "Delay against false alarms on the test split's tracks") -> str:
    rate = report["fa_per_hour"]
    sev = f" (severity >= {report['entries_min_severity']:g})" if report.get("entries_min_severity") is not None else ""
    lines = [f"## {title}", "",
             f"{report['samples']} samples at 2 Hz (within {report['watch_radius_m']:g} m of an intersection box, "
             + (f"each stretch continuing the car's state from its previous one up to {report['handover_max_age_s']:g} s "
                "before (the hand-over)" if report.get("handover_max_age_s") else
                "each computer's stretch from its own start; 0 m: whole tracks")
             + f"), {report['nominal_hours']:.2f} nominal car-hours, "
             f"{report['failing_runs']} failing runs. Delay from the failure's onset to the first alarm; a "
             f"missed run counts as never (infinite) in the median and p90.", "",
             "| method | operating point | accuracy [%] (95 % CI) | false alarms / nominal h (95 % CI) | median / p90 delay [s] | missed | "
             f"delay at <= {rate:g} false alarm / h: median / p90 [s] (missed) | failing entries flagged >= 1 s ahead{sev} |",
             "|---|---|---|---|---|---|---|---|"]
    for m in report["methods"]:
        o, a = m["operating_point"], m["at_rate"]
        lo, hi = o["accuracy_ci95"]
        flo, fhi = o["false_alarms_per_hour_ci95"]
        head = (f"{_f(a['median_delay_s'])} / {_f(a['p90_delay_s'])} ({a['missed']})" if a else "not reached")
        lines.append(f"| {m['name']} | {m['rule']} | {100 * o['accuracy']:.1f} ({_f(100 * lo)}-{_f(100 * hi)}) | "
                     f"{o['false_alarms']} = {_f(o['false_alarms_per_hour'], 2)} ({_f(flo, 2)}-{_f(fhi, 2)}) | "
                     f"{_f(o['median_delay_s'])} / {_f(o['p90_delay_s'])} | {o['missed']}/{o['failing_runs']} | {head} | "
                     f"{_entries(m.get('entries'))} |")
    mg = report.get("margin")
    if mg:
        lo, hi = mg["ci95"]
        lines += ["", f"Margin at <= {rate:g} false alarm / h: the median delay of {mg['baseline']} (the best windowed "
                  f"method or baseline there) minus that of {mg['method']}, over {mg['runs']} failing runs: "
                  f"{_f(mg['margin_s'])} s (run-bootstrap 95 % CI {_f(lo)} to {_f(hi)} s)."]
    ho = report.get("handover")
    if ho:
        lines += ["", f"Hand-over between intersection computers ({ho['model']}; {ho['sessions']} batch-city sessions of "
                  f"{ho['cars']} cars, half failing from the start, {ho['minutes']:g} min each): failing cars' box "
                  "entries after their first flag that the entered intersection's computer had flagged >= 1 s "
                  "before the entry, and the nominal cars' false flags:", "",
                  "| | entries flagged ahead | nominal false flags (car-hours) |", "|---|---|---|"]
        for label in ("with hand-over", "without"):
            r = ho[label]
            share = f"{100 * r['share']:.1f} %" if r["share"] is not None else "-"
            lines.append(f"| {label} (max age {r['max_age_s']:g} s) | {r['flagged_ahead']}/{r['entries']} = {share} | "
                         f"{r['nominal_false_flags']} ({r['nominal_car_hours']:.2f}) |")
    loops = [(m["name"], m["closed_loop"]) for m in report["methods"] if m.get("closed_loop")]
    if loops:
        lines += ["", "Closed loop: nominal cars on missions in the batch city, warnings on, the model at every "
                  "intersection computer (flag episodes per car-hour, exact Poisson 95 % interval):", "",
                  "| method | car-hours | sessions (cars x minutes) | false alarms | per car-hour (95 % CI) | wall [s] |",
                  "|---|---|---|---|---|---|"]
        for name, c in loops:
            lo, hi = c["per_car_hour_95ci"]
            lines.append(f"| {name} | {c['car_hours']:g} | {c['sessions']} ({c['cars']} x {c['minutes']:g}) | "
                         f"{c['episodes']} | {c['per_car_hour']:.2f} ({lo:.2f}-{hi:.2f}) | {c['wall_s']:.0f} |")
    return "\n".join(lines) + "\n"


def plot_curves(report: dict, path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for m in report["methods"]:
        pts = sorted((p["false_alarms_per_hour"], p["median_delay_s"]) for p in m["curve"]
                     if p["median_delay_s"] is not None and math.isfinite(p["median_delay_s"]) and p["median_delay_s"] > 0)
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=".", label=m["name"])
    ax.axvline(report["fa_per_hour"], color="grey", ls=":", lw=1)
    ax.set_xscale("symlog", linthresh=0.1)
    ax.set_xlim(left=0.0)
    ax.set_yscale("log")
    ax.set_xlabel("false alarms per nominal car-hour")
    ax.set_ylabel("median delay from onset [s]")
    ax.set_title(f"Delay against false alarms ({report['split']} split)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _json_safe(v):
    """Strict json: a never-flagged run's infinite delay (and any NaN) becomes null."""
    if isinstance(v, dict):
        return {str(k): _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def write_report(report: dict, out_dir, stem: str = "stream_eval") -> list:
    """``<stem>.json`` (the curves without their per-run delays; the headline point keeps them),
    ``<stem>.md`` and the curve plot."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{stem}.json", out_dir / f"{stem}.md"]
    slim = {**report, "methods": [{**m, "curve": [{k: v for k, v in p.items() if k != "delay_by_run"}
                                                  for p in m["curve"]]} for m in report["methods"]]}
    paths[0].write_text(json.dumps(_json_safe(slim), indent=1) + "\n")
    paths[1].write_text(markdown(report))
    paths.append(plot_curves(report, out_dir / f"{stem}_delay_vs_false_alarms.png"))
    return paths

