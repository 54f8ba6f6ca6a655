"""ROS 2 message types declared for pycdr2, an independent CDR implementation the bus tests decode with.

pycdr2 (CycloneDDS's IDL/CDR layer) is written by nobody here; these declarations mirror the ROS 2
definitions field for field. Shared by tests/test_bus.py and tests/test_recorder.py (a typename may be
declared once per process).
"""

# No "from __future__ import annotations": pycdr2 reads the IdlStruct annotations as live types.
from dataclasses import dataclass

from pycdr2 import IdlStruct
from pycdr2.types import array, float64, int32, sequence, uint32


@dataclass
class PTime(IdlStruct, typename="builtin_interfaces::msg::Time"):
    sec: int32
    nanosec: uint32


@dataclass
class PHeader(IdlStruct, typename="std_msgs::msg::Header"):
    stamp: PTime
    frame_id: str


@dataclass
class PJointState(IdlStruct, typename="sensor_msgs::msg::JointState"):
    header: PHeader
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class PVector3(IdlStruct, typename="geometry_msgs::msg::Vector3"):
    x: float64
    y: float64
    z: float64


@dataclass
class PWrench(IdlStruct, typename="geometry_msgs::msg::Wrench"):
    force: PVector3
    torque: PVector3


@dataclass
class PWrenchStamped(IdlStruct, typename="geometry_msgs::msg::WrenchStamped"):
    header: PHeader
    wrench: PWrench


@dataclass
class PQuaternion(IdlStruct, typename="geometry_msgs::msg::Quaternion"):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class PPose(IdlStruct, typename="geometry_msgs::msg::Pose"):
    position: PVector3  # geometry_msgs/Point has the same layout
    orientation: PQuaternion


@dataclass
class PPoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::PoseWithCovariance"):
    pose: PPose
    covariance: array[float64, 36]


@dataclass
class PTwist(IdlStruct, typename="geometry_msgs::msg::Twist"):
    linear: PVector3
    angular: PVector3


@dataclass
class PTwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::TwistWithCovariance"):
    twist: PTwist
    covariance: array[float64, 36]


@dataclass
class POdometry(IdlStruct, typename="nav_msgs::msg::Odometry"):
    header: PHeader
    child_frame_id: str
    pose: PPoseWithCovariance
    twist: PTwistWithCovariance
