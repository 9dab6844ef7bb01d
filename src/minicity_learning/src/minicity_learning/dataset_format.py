"""The on-disk FailureNet dataset format, defined here once: its writer and its readers.

A dataset is a directory with ``manifest.json`` and one ``<split>.npz`` per split (train, val,
test), each holding::

    X      float32 [N, L, 3]  x m, y m, theta rad (world frame, oldest pose first)
    y      uint8   [N]        1 = unsafe (exactly the non-nominal modes)
    mode   uint8   [N]        index into failure_injection.modes.MODES
    run    int32   [N]        run id (one bag x one vehicle); runs never cross splits
    t_end  float64 [N]        s, time of the newest pose

Beside each split, ``<split>.tracks.npz`` holds the same runs as continuous resampled tracks (every
sample of every segment, near intersections too: the streaming detectors' input)::

    poses    float32 [M, 3]  x m, y m, theta rad (world frame), at rate_hz on the absolute grid
    t        float64 [M]     s, grid time of each sample
    mode     int8    [M]     index into MODES at that time, -1 before the run's first label
    run      int32   [M]     run id (as in the windows)
    segment  int32   [M]     segment id: a new one after every gap longer than bridge_gap_s

``manifest.json`` has at least ``version`` (1), ``L``, ``rate_hz``, ``modes`` (== MODES) and
``sha256`` (:func:`arrays_sha256` of the arrays, independent of zip metadata), plus whatever the
producer records (``minicity dataset``: inputs, params, counts, runs, skipped, cache key;
:mod:`minicity_learning.synthetic`: its generator settings). Every reader checks what it reads
and names the file and the problem.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from failure_injection.modes import MODES

VERSION = 1
SPLITS = ("train", "val", "test")
ARRAYS = {"X": np.float32, "y": np.uint8, "mode": np.uint8, "run": np.int32, "t_end": np.float64}
TRACK_ARRAYS = {"poses": np.float32, "t": np.float64, "mode": np.int8, "run": np.int32, "segment": np.int32}
MANIFEST = "manifest.json"


def sha256_file(path, block: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def arrays_sha256(splits: dict, keys=ARRAYS) -> str:
    """Hash of the dataset arrays (split, key, dtype, shape, bytes), independent of zip metadata;
    ``keys``: the window arrays, or :data:`TRACK_ARRAYS` for the tracks."""
    h = hashlib.sha256()
    for split in SPLITS:
        for key in keys:
            a = np.ascontiguousarray(splits[split][key])
            h.update(f"{split}/{key}/{a.dtype.str}/{a.shape}".encode())
            h.update(a.tobytes())
    return h.hexdigest()


def empty_split(L: int) -> dict:
    """The arrays of a split without windows."""
    return {k: np.empty((0, int(L), 3) if k == "X" else 0, dtype) for k, dtype in ARRAYS.items()}


def empty_tracks() -> dict:
    """The track arrays of a split without samples."""
    return {k: np.empty((0, 3) if k == "poses" else 0, dtype) for k, dtype in TRACK_ARRAYS.items()}



def write_dataset(out_dir, splits: dict, L: int, rate_hz: float, extra: dict | None = None,
                  tracks: dict | None = None) -> dict:
    """Write ``splits`` ({split: {array: ndarray}}), the ``tracks`` ({split: {track array:
    ndarray}}) when given, and the manifest; returns the manifest.

    ``extra``: producer-specific manifest entries (they cannot replace the format's own keys)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    arrays = {s: {k: np.asarray(splits[s][k], dtype) for k, dtype in ARRAYS.items()} for s in SPLITS}
    for s in SPLITS:
        np.savez(out_dir / f"{s}.npz", **arrays[s])
    manifest = {"version": VERSION, "L": int(L), "rate_hz": float(rate_hz), "modes": list(MODES),
                "sha256": arrays_sha256(arrays)}
    if tracks is not None:
        tracks = {s: {k: np.asarray(tracks[s][k], dtype) for k, dtype in TRACK_ARRAYS.items()} for s in SPLITS}
        for s in SPLITS:
            np.savez(out_dir / f"{s}.tracks.npz", **tracks[s])
        manifest["tracks_sha256"] = arrays_sha256(tracks, TRACK_ARRAYS)
    clash = sorted(set(extra or {}) & set(manifest))
    if clash:
        raise ValueError(f"write_dataset: extra manifest keys {clash} are the format's own")
    manifest.update(extra or {})
    (out_dir / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def load_manifest(dataset_dir) -> dict:
    """The dataset's ``manifest.json`` (checked: version, L, rate_hz, modes, sha256)."""
    path = Path(dataset_dir) / MANIFEST
    if not Path(dataset_dir).is_dir():
        raise FileNotFoundError(f"dataset directory not found: {dataset_dir}")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (is {dataset_dir} a dataset made by `minicity dataset`?)")
    try:
        manifest = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid json ({exc})") from None
    if not isinstance(manifest, dict):
        raise ValueError(f"{path}: expected a json object")
    missing = [k for k in ("version", "L", "rate_hz", "modes", "sha256") if k not in manifest]
    if missing:
        raise ValueError(f"{path}: missing keys {missing}")
    if manifest["version"] != VERSION:
        raise ValueError(f"{path}: dataset format version {manifest['version']!r} not supported (expected {VERSION})")
    if list(manifest["modes"]) != list(MODES):
        raise ValueError(f"{path}: modes {manifest['modes']} differ from failure_injection.modes.MODES {list(MODES)}")
    if int(manifest["L"]) != manifest["L"] or manifest["L"] < 2 or not float(manifest["rate_hz"]) > 0:
        raise ValueError(f"{path}: invalid L={manifest['L']!r} or rate_hz={manifest['rate_hz']!r}")
    return manifest


def _read_npz(path: Path, keys) -> dict:
    """The named arrays of an npz file (never unpickled); errors name the file."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [k for k in keys if k not in npz.files]
            if missing:
                raise ValueError(f"{path}: missing arrays {missing} (has {npz.files})")
            return {k: npz[k] for k in keys}
    except ValueError:
        raise
    except Exception as exc:  # zipfile / npy header errors on truncated files
        raise ValueError(f"{path}: unreadable npz ({type(exc).__name__}: {exc})") from None


def load_split(dataset_dir, split: str, with_arrays: bool = False):
    """(X float32 [N, L, 3], y uint8 [N], mode uint8 [N]) of one split; all five arrays as a dict
    instead if ``with_arrays``. Errors name the file and the problem."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    manifest = load_manifest(dataset_dir)
    path = Path(dataset_dir) / f"{split}.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing split file")
    arrays = _read_npz(path, ARRAYS)
    X, n, L = arrays["X"], len(arrays["X"]), int(manifest["L"])
    if X.ndim != 3 or X.shape[1:] != (L, 3):
        raise ValueError(f"{path}: X has shape {X.shape}, expected [N, {L}, 3] (manifest L={L})")
    for k, dtype in ARRAYS.items():
        if arrays[k].dtype != dtype:
            raise ValueError(f"{path}: {k} has dtype {arrays[k].dtype}, expected {np.dtype(dtype)}")
        if k != "X" and arrays[k].shape != (n,):
            raise ValueError(f"{path}: {k} has shape {arrays[k].shape}, expected ({n},)")
    if not np.isfinite(X).all():
        raise ValueError(f"{path}: X contains NaN or inf")
    if n and (arrays["mode"].max() >= len(MODES) or arrays["y"].max() > 1):
        raise ValueError(f"{path}: mode must index MODES (< {len(MODES)}) and y must be 0/1")
    expected_y = (arrays["mode"] != MODES.index("nominal")).astype(np.uint8)
    if not np.array_equal(arrays["y"], expected_y):
        raise ValueError(f"{path}: labels y disagree with modes (y must be 1 exactly for non-nominal modes)")
    if with_arrays:
        return arrays
    return X, arrays["y"], arrays["mode"]


def load_tracks(dataset_dir, split: str) -> dict:
    """The continuous tracks of one split (the five arrays of the module doc), checked; errors
    name the file and the problem."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    manifest = load_manifest(dataset_dir)
    path = Path(dataset_dir) / f"{split}.tracks.npz"
    if "tracks_sha256" not in manifest or not path.is_file():
        raise FileNotFoundError(f"{path}: missing (a dataset without continuous tracks; rebuild it with "
                                f"`minicity dataset ... --force`)")
    arrays = _read_npz(path, TRACK_ARRAYS)
    n = len(arrays["t"])
    for k, dtype in TRACK_ARRAYS.items():
        if arrays[k].dtype != dtype:
            raise ValueError(f"{path}: {k} has dtype {arrays[k].dtype}, expected {np.dtype(dtype)}")
        shape = (n, 3) if k == "poses" else (n,)
        if arrays[k].shape != shape:
            raise ValueError(f"{path}: {k} has shape {arrays[k].shape}, expected {shape}")
    if not (np.isfinite(arrays["poses"]).all() and np.isfinite(arrays["t"]).all()):
        raise ValueError(f"{path}: poses or t contain NaN or inf")
    if n and (arrays["mode"].min() < -1 or arrays["mode"].max() >= len(MODES)):
        raise ValueError(f"{path}: mode must be -1 (unlabelled) or index MODES (< {len(MODES)})")
    seg = arrays["segment"]
    if n > 1 and (np.any(np.diff(seg) < 0) or np.any(np.diff(arrays["t"])[np.diff(seg) == 0] <= 0)):
        raise ValueError(f"{path}: samples must be grouped by segment in increasing time")
    return arrays


def track_segments(tracks: dict) -> list:
    """[(start, stop)] index ranges of the segments of a split's tracks, in order."""
    seg = tracks["segment"]
    if len(seg) == 0:
        return []
    cuts = np.flatnonzero(np.diff(seg) != 0) + 1
    bounds = [0, *cuts.tolist(), len(seg)]
    return list(zip(bounds[:-1], bounds[1:]))


def load_dataset_arrays(dataset_dir) -> dict:
    """{split: all five arrays} of a dataset, each split checked by :func:`load_split`."""
    return {s: load_split(dataset_dir, s, with_arrays=True) for s in SPLITS}


def verified_manifest(dataset_dir):
    """The manifest if every split reads and hashes to the manifest's ``sha256``, else None."""
    try:
        manifest = load_manifest(dataset_dir)
        if arrays_sha256(load_dataset_arrays(dataset_dir)) != manifest["sha256"]:
            return None
        if "tracks_sha256" in manifest and arrays_sha256(
                {s: load_tracks(dataset_dir, s) for s in SPLITS}, TRACK_ARRAYS) != manifest["tracks_sha256"]:
            return None
        return manifest
    except (OSError, ValueError):
        return None
