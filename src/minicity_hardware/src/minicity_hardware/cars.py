"""Where each car's calibration lives: one folder per car, ``config/cars/<car>/``.

    vesc.yaml               drive train: ERPM and servo gains/offsets, limits (minicity_hardware.vesc.VescParams)
    camera_intrinsics.yaml  camera_calibration / camera_info yaml of the forward camera
    camera_mount.yaml       camera pose in base_link (x y z m, roll pitch yaw rad), read by the lane detector
"""
import re
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
CARS_DIR = CONFIG_DIR / "cars"
FILES = ("vesc.yaml", "camera_intrinsics.yaml", "camera_mount.yaml")


def car_dir(car: str, root=CARS_DIR, must_exist: bool = True) -> Path:
    """The calibration folder of ``car`` (a ROS namespace name); an error lists the cars that have one."""
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", str(car)):
        raise ValueError(f"car name {car!r} is not a valid ROS namespace name")
    path = Path(root) / car
    if must_exist and not path.is_dir():
        known = sorted(p.name for p in Path(root).iterdir() if p.is_dir()) if Path(root).is_dir() else []
        raise FileNotFoundError(f"no calibration folder {path}; cars with one: {known}")
    return path
