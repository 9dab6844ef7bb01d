"""Lane detection fps (rendered and real 640x480 frames) and camera renderer fps, one thread."""
import time
from pathlib import Path

import cv2
import numpy as np

from minicity_autonomy.lane_detection import LaneDetector
from minicity_common.map import load_map
from minicity_sim.camera import CameraModel, CameraRenderer, load_render_params

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "external" / "lane_images"   # the shared data beside the checkout
REAL_SETS = {"udacity": "udacity*/test_images/*.jpg", "duckietown": "duckietown/*/*.*g",
             "deeppicar": "deeppicar/frames_every10th/*.png"}


def _fps(fn, frames, seconds=1.5):
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn(frames[n % len(frames)])
        n += 1
    return n / (time.perf_counter() - t0)


def bench():
    cv2.setNumThreads(1)
    cam = CameraModel.default()
    city = load_map()
    renderer = CameraRenderer(cam, city.markings, load_render_params())
    rng = np.random.default_rng(0)
    poses = []
    for lane_id in city.road_lane_ids():
        lane_len = float(city.lanes[lane_id].length)
        for s in rng.uniform(0.0, lane_len, 8):
            poses.append(city.pose_at(lane_id, float(s))[:3])
    rows = [{"benchmark": "lanes", "metric": "renderer fps 640x480 (lighting+blur+noise)",
             "value": round(_fps(lambda p: renderer.render(*p), poses), 1), "unit": "frames/s", "target": ">= 100"}]
    rendered = [renderer.render(*p) for p in poses]
    det = LaneDetector("minicity", cam)
    rows.append({"benchmark": "lanes", "metric": "detection fps, rendered 640x480 (minicity, with homography)",
                 "value": round(_fps(det.detect, rendered), 1), "unit": "frames/s", "target": ">= 300"})
    if not REAL.is_dir():
        raise FileNotFoundError(f"{REAL} is missing: the real-image rows read the shared lane images "
                                "in ../shared/external/lane_images")
    for name, pattern in REAL_SETS.items():
        files = sorted(REAL.glob(pattern))
        if not files:
            raise FileNotFoundError(f"no {name} images matching {REAL / pattern}")
        frames = [cv2.resize(cv2.imread(str(f)), (640, 480), interpolation=cv2.INTER_AREA) for f in files]
        det = LaneDetector(name)
        rows.append({"benchmark": "lanes", "metric": f"detection fps, real {name} resized to 640x480",
                     "value": round(_fps(det.detect, frames), 1), "unit": "frames/s", "target": ">= 300"})
    return rows


if __name__ == "__main__":
    for row in bench():
        print(f"{row['metric']:<62} {row['value']:>8} {row['unit']}  (target {row['target']})")
