"""``minicity detect-lanes IMAGE_OR_VIDEO... --profile NAME [--json OUT] [--overlay DIR]``."""
from __future__ import annotations

import json
import struct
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


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, progressive, lossless, ...); C4/C8/CC are not frames
JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def image_size_from_header(path: Path):
    """(width, height) read from a PNG, JPEG or BMP file's header without decoding pixels; None for
    other formats (OpenCV decodes those; its own pixel limit applies). Raises OSError on a header
    that is cut short."""
    with open(path, "rb") as f:
        head = f.read(26)
        if head.startswith(PNG_SIGNATURE):
            if len(head) < 24 or head[12:16] != b"IHDR":
                raise OSError("PNG without an IHDR header")
            return struct.unpack(">II", head[16:24])
        if head.startswith(b"BM") and len(head) >= 26:
            w, h = struct.unpack("<ii", head[18:26])
            return abs(w), abs(h)
        if not head.startswith(b"\xff\xd8"):
            return None
        f.seek(2)
        while True:
            byte = f.read(1)
            if not byte:
                raise OSError("JPEG without a frame header")
            if byte != b"\xff":
                continue
            marker = f.read(1)
            while marker == b"\xff":   # fill bytes
                marker = f.read(1)
            if not marker:
                raise OSError("JPEG without a frame header")
            code = marker[0]
            if code == 0x01 or 0xD0 <= code <= 0xD9:   # markers without a length
                continue
            raw = f.read(2)
            if len(raw) < 2:
                raise OSError("JPEG header cut short")
            length = struct.unpack(">H", raw)[0]
            if length < 2:   # a segment length counts its own two bytes
                raise OSError(f"JPEG segment 0x{code:02X} with invalid length {length}")
            if code in JPEG_SOF:
                sof = f.read(5)
                if len(sof) < 5:
                    raise OSError("JPEG frame header cut short")
                h, w = struct.unpack(">HH", sof[1:5])
                return w, h
            f.seek(length - 2, 1)


def _check_image_header(path: Path, max_size) -> None:
    """Refuse an image larger than the profile's ``max_size`` from its header, before decoding it
    (a 10000x10000 PNG is 300 MB once decoded)."""
    size = image_size_from_header(path)
    if size is not None and (size[0] > max_size[0] or size[1] > max_size[1]):
        raise OSError(f"image size {size[0]}x{size[1]} (from the file header) exceeds the profile's "
                      f"max_size {max_size[0]}x{max_size[1]}; not decoded")


def _frames(path: Path, max_size=None):
    """(source, bgr frame) pairs of an image or a video; raises OSError if unreadable or too large."""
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
    if path.is_file() and max_size is not None:
        _check_image_header(path, max_size)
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
            for source, frame in _frames(path, detector.profile["max_size"]):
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
