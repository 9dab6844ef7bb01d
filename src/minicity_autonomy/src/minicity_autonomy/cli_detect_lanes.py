"""``minicity detect-lanes IMAGE_OR_VIDEO... --profile NAME [--json OUT] [--overlay DIR]``."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2

from minicity_autonomy.lane_detection import LaneDetector, load_profile

VIDEO_SUFFIXES = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".mpg", ".mpeg"}


def add_arguments(parser):
    parser.add_argument("inputs", nargs="+", metavar="IMAGE_OR_VIDEO", help="image or video files")
    parser.add_argument("--profile", default="minicity",
                        help="colour profile name (minicity, udacity, duckietown, deeppicar) or yaml path")
    parser.add_argument("--json", dest="json_out", metavar="OUT", help="write the detections as JSON here ('-' = stdout)")
    parser.add_argument("--overlay", metavar="DIR", help="write an overlay PNG per frame into DIR")


def _frames(path: Path):
    """(source, bgr frame) pairs of an image or a video; raises OSError if unreadable."""
    if path.suffix.lower() in VIDEO_SUFFIXES:
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise OSError("cannot open video")
        index, any_frame = 0, False
        try:
            while True:
                ok, frame = cap.read()
                if not ok:
                    break
                any_frame = True
                yield f"{path}#{index}", frame
                index += 1
        finally:
            cap.release()
        if not any_frame:
            raise OSError("no decodable frames")
        return
    frame = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
    if frame is None:
        raise OSError("not a readable image" if path.exists() else "no such file")
    yield str(path), frame


def run(args) -> int:
    try:
        profile = load_profile(args.profile)
    except ValueError as exc:
        print(f"minicity detect-lanes: {exc}", file=sys.stderr)
        return 2
    detector = LaneDetector(profile)
    overlay_dir = Path(args.overlay) if args.overlay else None
    if overlay_dir:
        overlay_dir.mkdir(parents=True, exist_ok=True)
    frames_out, skipped = [], 0
    for name in args.inputs:
        path = Path(name)
        detector.reset()   # smoothing only within one video
        try:
            for source, frame in _frames(path):
                try:
                    det = detector.detect(frame, want_debug=overlay_dir is not None)
                except ValueError as exc:
                    print(f"minicity detect-lanes: {source}: skipped ({exc})", file=sys.stderr)
                    skipped += 1
                    continue
                frames_out.append({"source": source, "lines": [ln.as_dict() for ln in det.lines]})
                if overlay_dir is not None:
                    stem = path.stem + (f"_{int(source.rsplit('#', 1)[1]):05d}" if "#" in source else "")
                    cv2.imwrite(str(overlay_dir / f"{stem}_lanes.png"), det.debug_image)
        except OSError as exc:
            print(f"minicity detect-lanes: {name}: skipped ({exc})", file=sys.stderr)
            skipped += 1
            continue
    result = {"frames": frames_out}
    if args.json_out == "-":
        json.dump(result, sys.stdout, indent=1)
        print()
    elif args.json_out:
        Path(args.json_out).write_text(json.dumps(result, indent=1) + "\n")
    else:
        for f in frames_out:
            roles = ", ".join(f"{ln['role']} ({ln['confidence']:.2f})" for ln in f["lines"]) or "no lines"
            print(f"{f['source']}: {roles}")
    return 1 if skipped else 0
