"""``minicity reindex``: recover ``.bag.active`` files left by a crashed ``rosbag record``.

Runs ROS's own ``rosbag reindex`` on a copy of each file and renames the result to ``.bag``
(the original stays beside it as ``.bag.active.orig``), so no recording is silently dropped.
"""
import shutil
import subprocess
from pathlib import Path


def add_arguments(parser):
    parser.add_argument("paths", nargs="+", help=".bag.active files or directories containing them")


def recover(active: Path) -> Path:
    """Reindex one ``X.bag.active`` into ``X.bag``; returns the new path."""
    import tempfile

    target = active.with_name(active.name[: -len(".active")])
    if target.exists():
        raise FileExistsError(f"{target} exists already; not overwriting it with the recovery of {active}")
    with tempfile.TemporaryDirectory(dir=active.parent, prefix=".reindex-") as tmp:
        work = Path(tmp) / target.name
        shutil.copyfile(active, work)
        (Path(tmp) / "out").mkdir()
        out = subprocess.run(["rosbag", "reindex", "--output-dir", str(Path(tmp) / "out"), str(work)],
                             capture_output=True, text=True)
        result = Path(tmp) / "out" / target.name
        if out.returncode != 0 or not result.is_file():
            raise RuntimeError(f"rosbag reindex failed on {active}: {(out.stderr or out.stdout).strip()}")
        shutil.move(str(result), target)
    active.rename(active.with_name(active.name + ".orig"))
    return target


def run(args) -> int:
    files = []
    for p in map(Path, args.paths):
        files += sorted(p.glob("*.bag.active")) if p.is_dir() else [p]
    if not files:
        print("minicity reindex: no .bag.active files found")
        return 0
    failed = 0
    for f in files:
        try:
            print(f"recovered {f} -> {recover(f)}")
        except (OSError, RuntimeError) as exc:
            failed += 1
            print(f"minicity reindex: {exc}")
    return 1 if failed else 0
