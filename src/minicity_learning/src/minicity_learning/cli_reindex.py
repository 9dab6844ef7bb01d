"""``minicity reindex``: recover ``.bag.active`` files left by a crashed ``rosbag record``.

Runs ROS's own ``rosbag reindex`` on a copy of each file. ``X.bag.active`` becomes ``X.bag`` (the
original stays beside it as ``X.bag.active.orig``), so no recording is silently dropped. Any other
file given explicitly (e.g. a closed ``X.bag`` whose index is damaged) is never renamed: the result
is written beside it as ``X.reindexed.bag``. A recovery that holds no message is a failure, not a
success (a truncated file with nothing readable left), and nothing is renamed or kept for it.
"""
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from rosbags.rosbag1 import Reader, ReaderError

ACTIVE_SUFFIX = ".bag.active"


def add_arguments(parser):
    parser.add_argument("paths", nargs="+", help=".bag.active files (or other bags: written as "
                        "<name>.reindexed.bag) or directories containing .bag.active files")


def recovery_target(path: Path) -> Path:
    """Where the recovery of ``path`` goes: ``X.bag`` for ``X.bag.active``, else ``X.reindexed.bag``."""
    if path.name.endswith(ACTIVE_SUFFIX) and len(path.name) > len(ACTIVE_SUFFIX):
        return path.with_name(path.name[: -len(".active")])
    stem = path.name[: -len(".bag")] if path.name.endswith(".bag") else path.name
    return path.with_name(stem + ".reindexed.bag")


def message_count(bag: Path) -> int:
    try:
        with Reader(bag) as reader:
            return int(reader.message_count)
    except (ReaderError, OSError) as exc:
        raise RuntimeError(f"the reindexed bag {bag.name} is unreadable: {exc}") from None


def recover(source: Path) -> tuple[Path, int]:
    """Reindex one bag (see the module docstring); returns (new path, number of messages)."""
    if not source.is_file():
        raise FileNotFoundError(f"{source}: no such file")
    target = recovery_target(source)
    if target.exists():
        raise FileExistsError(f"{target} exists already; not overwriting it with the recovery of {source}")
    with tempfile.TemporaryDirectory(dir=source.parent, prefix=".reindex-") as tmp:
        work = Path(tmp) / target.name
        shutil.copyfile(source, work)
        (Path(tmp) / "out").mkdir()
        out = subprocess.run(["rosbag", "reindex", "--output-dir", str(Path(tmp) / "out"), str(work)],
                             capture_output=True, text=True)
        result = Path(tmp) / "out" / target.name
        if out.returncode != 0 or not result.is_file():
            raise RuntimeError(f"rosbag reindex failed on {source}: {(out.stderr or out.stdout).strip()}")
        n = message_count(result)
        if n == 0:
            raise RuntimeError(f"{source}: nothing recovered (0 messages after reindexing; truncated before "
                               f"the first message, or not a recording); {source.name} left as it is")
        shutil.move(str(result), target)
    if source.name.endswith(ACTIVE_SUFFIX):
        source.rename(source.with_name(source.name + ".orig"))
    return target, n


def run(args) -> int:
    files = []
    for p in map(Path, args.paths):
        files += sorted(p.glob("*" + ACTIVE_SUFFIX)) if p.is_dir() else [p]
    if not files:   # nothing crashed there: nothing to recover, and nothing claimed
        print(f"minicity reindex: no {ACTIVE_SUFFIX} files found in {' '.join(args.paths)}; nothing recovered")
        return 0
    failed = 0
    for f in files:
        try:
            target, n = recover(f)
        except (OSError, RuntimeError) as exc:
            failed += 1
            print(f"minicity reindex: {exc}", file=sys.stderr)
            continue
        note = ("" if f.name.endswith(ACTIVE_SUFFIX)
                else f" (not a {ACTIVE_SUFFIX} file: original left untouched, result written beside it)")
        print(f"recovered {f} -> {target}: {n} messages{note}")
    return 1 if failed else 0
