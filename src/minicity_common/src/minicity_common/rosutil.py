"""The ROS adapter shared by every node of the stack: message conversions and parameter loading.

The only module of the libraries that imports rospy; nodes use it so the libraries stay ROS-free.
"""
import math

import rospy
from ackermann_msgs.msg import AckermannDriveStamped
from geometry_msgs.msg import PoseStamped, Quaternion

from minicity_common import geometry


def yaw_from_quaternion(q) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion (rotation about z, REP-103)."""
    return float(geometry.yaw_from_quaternion(q.x, q.y, q.z, q.w))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_stamped(stamp, x, y, yaw, frame_id="world") -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation = quaternion_from_yaw(float(yaw))
    return msg


def pose_xyyaw(msg: PoseStamped):
    """(t s, x m, y m, yaw rad) of a PoseStamped."""
    p = msg.pose.position
    return msg.header.stamp.to_sec(), p.x, p.y, yaw_from_quaternion(msg.pose.orientation)


def ackermann(stamp, steering_angle, speed, frame_id="base_link") -> AckermannDriveStamped:
    msg = AckermannDriveStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.drive.steering_angle = float(steering_angle)
    msg.drive.speed = float(speed)
    return msg


def private_params(required=()) -> dict:
    """All private (~) parameters of this node as a dict; missing required ones stop the node."""
    params = rospy.get_param("~", {})
    missing = [k for k in required if k not in params]
    if missing:
        raise rospy.ROSInitException(
            f"{rospy.get_name()}: missing parameter(s) {', '.join('~' + k for k in missing)}; "
            "load the node's yaml from its package's config/ in the launch file")
    return params


def fail_fast(exc: Exception) -> None:
    """Log a startup error (bad map, profile, calibration, ...) clearly and exit non-zero."""
    rospy.logfatal(f"{rospy.get_name()}: {exc}")
    raise SystemExit(2)
