"""Run every ``bench/bench_*.py`` and write one markdown table (``make bench``)."""
import argparse
import importlib.util
import platform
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
    args = parser.parse_args(argv)
    rows, failures = [], []
    for path in sorted(HERE.glob("bench_*.py")):
        if args.only and path.stem not in args.only:
            continue
        print(f"[bench] {path.name} ...", flush=True)
        t0 = time.time()
        try:
            rows += load(path).bench()
        except Exception:
            failures.append((path.name, traceback.format_exc()))
            print(failures[-1][1], file=sys.stderr)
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
