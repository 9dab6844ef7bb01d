"""Issue 14 hole 8: the offline `minicity` commands check their inputs and never report a false
success. Each test runs the real `minicity` command (subprocess) and checks exit code and message."""
import json
import os
import shutil
import struct
import subprocess
import time
import zlib

import cv2
import numpy as np
import pytest
from hang_guard import hang_guard
from rosbags.rosbag1 import Reader

from minicity_learning.bagio import BagWriter


def minicity(*argv, cwd=None, timeout=300):
    return subprocess.run(["minicity", *map(str, argv)], capture_output=True, text=True, cwd=cwd,
                          timeout=hang_guard(timeout))


@pytest.fixture
def real_bag(shared_dir, tmp_path):
    """A real third-party ROS 1 bag (evo's PoseStamped example, 3.7 MB), writable copy."""
    src = shared_dir / "external" / "bags" / "ros1_bags_evo_posestamped" / "ROS_example.bag"
    dst = tmp_path / "good.bag"
    shutil.copyfile(src, dst)
    os.chmod(dst, 0o644)
    return dst


def message_count(path):
    with Reader(path) as r:
        return r.message_count


# ------------------------------------------------------------------ reindex

def test_reindex_of_a_closed_bag_never_renames_it(real_bag):
    """`reindex good.bag` used to rename the original and write a file called `g`."""
    before = real_bag.read_bytes()
    out = minicity("reindex", real_bag)
    assert out.returncode == 0, out.stderr
    assert real_bag.read_bytes() == before
    result = real_bag.with_name("good.reindexed.bag")
    assert result.is_file() and "not a .bag.active file" in out.stdout
    assert message_count(result) == message_count(real_bag) > 0
    assert sorted(p.name for p in real_bag.parent.iterdir()) == ["good.bag", "good.reindexed.bag"]


def test_reindex_of_a_truncated_recording_recovers_what_is_there(real_bag):
    active = real_bag.with_name("crash.bag.active")
    active.write_bytes(real_bag.read_bytes()[:2_000_000])
    out = minicity("reindex", active)
    assert out.returncode == 0, out.stderr
    recovered = real_bag.with_name("crash.bag")
    n = message_count(recovered)
    assert 0 < n < message_count(real_bag) and f"{n} messages" in out.stdout
    assert real_bag.with_name("crash.bag.active.orig").is_file()


def test_reindex_with_zero_messages_is_a_failure(real_bag):
    """A bag cut before its first message used to "recover" with 0 messages and rc 0."""
    active = real_bag.with_name("cut.bag.active")
    active.write_bytes(real_bag.read_bytes()[:5000])
    out = minicity("reindex", active)
    assert out.returncode == 1
    assert "cut.bag.active" in out.stderr and "0 messages" in out.stderr
    assert active.is_file() and not real_bag.with_name("cut.bag").exists()
    assert not real_bag.with_name("cut.bag.active.orig").exists()


def test_reindex_of_a_directory_touches_only_bag_active_files(real_bag):
    before = real_bag.read_bytes()
    out = minicity("reindex", real_bag.parent)
    assert out.returncode == 0 and "no .bag.active files" in out.stdout and "nothing recovered" in out.stdout
    assert sorted(p.name for p in real_bag.parent.iterdir()) == ["good.bag"] and real_bag.read_bytes() == before


# ------------------------------------------------------------------ dataset

def _labelled_bag(path, seconds=30.0):
    """A small bag of one car: 100 Hz poses along a straight line and its failure_status label."""
    with BagWriter(path) as bag:
        bag.write_failure_status("/car1/failure_status", 1000.0, "car1", "nominal", False)
        t = 1000.0 + np.arange(int(seconds * 100)) / 100.0
        bag.write_poses("/vrpn_client_node/car1/pose", t, np.column_stack([0.2 * (t - t[0]), 0 * t, 0 * t]))
    return path


@pytest.fixture
def good_and_bad(tmp_path):
    good = _labelled_bag(tmp_path / "good.bag")
    bad = tmp_path / "bad.bag"
    bad.write_bytes(good.read_bytes()[:3000])
    return good, bad


def test_dataset_with_a_bad_bag_exits_nonzero(good_and_bad, tmp_path):
    good, bad = good_and_bad
    out = minicity("dataset", good, bad, "--out", tmp_path / "ds", "--no-intersection-filter")
    assert out.returncode == 1, out.stdout + out.stderr
    assert "skipped" in out.stderr and "bad.bag" in out.stderr and "--skip-bad" in out.stderr
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert [s["file"] for s in manifest["skipped"]] == [str(bad)]


def test_dataset_skip_bad_accepts_the_skip_and_still_reports_it(good_and_bad, tmp_path):
    good, bad = good_and_bad
    out = minicity("dataset", good, bad, "--out", tmp_path / "ds", "--no-intersection-filter", "--skip-bad")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "skipped" in out.stderr and "bad.bag" in out.stderr


def test_dataset_with_a_missing_file_builds_nothing(good_and_bad, tmp_path):
    good, _ = good_and_bad
    out = minicity("dataset", good, tmp_path / "nope.bag", "--out", tmp_path / "ds", "--no-intersection-filter")
    assert out.returncode == 2 and "nope.bag: no such file" in out.stderr
    assert not (tmp_path / "ds").exists()


# ------------------------------------------------------------------ generate

def _generate(tmp_path, *extra):
    return minicity("generate", "--hours", "0.01", "--run-minutes", "0.2", "--modes", "nominal",
                    "--no-progress", *extra)


@pytest.mark.parametrize("argv, message", [
    (("--workers", "0"), "--workers must be an integer >= 1, got 0"),
    (("--workers", "-2"), "--workers must be an integer >= 1, got -2"),
    (("--seed", "-1"), "--seed must be an integer >= 0, got -1"),
    (("--severity", "0.8", "0.2"), "severity must be [] (each profile's own range) or [low, high]"),
    (("--scenario", "city_traffic", "--map", "atlantis"), "atlantis"),
    (("--modes", "nominal,wobbly"), "unknown mode 'wobbly'"),
])
def test_generate_refuses_bad_workers_and_seed_before_simulating(tmp_path, argv, message):
    out = _generate(tmp_path, "--out", tmp_path / "bags", *argv)
    assert out.returncode == 2 and message in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and not (tmp_path / "bags").exists()


def test_generate_refuses_an_out_that_is_a_file(tmp_path):
    target = tmp_path / "taken"
    target.write_text("not a directory")
    out = _generate(tmp_path, "--out", target)
    assert out.returncode == 2 and "exists and is not a directory" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and target.read_text() == "not a directory"


def test_generate_refuses_an_unwritable_out_before_simulating(tmp_path):
    # /sys refuses new entries even to root (the tests may run as root, where chmod does not bite)
    start = time.monotonic()
    out = _generate(tmp_path, "--out", "/sys/kernel/minicity-bags")
    assert out.returncode == 2 and "not a writable directory" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        out = _generate(tmp_path, "--out", ro)
        assert out.returncode == 2 and "not a writable directory" in out.stderr
    assert time.monotonic() - start < hang_guard(60)      # refused, not simulated first


# ------------------------------------------------------------------ detect-lanes

def _png_header_only(path, width, height):
    """A PNG whose IHDR declares width x height, with a tiny (invalid) image stream."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = lambda kind, data: (struct.pack(">I", len(data)) + kind + data  # noqa: E731
                                + struct.pack(">I", zlib.crc32(kind + data)))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16))
                     + chunk(b"IEND", b""))
    return path


def _real_png(path, width, height):
    """A real, fully decodable black PNG of width x height (written row by row, little memory)."""
    comp, raw_row = zlib.compressobj(9), b"\0" + b"\0" * (3 * width)
    data = b"".join(comp.compress(raw_row) for _ in range(height)) + comp.flush()
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = lambda kind, d: struct.pack(">I", len(d)) + kind + d + struct.pack(">I", zlib.crc32(kind + d))  # noqa: E731
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", data) + chunk(b"IEND", b""))
    return path


def _jpeg_declaring(path, width, height):
    """A real JPEG whose frame header is patched to declare width x height."""
    ok, buf = cv2.imencode(".jpg", np.zeros((48, 64, 3), np.uint8))
    raw = bytearray(buf.tobytes())
    sof = raw.index(b"\xff\xc0")
    raw[sof + 5: sof + 9] = struct.pack(">HH", height, width)
    path.write_bytes(bytes(raw))
    return path


def test_image_size_is_read_from_the_header():
    from minicity_autonomy.cli_detect_lanes import image_size_from_header
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for ext in (".png", ".jpg", ".bmp"):
            cv2.imwrite(str(d / f"a{ext}"), np.zeros((37, 53, 3), np.uint8))
            assert image_size_from_header(d / f"a{ext}") == (53, 37), ext
        assert image_size_from_header(_jpeg_declaring(d / "big.jpg", 10000, 9000)) == (10000, 9000)
        (d / "loop.jpg").write_bytes(b"\xff\xd8\xff\xe0\x00\x00" + b"\0" * 64)   # zero-length segment
        with pytest.raises(OSError, match="invalid length 0"):
            image_size_from_header(d / "loop.jpg")
        (d / "cut.png").write_bytes(b"\x89PNG\r\n\x1a\n\0\0")
        with pytest.raises(OSError, match="IHDR"):
            image_size_from_header(d / "cut.png")


def test_detect_lanes_refuses_a_huge_image_from_its_header(tmp_path):
    """A real 10000x10000 PNG (300 MB decoded) is refused without decoding it."""
    huge = _real_png(tmp_path / "huge.png", 10000, 10000)
    assert cv2.imread(str(_real_png(tmp_path / "small.png", 320, 240))).shape == (240, 320, 3)
    fake = _png_header_only(tmp_path / "fake.png", 10000, 10000)
    jpg = _jpeg_declaring(tmp_path / "huge.jpg", 10000, 10000)
    for image in (huge, fake, jpg):
        out = minicity("detect-lanes", image, "--profile", "minicity")
        assert out.returncode == 1
        assert f"{image.name}: skipped (image size 10000x10000 (from the file header) exceeds" in out.stderr
        assert "not decoded" in out.stderr
