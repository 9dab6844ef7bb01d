"""``minicity calibrate``: a car's drive train from mocap recordings, and its camera from camera_calibration.

    minicity calibrate steering-offset --car car1 --bag straight.bag            # commanded straight ahead
    minicity calibrate speed-gain      --car car1 --bag speed.bag --speed 0.5   # commanded 0.5 m/s
    minicity calibrate steering-gain   --car car1 --bag circle.bag --steering-angle 0.3
    minicity calibrate camera          --car car1 --calibration /tmp/calibrationdata.tar.gz

Each drive is a constant command recorded with ``rosbag record /vrpn_client_node/<car>/pose`` (README
"On the real MiniCity", calibration); the value is computed by minicity_hardware.calibration and written
into the car's ``config/cars/<car>/vesc.yaml`` (``--dry-run`` only prints it). ``camera`` copies the
``ost.yaml`` of ``cameracalibrator.py``'s archive (or a yaml given directly) to ``camera_intrinsics.yaml``
after checking it loads with the car's mount file.
"""
import shutil
import sys
import tarfile
import tempfile
from pathlib import Path

from minicity_common.camera_model import CameraModel
from minicity_common.params import ParameterError, load_params_yaml
from minicity_hardware import calibration
from minicity_hardware.cars import CARS_DIR, car_dir
from minicity_hardware.vesc import VescParams
from minicity_learning.bagio import BagReadError, read_pose_streams

WHAT = ("steering-offset", "speed-gain", "steering-gain", "camera")


def add_arguments(parser):
    parser.add_argument("what", choices=WHAT, help="which value to calibrate")
    parser.add_argument("--car", required=True, help="car name (namespace and mocap rigid body)")
    parser.add_argument("--bag", help="recording of the drive (drive-train values)")
    parser.add_argument("--topic", help="pose topic in the bag (default /vrpn_client_node/<car>/pose)")
    parser.add_argument("--speed", type=float, help="m/s, the constant speed commanded (speed-gain)")
    parser.add_argument("--steering-angle", type=float, help="rad, the constant angle commanded (steering-gain)")
    parser.add_argument("--calibration", help="camera: cameracalibrator.py's calibrationdata.tar.gz or an ost.yaml")
    parser.add_argument("--cars-dir", default=str(CARS_DIR), help="folder of the per-car calibration folders")
    parser.add_argument("--dry-run", action="store_true", help="print the value, do not write the car's file")


def _fail(message: str) -> int:
    print(f"minicity calibrate: {message}", file=sys.stderr)
    return 2


def _camera(args, folder: Path) -> int:
    if not args.calibration:
        return _fail("camera needs --calibration (calibrationdata.tar.gz or ost.yaml)")
    source = Path(args.calibration)
    if not source.is_file():
        return _fail(f"{source}: no such file")
    with tempfile.TemporaryDirectory() as tmp:
        if tarfile.is_tarfile(source):
            with tarfile.open(source) as archive:
                names = [m for m in archive.getmembers() if m.isfile() and Path(m.name).name == "ost.yaml"]
                if not names:
                    return _fail(f"{source}: no ost.yaml in the archive")
                intrinsics = Path(tmp) / "ost.yaml"
                intrinsics.write_bytes(archive.extractfile(names[0]).read())
        else:
            intrinsics = source
        try:
            model = CameraModel.from_yaml(intrinsics, folder / "camera_mount.yaml")
        except (ValueError, OSError) as exc:
            return _fail(f"{source}: {exc}")
        print(f"{args.car}: camera {model}")
        if not args.dry_run:
            shutil.copyfile(intrinsics, folder / "camera_intrinsics.yaml")
            print(f"wrote {folder / 'camera_intrinsics.yaml'}; set the camera driver's width/height to "
                  f"{model.width}x{model.height}")
    return 0


def run(args) -> int:
    try:
        folder = car_dir(args.car, args.cars_dir)
        params = load_params_yaml(VescParams, folder / "vesc.yaml", what="vesc calibration")
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    if args.what == "camera":
        return _camera(args, folder)
    if not args.bag:
        return _fail(f"{args.what} needs --bag (the recorded drive)")
    if args.what == "speed-gain" and args.speed is None:
        return _fail("speed-gain needs --speed (the commanded m/s)")
    if args.what == "steering-gain" and args.steering_angle is None:
        return _fail("steering-gain needs --steering-angle (the commanded rad)")
    topic = args.topic or f"/vrpn_client_node/{args.car}/pose"
    try:
        streams = read_pose_streams(args.bag, topics=[topic])
    except (BagReadError, OSError) as exc:
        return _fail(str(exc))
    if topic not in streams or len(streams[topic]) == 0:
        return _fail(f"{args.bag}: no poses on {topic} (topics: {sorted(streams)}; notes: {streams.notes})")
    s = streams[topic]
    try:
        track = calibration.steady_track(s.t, s.poses[:, 0], s.poses[:, 1], s.poses[:, 2])
        print(f"{args.car}: steady part {track.length:.2f} m in {track.duration:.1f} s, {track.speed:.3f} m/s, "
              f"circle diameter {calibration.circle_diameter(track):.2f} m")
        if args.what == "steering-offset":
            key = "steering_angle_to_servo_offset"
            value = calibration.steering_offset(track, params.steering_angle_to_servo_gain,
                                                params.steering_angle_to_servo_offset, params.wheelbase)
        elif args.what == "speed-gain":
            key, value = "speed_to_erpm_gain", calibration.speed_gain(track, args.speed, params.speed_to_erpm_gain)
        else:
            key = "steering_angle_to_servo_gain"
            value = calibration.steering_gain(track, args.steering_angle, params.steering_angle_to_servo_gain,
                                              params.wheelbase)
        updated = load_params_yaml(VescParams, folder / "vesc.yaml", what="vesc calibration", overrides={key: value})
    except (calibration.CalibrationError, ParameterError) as exc:
        return _fail(f"{args.bag}: {exc}")
    print(f"{key}: {getattr(params, key):.6g} -> {getattr(updated, key):.6g}")
    if not args.dry_run:
        calibration.update_yaml_values(folder / "vesc.yaml", {key: value})
        print(f"wrote {folder / 'vesc.yaml'}")
    return 0
