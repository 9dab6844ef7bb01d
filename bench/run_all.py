"""Run every ``bench/bench_*.py`` and write one markdown table (``make bench``)."""
import argparse
import importlib.util
import json
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent


def load(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(HERE / "RESULTS.md"))
    parser.add_argument("only", nargs="*", help="benchmark file stems to run (default: all)")
    parser.add_argument("--one", help=argparse.SUPPRESS)   # internal: run one file, print its rows as json
    args = parser.parse_args(argv)
    if args.one:
        try:
            rows = load(Path(args.one)).bench()
        except Exception:
            traceback.print_exc()
            return 1
        sys.stdout.flush()
        print(json.dumps(rows))
        return 0
    rows, failures = [], []
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and path.stem not in args.only:
            continue
        print(f"[bench] {path.name} ...", flush=True)
        t0 = time.time()
        # each benchmark in a process of its own: ROS benchmarks each init a rospy node, and none
        # inherits another's threads, caches or torch settings
        proc = subprocess.run([sys.executable, str(HERE / "run_all.py"), "--one", str(path)],
                              stdout=subprocess.PIPE, text=True)
        if proc.returncode == 0:
            rows += json.loads(proc.stdout.strip().splitlines()[-1])
        else:
            failures.append((path.name, f"exit code {proc.returncode}"))
        print(f"[bench] {path.name} done in {time.time() - t0:.1f} s", flush=True)
    lines = [
        "# Benchmark results",
        "",
        f"Written by `make bench` on {time.strftime('%Y-%m-%d %H:%M')} ({platform.machine()}, "
        f"{platform.python_implementation()} {platform.python_version()}).",
        "",
        "| benchmark | metric | value | unit | target |",
        "|---|---|---:|---|---|",
    ]
    for r in rows:
        v = r["value"]
        lines.append(f"| {r['benchmark']} | {r['metric']} | {v:.4g} | {r['unit']} | {r.get('target', '')} |")
    for name, _ in failures:
        lines.append(f"| {name} | FAILED (see stderr) | | | |")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
