"""ROS 2 CDR messages of the bus: encode, decode and check them, and convert them to and from the project's dataclasses.

Standard types come from rosbags' ROS 2 Humble type store (the types used here, JointState, WrenchStamped,
Odometry, Clock, Header, Time, have the same definition and the same CDR bytes in Jazzy). The project's
own types (``tapearm_msgs/msg/*``) are registered from the ``.msg`` files shipped inside the package
(``aerial_tapearm/bus/ros2/tapearm_msgs/msg``, a ROS 2 package a ROS 2 user can build), found through
``importlib.resources`` so an installed wheel has them too.

Every payload that cannot be decoded as what its key carries raises :class:`~aerial_tapearm.bus.BusMessageError`
naming the key and the reason: truncated, trailing bytes, a bad encapsulation or enumeration
(``malformed``), another type (``wrong_type``: an encoding schema that names another type, or joint
names and frames that are not this key's) or a NaN or infinity anywhere (``non_finite``). Encoding
refuses non-finite values the same way, so nothing non-finite is ever published.

Frames and units: simulation time as ``builtin_interfaces/Time``; world ENU-like (z up, frame
``world``); vehicle body FLU (frame ``base_link``); the mount wrench in body axes at the arm's mount
point (frame ``arm_mount``); arm quantities in the arm plane (frame ``arm_plane``, see ``frames.py``).
ROS quaternions are (x, y, z, w); the project's are (w, x, y, z): the reorder happens only here, at the
bus boundary.

Layering: this module imports the arm's and the flight controller's dataclasses (numpy only), never
MuJoCo or Zenoh.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from aerial_tapearm import timebase
from aerial_tapearm.arm.backend import ActuatorCommand, ArmMeasurement
from aerial_tapearm.arm.commander import COMMAND_MODES, DriverCommand
from aerial_tapearm.arm.driver import ArmState, Gripper, Mode
from aerial_tapearm.bus import BusMessageError, keys
from aerial_tapearm.bus.seam import TickInfo
from aerial_tapearm.control.flight import MountWrench, Setpoint, VehicleState
from aerial_tapearm.control.vehicle_control import VehicleSample
from aerial_tapearm.frames import quat_normalize, quat_to_matrix, quat_wxyz_to_xyzw, quat_xyzw_to_wxyz
from aerial_tapearm.truth import GroundTruth

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore


STORE = Stores.ROS2_HUMBLE
PROJECT_PACKAGE = "tapearm_msgs"

JOINT_NAMES = ("l1", "l2", "theta", "gripper")  # m, m, rad, closure (0 open, 1 closed)
JOINT_STATES_FRAME = "arm_plane"
WORLD_FRAME = "world"
BODY_FRAME = "base_link"
MOUNT_FRAME = "arm_mount"
ARM_PLANE_FRAME = "arm_plane"

_MODES = {m: i for i, m in enumerate((Mode.IDLE, Mode.HOLD, Mode.MOVE, Mode.RATE))}
_GRIPPERS = {g: i for i, g in enumerate((Gripper.OPEN, Gripper.CLOSED, Gripper.HOLDING))}


# ----------------------------------------------------------------------------- the type store
def project_msg_files() -> dict[str, str]:
    """The project's message definitions, ``{"tapearm_msgs/msg/ArmCommand": text, ...}``, from the package data."""
    folder = resources.files("aerial_tapearm.bus").joinpath("ros2", PROJECT_PACKAGE, "msg")
    out: dict[str, str] = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".msg"):
            out[f"{PROJECT_PACKAGE}/msg/{entry.name[:-4]}"] = entry.read_text(encoding="utf-8")
    return out


@functools.cache
def typestore() -> Typestore:
    """The rosbags type store: ROS 2 Humble's standard types plus the project's (built once)."""
    store = get_typestore(STORE)
    types: dict[str, Any] = {}
    for name, text in project_msg_files().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


def msg_class(msgtype: str) -> Any:
    """The message class of a type, e.g. ``msg_class("sensor_msgs/msg/JointState")``."""
    try:
        return typestore().types[msgtype]
    except KeyError:
        raise BusMessageError(msgtype, "unknown message type", "wrong_type") from None


def msgtype_of(key_or_type: str) -> str:
    """The message type a key, a topic name (``arm/wrench``) or a type name stands for."""
    if "/msg/" in key_or_type:
        return key_or_type
    if key_or_type.startswith(keys.PREFIX + "/"):
        return keys.parse(key_or_type).topic.msgtype
    if key_or_type in keys.TOPICS:
        return keys.TOPICS[key_or_type].msgtype
    raise BusMessageError(key_or_type, "neither a key, a topic nor a message type", "wrong_type")


def encoding_schema(msgtype: str) -> str:
    """The Zenoh encoding publishers set: ``application/cdr`` with the ROS 2 type as its schema."""
    return f"application/cdr;{msgtype}"


# ----------------------------------------------------------------------------- encode / decode
def _non_finite_path(value: Any, path: str) -> str | None:
    """The dotted path of the first non-finite float in a message, or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else path
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            return f"{path}[{int(np.flatnonzero(~np.isfinite(value))[0])}]"
        return None
    if isinstance(value, list):
        for i, item in enumerate(value):
            found = _non_finite_path(item, f"{path}[{i}]")
            if found:
                return found
        return None
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            if f.name.startswith("__"):
                continue
            found = _non_finite_path(getattr(value, f.name), f"{path}.{f.name}" if path else f.name)
            if found:
                return found
    return None


def encode(key_or_type: str, msg: Any) -> bytes:
    """Serialize a message as ROS 2 CDR (little endian, with its 4-byte encapsulation header).

    Args:
        key_or_type: The key it is published on, its topic name, or its message type.
        msg: A message object of that type (from :func:`msg_class` or a ``*_to_msg`` helper).

    Raises:
        BusMessageError: The message is not of the key's type, holds a non-finite float, or does not serialize.
    """
    msgtype = msgtype_of(key_or_type)
    got = getattr(msg, "__msgtype__", type(msg).__name__)
    if got != msgtype:
        raise BusMessageError(key_or_type, f"message is {got}, the key carries {msgtype}", "wrong_type")
    bad = _non_finite_path(msg, "")
    if bad:
        raise BusMessageError(key_or_type, f"{bad} is not finite", "non_finite")
    try:
        return bytes(typestore().serialize_cdr(msg, msgtype))
    except Exception as exc:
        raise BusMessageError(key_or_type, f"cannot serialize {msgtype}: {exc}") from None


def decode(key_or_type: str, payload: bytes | bytearray | memoryview, schema: str | None = None) -> Any:
    """Deserialize and check a CDR payload.

    Args:
        key_or_type: The key it arrived on (or its topic name, or a message type).
        payload: The bytes.
        schema: The sample's encoding schema when it has one (a ROS 2 type name); another type than the
            key's is refused. Samples without one (e.g. from zenoh-bridge-ros2dds) are checked by content.

    Returns:
        The message object (attributes as in the ROS 2 definition).

    Raises:
        BusMessageError: Malformed, of the wrong type, or holding a non-finite float; the message names
            the key and the reason.
    """
    msgtype = msgtype_of(key_or_type)
    if schema and schema != msgtype:
        raise BusMessageError(key_or_type, f"payload is {schema}, the key carries {msgtype}", "wrong_type")
    try:
        msg = typestore().deserialize_cdr(bytes(payload), msgtype)
    except Exception as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BusMessageError(key_or_type, f"cannot decode {len(payload)} bytes as {msgtype}: {reason}") from None
    bad = _non_finite_path(msg, "")
    if bad:
        raise BusMessageError(key_or_type, f"{bad} is not finite", "non_finite")
    check = _CHECKS.get(msgtype)
    if check is not None:
        problem = check(msg)
        if problem:
            kind, reason = problem
            raise BusMessageError(key_or_type, reason, kind)
    return msg


def _check_joint_states(m: Any) -> tuple[str, str] | None:
    if tuple(m.name) != JOINT_NAMES:
        return "wrong_type", f"joint names {list(m.name)}, expected {list(JOINT_NAMES)}"
    n = len(JOINT_NAMES)
    if len(m.position) != n or len(m.velocity) not in (0, n) or len(m.effort) not in (0, n):
        return "malformed", f"{len(m.position)} positions, {len(m.velocity)} velocities, {len(m.effort)} efforts for {n} joints"
    return None


def _frame_check(expected: str) -> Callable[[Any], tuple[str, str] | None]:
    def check(m: Any) -> tuple[str, str] | None:
        if m.header.frame_id != expected:
            return "wrong_type", f"frame_id {m.header.frame_id!r}, expected {expected!r}"
        return None

    return check


def _check_odometry(m: Any) -> tuple[str, str] | None:
    if m.header.frame_id != WORLD_FRAME or m.child_frame_id != BODY_FRAME:
        return "wrong_type", f"frames {m.header.frame_id!r} -> {m.child_frame_id!r}, expected {WORLD_FRAME!r} -> {BODY_FRAME!r}"
    q = m.pose.pose.orientation
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > 1e-3:
        return "malformed", f"orientation quaternion has norm {norm:.6g}, expected 1"
    return None


def _enum_check(field_name: str, count: int, then: Callable[[Any], tuple[str, str] | None] | None = None) -> Callable[[Any], tuple[str, str] | None]:
    def check(m: Any) -> tuple[str, str] | None:
        value = getattr(m, field_name)
        if not 0 <= value < count:
            return "malformed", f"{field_name} = {value} is not one of 0..{count - 1}"
        return then(m) if then else None

    return check


def _check_node_status(m: Any) -> tuple[str, str] | None:
    n = len(m.keys)
    lens = [len(getattr(m, f)) for f in ("received", "accepted", "malformed", "wrong_type", "non_finite", "callback_errors")]
    if any(k != n for k in lens):
        return "malformed", f"{n} keys but counter arrays of lengths {lens}"
    return None


def _check_arm_status(m: Any) -> tuple[str, str] | None:
    if not 0 <= m.gripper < len(_GRIPPERS):
        return "malformed", f"gripper = {m.gripper} is not one of 0..{len(_GRIPPERS) - 1}"
    return None


_CHECKS: dict[str, Callable[[Any], tuple[str, str] | None]] = {
    "sensor_msgs/msg/JointState": _check_joint_states,
    "geometry_msgs/msg/WrenchStamped": _frame_check(MOUNT_FRAME),
    "nav_msgs/msg/Odometry": _check_odometry,
    "tapearm_msgs/msg/ArmCommand": _enum_check("mode", len(COMMAND_MODES)),
    "tapearm_msgs/msg/ArmStatus": _enum_check("mode", len(_MODES), _check_arm_status),
    "tapearm_msgs/msg/SimTick": _enum_check("mode", 2),
    "tapearm_msgs/msg/SimGroundTruth": _frame_check(WORLD_FRAME),
    "tapearm_msgs/msg/VehicleSetpoint": _frame_check(WORLD_FRAME),
    "tapearm_msgs/msg/NodeStatus": _check_node_status,
}


# ----------------------------------------------------------------------------- time and headers
def to_time(t_s: float) -> Any:
    """Seconds to ``builtin_interfaces/Time`` (sec, nanosec), rounded to the nanosecond."""
    if not math.isfinite(t_s):
        raise BusMessageError("builtin_interfaces/msg/Time", f"time {t_s} is not finite", "non_finite")
    sec, nanosec = timebase.split_ns(timebase.to_ns(t_s))
    return msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def from_time(stamp: Any) -> float:
    """``builtin_interfaces/Time`` to seconds (:func:`aerial_tapearm.timebase.from_sec_nanosec`)."""
    return timebase.from_sec_nanosec(stamp.sec, stamp.nanosec)


def header(t_s: float, frame_id: str = "") -> Any:
    """A ``std_msgs/Header`` at time ``t_s`` in frame ``frame_id``."""
    return msg_class("std_msgs/msg/Header")(stamp=to_time(t_s), frame_id=frame_id)


def _vec3(cls: str, v: ArrayLike) -> Any:
    x, y, z = (float(c) for c in np.asarray(v, dtype=float).reshape(3))
    return msg_class(cls)(x=x, y=y, z=z)


def _arr(v: Any) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


# ----------------------------------------------------------------------------- arm
def joint_states_msg(t_s: float, l1_m: float, l2_m: float, theta_rad: float, gripper_closure: float,
                     l1_rate_m_s: float = 0.0, l2_rate_m_s: float = 0.0, theta_rate_rad_s: float = 0.0) -> Any:
    """``sensor_msgs/JointState`` of the arm: joints l1, l2 (m), theta (rad) and the gripper.

    Args:
        t_s: Measurement time, s.
        l1_m, l2_m, theta_rad: The configuration.
        gripper_closure: 0 open ... 1 closed (no unit).
        l1_rate_m_s, l2_rate_m_s, theta_rate_rad_s: Rates (the gripper's is 0).
    """
    return msg_class("sensor_msgs/msg/JointState")(
        header=header(t_s, JOINT_STATES_FRAME),
        name=list(JOINT_NAMES),
        position=np.array([l1_m, l2_m, theta_rad, gripper_closure], dtype=float),
        velocity=np.array([l1_rate_m_s, l2_rate_m_s, theta_rate_rad_s, 0.0], dtype=float),
        effort=np.zeros(0, dtype=float),
    )


def encode_joint_states(t_s: float, l1_m: float, l2_m: float, theta_rad: float, gripper_closure: float,
                        l1_rate_m_s: float = 0.0, l2_rate_m_s: float = 0.0, theta_rate_rad_s: float = 0.0) -> bytes:
    """CDR bytes of :func:`joint_states_msg` (the payload of ``arm/joint_states``)."""
    return encode(keys.ARM_JOINT_STATES, joint_states_msg(t_s, l1_m, l2_m, theta_rad, gripper_closure, l1_rate_m_s, l2_rate_m_s, theta_rate_rad_s))


def arm_state_to_msgs(state: ArmState, tick: int = 0, commands_received: int = 0, commands_refused: int = 0,
                      updates: int = 0) -> tuple[Any, Any]:
    """An :class:`ArmState` as its two messages, ``(JointState, ArmStatus)``.

    Args:
        state: The driver's state.
        tick: The lockstep tick of its measurement (0 outside lockstep).
        commands_received, commands_refused, updates: The arm node's counters.
    """
    closure = 0.0 if state.gripper is Gripper.OPEN else 1.0
    js = joint_states_msg(state.t_s, state.l1_m, state.l2_m, state.theta_rad, closure,
                          state.l1_rate_m_s, state.l2_rate_m_s, state.theta_rate_rad_s)
    status = msg_class("tapearm_msgs/msg/ArmStatus")(
        header=header(state.t_s, ARM_PLANE_FRAME), tick=int(tick), mode=_MODES[state.mode], arrived=bool(state.arrived),
        reference_l1_m=float(state.reference_l1_m), reference_l2_m=float(state.reference_l2_m),
        reference_theta_rad=float(state.reference_theta_rad), tip_x_m=float(state.tip_x_m), tip_y_m=float(state.tip_y_m),
        cable_left_m=float(state.cable_left_m), cable_right_m=float(state.cable_right_m),
        cable_left_tension_n=float(state.cable_left_tension_n), cable_right_tension_n=float(state.cable_right_tension_n),
        gripper=_GRIPPERS[state.gripper], faults=sorted(state.faults),
        commands_received=int(commands_received), commands_refused=int(commands_refused), updates=int(updates),
        l1_m=float(state.l1_m), l2_m=float(state.l2_m), theta_rad=float(state.theta_rad), l1_rate_m_s=float(state.l1_rate_m_s),
        l2_rate_m_s=float(state.l2_rate_m_s), theta_rate_rad_s=float(state.theta_rate_rad_s),
        last_refusal_code=str(state.last_refusal_code), last_refusal=str(state.last_refusal),
    )
    return js, status


def arm_state_from_msgs(joint_states: Any, status: Any) -> ArmState:
    """The :class:`ArmState` that :func:`arm_state_to_msgs` encoded (time from the joint states)."""
    p, v = joint_states.position, joint_states.velocity
    if len(v) == 0:
        v = np.zeros(len(JOINT_NAMES))
    modes = {i: m for m, i in _MODES.items()}
    grippers = {i: g for g, i in _GRIPPERS.items()}
    return ArmState(
        t_s=from_time(joint_states.header.stamp), mode=modes[status.mode],
        l1_m=float(p[0]), l2_m=float(p[1]), theta_rad=float(p[2]),
        l1_rate_m_s=float(v[0]), l2_rate_m_s=float(v[1]), theta_rate_rad_s=float(v[2]),
        tip_x_m=status.tip_x_m, tip_y_m=status.tip_y_m,
        reference_l1_m=status.reference_l1_m, reference_l2_m=status.reference_l2_m, reference_theta_rad=status.reference_theta_rad,
        cable_left_m=status.cable_left_m, cable_right_m=status.cable_right_m,
        cable_left_tension_n=status.cable_left_tension_n, cable_right_tension_n=status.cable_right_tension_n,
        gripper=grippers[status.gripper], faults=frozenset(status.faults), arrived=bool(status.arrived),
        last_refusal_code=str(status.last_refusal_code), last_refusal=str(status.last_refusal),
    )


def actuator_command_to_msg(command: ActuatorCommand, t_s: float, tick: int = 0) -> Any:
    """``tapearm_msgs/ActuatorCommand`` of an :class:`ActuatorCommand` answering the measurement at ``t_s`` (tick ``tick``)."""
    fields = {f.name: getattr(command, f.name) for f in dataclasses.fields(command)}
    fields = {k: (bool(v) if k == "gripper_closed" else float(v)) for k, v in fields.items()}
    return msg_class("tapearm_msgs/msg/ActuatorCommand")(header=header(t_s), tick=int(tick), **fields)


def actuator_command_from_msg(msg: Any) -> tuple[int, ActuatorCommand]:
    """``(tick, ActuatorCommand)`` from a ``tapearm_msgs/ActuatorCommand``."""
    names = [f.name for f in dataclasses.fields(ActuatorCommand)]
    return int(msg.tick), ActuatorCommand(**{n: getattr(msg, n) for n in names})


def arm_measurement_to_msg(meas: ArmMeasurement, tick: int = 0) -> Any:
    """``tapearm_msgs/ArmMeasurement`` of an :class:`ArmMeasurement` (stamp ``meas.t_s``)."""
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(meas):
        value = getattr(meas, f.name)
        if f.name == "t_s":
            continue
        if f.name == "faults":
            fields[f.name] = sorted(value)
        elif f.name.startswith("gripper_"):
            fields[f.name] = bool(value)
        else:
            fields[f.name] = float(value)
    return msg_class("tapearm_msgs/msg/ArmMeasurement")(header=header(meas.t_s), tick=int(tick), **fields)


def arm_measurement_from_msg(msg: Any) -> tuple[int, ArmMeasurement]:
    """``(tick, ArmMeasurement)`` from a ``tapearm_msgs/ArmMeasurement``."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(ArmMeasurement):
        if f.name == "t_s":
            values[f.name] = from_time(msg.header.stamp)
        elif f.name == "faults":
            values[f.name] = frozenset(msg.faults)
        else:
            values[f.name] = getattr(msg, f.name)
    return int(msg.tick), ArmMeasurement(**values)


def arm_command_to_msg(command: DriverCommand, t_s: float, tick: int = 0, tick_index: int = 0, tick_count: int = 1) -> Any:
    """``tapearm_msgs/ArmCommand`` of a :class:`DriverCommand`: command ``tick_index`` of the ``tick_count`` tagged ``tick``."""
    return msg_class("tapearm_msgs/msg/ArmCommand")(
        header=header(t_s, ARM_PLANE_FRAME), tick=int(tick), tick_index=int(tick_index), tick_count=int(tick_count),
        mode=COMMAND_MODES.index(command.mode),
        l1_m=float(command.l1_m or 0.0), l2_m=float(command.l2_m or 0.0), theta_rad=float(command.theta_rad or 0.0),
        duration_s=float(command.duration_s or 0.0), x_m=float(command.x_m), y_m=float(command.y_m),
        use_l1=command.mode == "task" and command.l1_m is not None,
        use_theta=command.mode == "task" and command.theta_rad is not None,
        l1_rate_m_s=float(command.l1_rate_m_s), l2_rate_m_s=float(command.l2_rate_m_s),
        theta_rate_rad_s=float(command.theta_rate_rad_s),
    )


def arm_command_from_msg(msg: Any) -> tuple[int, DriverCommand]:
    """``(tick, DriverCommand)`` from a ``tapearm_msgs/ArmCommand``."""
    mode = COMMAND_MODES[msg.mode]
    if mode == "joint":
        cmd = DriverCommand.joint(msg.l1_m, msg.l2_m, msg.theta_rad, msg.duration_s if msg.duration_s > 0 else None)
    elif mode == "task":
        cmd = DriverCommand.task(msg.x_m, msg.y_m, msg.l1_m if msg.use_l1 else None, msg.theta_rad if msg.use_theta else None)
    elif mode == "rates":
        cmd = DriverCommand.rates(msg.l1_rate_m_s, msg.l2_rate_m_s, msg.theta_rate_rad_s)
    else:
        cmd = DriverCommand.simple(mode)
    return int(msg.tick), cmd


# ----------------------------------------------------------------------------- vehicle
def wrench_msg(t_s: float, wrench: MountWrench) -> Any:
    """``geometry_msgs/WrenchStamped`` of the wrench the arm puts on the vehicle, body axes (FLU) at the mount (frame ``arm_mount``)."""
    return msg_class("geometry_msgs/msg/WrenchStamped")(
        header=header(t_s, MOUNT_FRAME),
        wrench=msg_class("geometry_msgs/msg/Wrench")(force=_vec3("geometry_msgs/msg/Vector3", wrench.force_body_n),
                                                     torque=_vec3("geometry_msgs/msg/Vector3", wrench.torque_body_nm)),
    )


def encode_wrench(t_s: float, force_body_n: ArrayLike, torque_body_nm: ArrayLike) -> bytes:
    """CDR bytes of the mount wrench (the payload of ``arm/wrench``): force N, torque N m about the mount, body FLU."""
    return encode(keys.ARM_WRENCH, wrench_msg(t_s, MountWrench(np.asarray(force_body_n, float), np.asarray(torque_body_nm, float))))


def wrench_from_msg(msg: Any) -> tuple[float, MountWrench]:
    """``(t_s, MountWrench)`` from a ``geometry_msgs/WrenchStamped``."""
    return from_time(msg.header.stamp), MountWrench(_arr(msg.wrench.force), _arr(msg.wrench.torque))


def odometry_msg(t_s: float, state: VehicleState) -> Any:
    """``nav_msgs/Odometry`` of a :class:`VehicleState`.

    Pose in ``world`` (ENU-like, z up); twist in the child frame ``base_link`` (body FLU) as REP-105 asks:
    the world velocity is rotated into the body. Covariances are zero (ground truth or unknown).
    """
    q = quat_normalize(state.quat_wxyz)
    r_world_body = quat_to_matrix(q)
    v_body = r_world_body.T @ np.asarray(state.velocity_world_m_s, dtype=float)
    pose = msg_class("geometry_msgs/msg/Pose")(
        position=_vec3("geometry_msgs/msg/Point", state.position_world_m),
        orientation=msg_class("geometry_msgs/msg/Quaternion")(**dict(zip("xyzw", quat_wxyz_to_xyzw(q)))),
    )
    twist = msg_class("geometry_msgs/msg/Twist")(linear=_vec3("geometry_msgs/msg/Vector3", v_body),
                                                 angular=_vec3("geometry_msgs/msg/Vector3", state.rates_body_rad_s))
    return msg_class("nav_msgs/msg/Odometry")(
        header=header(t_s, WORLD_FRAME), child_frame_id=BODY_FRAME,
        pose=msg_class("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=np.zeros(36)),
        twist=msg_class("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36)),
    )


def encode_odometry(t_s: float, state: VehicleState) -> bytes:
    """CDR bytes of :func:`odometry_msg` (the payload of ``vehicle/odometry``)."""
    return encode(keys.VEHICLE_ODOMETRY, odometry_msg(t_s, state))


def odometry_from_msg(msg: Any) -> tuple[float, VehicleState]:
    """``(t_s, VehicleState)`` from a ``nav_msgs/Odometry`` (body twist rotated back to a world velocity)."""
    o = msg.pose.pose.orientation
    q = quat_normalize(quat_xyzw_to_wxyz([o.x, o.y, o.z, o.w]))
    v_world = quat_to_matrix(q) @ _arr(msg.twist.twist.linear)
    state = VehicleState.of(_arr(msg.pose.pose.position), v_world, q, _arr(msg.twist.twist.angular))
    return from_time(msg.header.stamp), state


def setpoint_to_msg(t_s: float, setpoint: Setpoint, tick: int = 0, motors_enabled: bool = True) -> Any:
    """``tapearm_msgs/VehicleSetpoint`` of a :class:`Setpoint` (world frame) and the motor enable."""
    return msg_class("tapearm_msgs/msg/VehicleSetpoint")(
        header=header(t_s, WORLD_FRAME), tick=int(tick), motors_enabled=bool(motors_enabled),
        position=_vec3("geometry_msgs/msg/Point", setpoint.position_world_m), yaw_rad=float(setpoint.yaw_rad),
        velocity=_vec3("geometry_msgs/msg/Vector3", setpoint.velocity_world_m_s),
        acceleration=_vec3("geometry_msgs/msg/Vector3", setpoint.accel_world_m_s2),
    )


def setpoint_from_msg(msg: Any) -> tuple[float, Setpoint]:
    """``(t_s, Setpoint)`` from a ``tapearm_msgs/VehicleSetpoint``."""
    sp = Setpoint(_arr(msg.position), float(msg.yaw_rad), _arr(msg.velocity), _arr(msg.acceleration))
    return from_time(msg.header.stamp), sp


def odometry_of_sample(t_s: float, sample: VehicleSample) -> Any:
    """``nav_msgs/Odometry`` of a :class:`VehicleSample`, the sensors' values as they are (no renormalizing, no rotation):
    pose in ``world``, twist in ``base_link`` (REP-105)."""
    w, x, y, z = sample.quat_wxyz
    pose = msg_class("geometry_msgs/msg/Pose")(
        position=_vec3("geometry_msgs/msg/Point", sample.position_world_m),
        orientation=msg_class("geometry_msgs/msg/Quaternion")(x=float(x), y=float(y), z=float(z), w=float(w)),
    )
    twist = msg_class("geometry_msgs/msg/Twist")(linear=_vec3("geometry_msgs/msg/Vector3", sample.velocity_body_m_s),
                                                 angular=_vec3("geometry_msgs/msg/Vector3", sample.rates_body_rad_s))
    return msg_class("nav_msgs/msg/Odometry")(
        header=header(t_s, WORLD_FRAME), child_frame_id=BODY_FRAME,
        pose=msg_class("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=np.zeros(36)),
        twist=msg_class("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36)),
    )


def sample_of_odometry(msg: Any) -> tuple[float, VehicleSample]:
    """``(t_s, VehicleSample)`` from a ``nav_msgs/Odometry`` (the inverse of :func:`odometry_of_sample`, bit for bit)."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    sample = VehicleSample((float(p.x), float(p.y), float(p.z)), (float(v.x), float(v.y), float(v.z)),
                           (float(o.w), float(o.x), float(o.y), float(o.z)), (float(w.x), float(w.y), float(w.z)))
    return from_time(msg.header.stamp), sample


def ground_truth_to_msg(t_s: float, truth: GroundTruth, tick: int = 0) -> Any:
    """``tapearm_msgs/SimGroundTruth`` of a :class:`GroundTruth` (payload fields 0 without a payload)."""
    pp = truth.payload_position_world_m if truth.has_payload else (0.0, 0.0, 0.0)
    pg = truth.payload_grasp_point_world_m if truth.has_payload else (0.0, 0.0, 0.0)
    w, x, y, z = truth.arm_base_quat_wxyz
    base = msg_class("geometry_msgs/msg/Pose")(
        position=_vec3("geometry_msgs/msg/Point", truth.arm_base_position_world_m),
        orientation=msg_class("geometry_msgs/msg/Quaternion")(x=float(x), y=float(y), z=float(z), w=float(w)),
    )
    vw, vx, vy, vz = truth.vehicle_quat_wxyz if truth.has_vehicle else (1.0, 0.0, 0.0, 0.0)
    vehicle = msg_class("geometry_msgs/msg/Pose")(
        position=_vec3("geometry_msgs/msg/Point", truth.vehicle_position_world_m if truth.has_vehicle else (0.0, 0.0, 0.0)),
        orientation=msg_class("geometry_msgs/msg/Quaternion")(x=float(vx), y=float(vy), z=float(vz), w=float(vw)),
    )
    return msg_class("tapearm_msgs/msg/SimGroundTruth")(
        header=header(t_s, WORLD_FRAME), tick=int(tick), vehicle_on_ground=bool(truth.vehicle_on_ground),
        has_payload=bool(truth.has_payload), payload_position=_vec3("geometry_msgs/msg/Point", pp),
        payload_grasp_point=_vec3("geometry_msgs/msg/Point", pg), payload_held=bool(truth.payload_held),
        arm_lowest_z_m=float(truth.arm_lowest_z_m), arm_ground_contacts=int(truth.arm_ground_contacts), arm_base=base,
        vehicle_body_ground_contacts=int(truth.vehicle_body_ground_contacts), tape_contact_force_n=float(truth.tape_contact_force_n),
        arm_swing_deg=float(truth.arm_swing_deg), has_vehicle=truth.has_vehicle, vehicle=vehicle,
        has_tape_side_contact=truth.has_tape_side_contact, **_side_contact(truth),
    )


def _side_contact(truth: GroundTruth) -> dict[str, float]:
    """The side-contact fields of a ground truth as a message carries them (0 without a side contact: the bus has no NaN)."""
    if not truth.has_tape_side_contact:
        return {"tape_contact_station_m": 0.0, "tape_contact_deflection_m": 0.0, "tape_contact_statics_n": 0.0}
    return {"tape_contact_station_m": float(truth.tape_contact_station_m), "tape_contact_deflection_m": float(truth.tape_contact_deflection_m),
            "tape_contact_statics_n": float(truth.tape_contact_statics_n)}


def _side_contact_of(has: bool, station_m: float, deflection_m: float, statics_n: float) -> dict[str, float]:
    """The side-contact fields of a ground truth from a message's (none without a side contact: they stay NaN)."""
    if not has:
        return {}
    return {"tape_contact_station_m": float(station_m), "tape_contact_deflection_m": float(deflection_m), "tape_contact_statics_n": float(statics_n)}


def ground_truth_from_msg(msg: Any) -> tuple[int, GroundTruth]:
    """``(tick, GroundTruth)`` from a ``tapearm_msgs/SimGroundTruth`` (NaN payload fields without a payload, NaN vehicle pose without a vehicle)."""
    def v3(v: Any) -> tuple[float, float, float]:
        return (float(v.x), float(v.y), float(v.z))

    nan3 = (math.nan, math.nan, math.nan)
    o, vo = msg.arm_base.orientation, msg.vehicle.orientation
    return int(msg.tick), GroundTruth(
        vehicle_on_ground=bool(msg.vehicle_on_ground), has_payload=bool(msg.has_payload),
        payload_position_world_m=v3(msg.payload_position) if msg.has_payload else nan3,
        payload_grasp_point_world_m=v3(msg.payload_grasp_point) if msg.has_payload else nan3,
        payload_held=bool(msg.payload_held), arm_lowest_z_m=float(msg.arm_lowest_z_m), arm_ground_contacts=int(msg.arm_ground_contacts),
        arm_base_position_world_m=v3(msg.arm_base.position), arm_base_quat_wxyz=(float(o.w), float(o.x), float(o.y), float(o.z)),
        vehicle_body_ground_contacts=int(msg.vehicle_body_ground_contacts), tape_contact_force_n=float(msg.tape_contact_force_n),
        arm_swing_deg=float(msg.arm_swing_deg),
        vehicle_position_world_m=v3(msg.vehicle.position) if msg.has_vehicle else nan3,
        vehicle_quat_wxyz=(float(vo.w), float(vo.x), float(vo.y), float(vo.z)) if msg.has_vehicle else (math.nan,) * 4,  # type: ignore[arg-type]
        **_side_contact_of(msg.has_tape_side_contact, msg.tape_contact_station_m, msg.tape_contact_deflection_m, msg.tape_contact_statics_n),
    )


def rotor_command_msg(t_s: float, thrust_n: ArrayLike, tick: int = 0) -> Any:
    """``tapearm_msgs/RotorCommand``: thrust per rotor, N, answering the state at ``t_s``."""
    return msg_class("tapearm_msgs/msg/RotorCommand")(header=header(t_s), tick=int(tick),
                                                       thrust_n=np.asarray(thrust_n, dtype=float).reshape(-1).copy())


# ----------------------------------------------------------------------------- simulation and nodes
def clock_msg(t_s: float) -> Any:
    """``rosgraph_msgs/Clock`` at simulation time ``t_s``."""
    return msg_class("rosgraph_msgs/msg/Clock")(clock=to_time(t_s))


def encode_clock(t_s: float) -> bytes:
    """CDR bytes of :func:`clock_msg` (the payload of ``sim/clock``)."""
    return encode(keys.SIM_CLOCK, clock_msg(t_s))


def tick_msg(tick: int, t_s: float, dt_s: float, awaited: list[str] | tuple[str, ...], realtime: bool = False, control_dt_s: float | None = None) -> Any:
    """``tapearm_msgs/SimTick``: tick ``tick`` at simulation time ``t_s``; the sim steps ``dt_s`` after the acks of ``awaited``.

    ``control_dt_s`` is the period of the control ticks (``dt_s`` when every tick is one)."""
    cls = msg_class("tapearm_msgs/msg/SimTick")
    for node in awaited:
        keys.check_id(node, "node_id")
    return cls(header=header(t_s), tick=int(tick), dt_s=float(dt_s), control_dt_s=float(dt_s if control_dt_s is None else control_dt_s),
               mode=cls.MODE_REALTIME if realtime else cls.MODE_LOCKSTEP, awaited=list(awaited))


def link_status_msg(t_s: float, node_id: str, link: str, url: str, *, connected: bool, heartbeat_age_s: float, timeout_s: float,
                    system_id: int, heartbeats: int, losses: int) -> Any:
    """``tapearm_msgs/LinkStatus``: a node's MAVLink link to an autopilot (``heartbeat_age_s`` -1 before the first heartbeat, s)."""
    return msg_class("tapearm_msgs/msg/LinkStatus")(header=header(t_s), node_id=keys.check_id(node_id, "node_id"), link=str(link), url=str(url),
                                                    connected=bool(connected), heartbeat_age_s=float(heartbeat_age_s), timeout_s=float(timeout_s),
                                                    system_id=int(system_id), heartbeats=int(heartbeats), losses=int(losses))


def ack_msg(tick: int, t_s: float, node_id: str, compute_s: float = 0.0) -> Any:
    """``tapearm_msgs/TickAck``: ``node_id`` has published everything it has for tick ``tick``."""
    return msg_class("tapearm_msgs/msg/TickAck")(header=header(t_s), tick=int(tick),
                                                  node_id=keys.check_id(node_id, "node_id"), compute_s=float(compute_s))


# ----------------------------------------------------------------------------- the hot path
# The messages of every rate-loop tick (odometry, wrench, tick, ack, rotor command), encoded and decoded
# with the per-type compiled codec of :mod:`aerial_tapearm.bus.fastcdr` straight from and to the
# project's values: the same bytes as :func:`encode` of the matching message object (tests/test_bus.py
# checks it), the same checks as :func:`decode` (non-finite values, frames, enumerations, a unit
# quaternion), a few microseconds instead of a hundred or more.
_ZERO36 = (0.0,) * 36


@functools.cache
def codec(msgtype: str) -> Any:
    """The compiled codec of a message type (:func:`aerial_tapearm.bus.fastcdr.compile_codec`)."""
    from aerial_tapearm.bus import fastcdr

    return fastcdr.compile_codec(msgtype)


def _fast_encode(key: str, values: tuple[Any, ...]) -> bytes:
    c = codec(msgtype_of(key))
    bad = c.non_finite(values)
    if bad:
        raise BusMessageError(key, f"{bad} is not finite", "non_finite")
    return c.encode(values)


def fast_decode(key_or_type: str, payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[Any, ...]:
    """Decode a CDR payload to its flat leaf values (:mod:`aerial_tapearm.bus.fastcdr`'s convention), refusing
    a schema of another type, malformed bytes and non-finite values as :func:`decode` does (``BusMessageError``)."""
    from aerial_tapearm.bus.fastcdr import FastCdrError

    msgtype = msgtype_of(key_or_type)
    if schema and schema != msgtype:
        raise BusMessageError(key_or_type, f"payload is {schema}, the key carries {msgtype}", "wrong_type")
    c = codec(msgtype)
    try:
        values = c.decode(payload)
    except FastCdrError as exc:
        raise BusMessageError(key_or_type, f"cannot decode {len(payload)} bytes as {msgtype}: {exc.reason} ({exc.field})") from None
    bad = c.non_finite(values)
    if bad:
        raise BusMessageError(key_or_type, f"{bad} is not finite", "non_finite")
    return values


def _stamp(t_s: float) -> tuple[int, int]:
    if not math.isfinite(t_s):
        raise BusMessageError("builtin_interfaces/msg/Time", f"time {t_s} is not finite", "non_finite")
    return timebase.split_ns(timebase.to_ns(t_s))


def _frames(key: str, got: str, expected: str) -> None:
    if got != expected:
        raise BusMessageError(key, f"frame_id {got!r}, expected {expected!r}", "wrong_type")


def encode_odometry_sample(t_s: float, sample: VehicleSample) -> bytes:
    """:func:`encode` of :func:`odometry_of_sample`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    p, v, w = sample.position_world_m, sample.velocity_body_m_s, sample.rates_body_rad_s
    qw, qx, qy, qz = sample.quat_wxyz
    return _fast_encode(keys.VEHICLE_ODOMETRY, (sec, ns, WORLD_FRAME, BODY_FRAME, float(p[0]), float(p[1]), float(p[2]), float(qx), float(qy), float(qz), float(qw),
                                                _ZERO36, float(v[0]), float(v[1]), float(v[2]), float(w[0]), float(w[1]), float(w[2]), _ZERO36))


def decode_odometry_sample(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, VehicleSample]:
    """``(stamp_ns, VehicleSample)`` of a ``vehicle/odometry`` payload: :func:`sample_of_odometry` of :func:`decode`, on the fast path."""
    key = keys.VEHICLE_ODOMETRY
    f = fast_decode(key, payload, schema)
    if f[2] != WORLD_FRAME or f[3] != BODY_FRAME:
        raise BusMessageError(key, f"frames {f[2]!r} -> {f[3]!r}, expected {WORLD_FRAME!r} -> {BODY_FRAME!r}", "wrong_type")
    qx, qy, qz, qw = f[7], f[8], f[9], f[10]
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if abs(norm - 1.0) > 1e-3:
        raise BusMessageError(key, f"orientation quaternion has norm {norm:.6g}, expected 1", "malformed")
    return f[0] * 1_000_000_000 + f[1], VehicleSample((f[4], f[5], f[6]), (f[12], f[13], f[14]), (qw, qx, qy, qz), (f[15], f[16], f[17]))


def encode_wrench_fast(t_s: float, wrench: MountWrench) -> bytes:
    """:func:`encode` of :func:`wrench_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    fo, to = wrench.force_body_n, wrench.torque_body_nm
    return _fast_encode(keys.ARM_WRENCH, (sec, ns, MOUNT_FRAME, float(fo[0]), float(fo[1]), float(fo[2]), float(to[0]), float(to[1]), float(to[2])))


def decode_wrench_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, MountWrench]:
    """``(stamp_ns, MountWrench)`` of an ``arm/wrench`` payload: :func:`wrench_from_msg` of :func:`decode`, on the fast path."""
    f = fast_decode(keys.ARM_WRENCH, payload, schema)
    _frames(keys.ARM_WRENCH, f[2], MOUNT_FRAME)
    return f[0] * 1_000_000_000 + f[1], MountWrench(np.array(f[3:6]), np.array(f[6:9]))


def encode_tick_fast(tick: int, t_s: float, dt_s: float, awaited: tuple[str, ...] | list[str], realtime: bool = False, control_dt_s: float | None = None) -> bytes:
    """:func:`encode` of :func:`tick_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    for node in awaited:
        keys.check_id(node, "node_id")
    return _fast_encode(keys.SIM_TICK, (sec, ns, "", int(tick), float(dt_s), float(dt_s if control_dt_s is None else control_dt_s), 1 if realtime else 0, tuple(awaited)))


def decode_tick_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> TickInfo:
    """A ``sim/tick`` payload as a :class:`TickInfo` (the checks of :func:`decode`), on the fast path."""
    f = fast_decode(keys.SIM_TICK, payload, schema)
    if not 0 <= f[6] < 2:
        raise BusMessageError(keys.SIM_TICK, f"mode = {f[6]} is not one of 0..1", "malformed")
    return TickInfo(f[3], f[0] * 1_000_000_000 + f[1], timebase.from_sec_nanosec(f[0], f[1]), f[4], f[5] or f[4], f[6] == 1, tuple(f[7]))


def encode_ack_fast(tick: int, t_s: float, node_id: str, compute_s: float = 0.0) -> bytes:
    """:func:`encode` of :func:`ack_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    return _fast_encode(keys.SIM_ACK, (sec, ns, "", int(tick), keys.check_id(node_id, "node_id"), float(compute_s)))


def decode_ack_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, str]:
    """``(tick, node_id)`` of a ``sim/ack/<node>`` payload, on the fast path."""
    f = fast_decode(keys.SIM_ACK, payload, schema)
    return f[3], f[4]


def encode_rotors_fast(t_s: float, thrust_n: tuple[float, ...] | list[float], tick: int = 0) -> bytes:
    """:func:`encode` of :func:`rotor_command_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    return _fast_encode(keys.VEHICLE_ACTUATORS, (sec, ns, "", int(tick), tuple(float(v) for v in thrust_n)))


def decode_rotors_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, int, tuple[float, ...]]:
    """``(tick, stamp_ns, thrusts)`` of a ``vehicle/actuators`` payload, on the fast path."""
    f = fast_decode(keys.VEHICLE_ACTUATORS, payload, schema)
    return f[3], f[0] * 1_000_000_000 + f[1], tuple(f[4])


def stamp_ns_fast(key_or_type: str, payload: bytes | bytearray | memoryview, schema: str | None = None) -> int | None:
    """Check a payload (as :func:`fast_decode`: well-formed, of the key's type, finite) and return its header
    stamp in ns (None for a type without a header)."""
    msgtype = msgtype_of(key_or_type)
    f = fast_decode(key_or_type, payload, schema)
    if codec(msgtype).fields[:2] == ("header.stamp.sec", "header.stamp.nanosec"):
        return int(f[0] * 1_000_000_000 + f[1])
    return None


def encode_measurement_fast(meas: ArmMeasurement, tick: int = 0) -> bytes:
    """:func:`encode` of :func:`arm_measurement_to_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(meas.t_s)
    return _fast_encode(keys.ARM_MEASUREMENT, (
        sec, ns, "", int(tick), float(meas.l1_m), float(meas.l2_m), float(meas.theta_rad), float(meas.l1_rate_m_s), float(meas.l2_rate_m_s),
        float(meas.theta_rate_rad_s), float(meas.cable_left_m), float(meas.cable_right_m), float(meas.cable_left_tension_n),
        float(meas.cable_right_tension_n), bool(meas.gripper_closed), bool(meas.gripper_holding), tuple(sorted(meas.faults))))


def encode_ground_truth_fast(t_s: float, truth: GroundTruth, tick: int = 0) -> bytes:
    """:func:`encode` of :func:`ground_truth_to_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    pp = truth.payload_position_world_m if truth.has_payload else (0.0, 0.0, 0.0)
    pg = truth.payload_grasp_point_world_m if truth.has_payload else (0.0, 0.0, 0.0)
    bp = truth.arm_base_position_world_m
    w, x, y, z = truth.arm_base_quat_wxyz
    has_vehicle = truth.has_vehicle
    vp = truth.vehicle_position_world_m if has_vehicle else (0.0, 0.0, 0.0)
    vw, vx, vy, vz = truth.vehicle_quat_wxyz if has_vehicle else (1.0, 0.0, 0.0, 0.0)
    return _fast_encode(keys.SIM_GROUND_TRUTH, (
        sec, ns, WORLD_FRAME, int(tick), bool(truth.vehicle_on_ground), bool(truth.has_payload), float(pp[0]), float(pp[1]), float(pp[2]),
        float(pg[0]), float(pg[1]), float(pg[2]), bool(truth.payload_held), float(truth.arm_lowest_z_m), int(truth.arm_ground_contacts),
        float(bp[0]), float(bp[1]), float(bp[2]), float(x), float(y), float(z), float(w), int(truth.vehicle_body_ground_contacts),
        float(truth.tape_contact_force_n), float(truth.arm_swing_deg), has_vehicle, float(vp[0]), float(vp[1]), float(vp[2]),
        float(vx), float(vy), float(vz), float(vw), truth.has_tape_side_contact, *_side_contact(truth).values()))


def encode_clock_fast(t_s: float) -> bytes:
    """:func:`encode_clock`, byte for byte, on the fast path."""
    return _fast_encode(keys.SIM_CLOCK, _stamp(t_s))


def encode_actuators_fast(command: ActuatorCommand, t_s: float, tick: int = 0) -> bytes:
    """:func:`encode` of :func:`actuator_command_to_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    c = command
    return _fast_encode(keys.ARM_ACTUATORS, (sec, ns, "", int(tick), float(c.q1_m), float(c.q2_m), float(c.cable_left_m), float(c.cable_right_m),
                                             bool(c.gripper_closed), float(c.q1_rate_m_s), float(c.q2_rate_m_s), float(c.cable_left_rate_m_s),
                                             float(c.cable_right_rate_m_s)))


def decode_actuators_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, ActuatorCommand]:
    """``(tick, ActuatorCommand)`` of an ``arm/actuators`` payload: :func:`actuator_command_from_msg` of :func:`decode`, on the fast path."""
    tick, _t_s, command = decode_actuators_stamped(payload, schema)
    return tick, command


def encode_arm_command_fast(command: DriverCommand, t_s: float, tick: int = 0, tick_index: int = 0, tick_count: int = 1) -> bytes:
    """:func:`encode` of :func:`arm_command_to_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    c = command
    return _fast_encode(keys.ARM_COMMAND, (
        sec, ns, ARM_PLANE_FRAME, int(tick), int(tick_index), int(tick_count), COMMAND_MODES.index(c.mode), float(c.l1_m or 0.0), float(c.l2_m or 0.0),
        float(c.theta_rad or 0.0), float(c.duration_s or 0.0), float(c.x_m), float(c.y_m), c.mode == "task" and c.l1_m is not None,
        c.mode == "task" and c.theta_rad is not None, float(c.l1_rate_m_s), float(c.l2_rate_m_s), float(c.theta_rate_rad_s)))


def decode_arm_command_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, int, int, DriverCommand]:
    """``(tick, tick_index, tick_count, DriverCommand)`` of an ``arm/command`` payload (the checks of :func:`decode`), on the fast path."""
    f = fast_decode(keys.ARM_COMMAND, payload, schema)
    return f[3], f[4], f[5], _arm_command_of(f)


def _arm_command_of(f: tuple[Any, ...]) -> DriverCommand:
    if not 0 <= f[6] < len(COMMAND_MODES):
        raise BusMessageError(keys.ARM_COMMAND, f"mode = {f[6]} is not one of 0..{len(COMMAND_MODES) - 1}", "malformed")
    mode = COMMAND_MODES[f[6]]
    if mode == "joint":
        return DriverCommand.joint(f[7], f[8], f[9], f[10] if f[10] > 0 else None)
    if mode == "task":
        return DriverCommand.task(f[11], f[12], f[7] if f[13] else None, f[9] if f[14] else None)
    if mode == "rates":
        return DriverCommand.rates(f[15], f[16], f[17])
    return DriverCommand.simple(mode)


# ----------------------------------------------------------------------------- the control tick's other messages
_MODE_OF = {i: m for m, i in _MODES.items()}
_GRIPPER_OF = {i: g for g, i in _GRIPPERS.items()}


def encode_arm_status_fast(state: ArmState, tick: int = 0, commands_received: int = 0, commands_refused: int = 0, updates: int = 0) -> bytes:
    """:func:`encode` of the ``ArmStatus`` of :func:`arm_state_to_msgs`, byte for byte, on the fast path."""
    s = state
    sec, ns = _stamp(s.t_s)
    return _fast_encode(keys.ARM_STATUS, (
        sec, ns, ARM_PLANE_FRAME, int(tick), _MODES[s.mode], bool(s.arrived), float(s.reference_l1_m), float(s.reference_l2_m),
        float(s.reference_theta_rad), float(s.tip_x_m), float(s.tip_y_m), float(s.cable_left_m), float(s.cable_right_m),
        float(s.cable_left_tension_n), float(s.cable_right_tension_n), _GRIPPERS[s.gripper], tuple(sorted(s.faults)),
        int(commands_received), int(commands_refused), int(updates), float(s.l1_m), float(s.l2_m), float(s.theta_rad),
        float(s.l1_rate_m_s), float(s.l2_rate_m_s), float(s.theta_rate_rad_s), str(s.last_refusal_code), str(s.last_refusal)))


def encode_joint_states_fast(state: ArmState) -> bytes:
    """:func:`encode` of the ``JointState`` of :func:`arm_state_to_msgs`, byte for byte, on the fast path."""
    s = state
    sec, ns = _stamp(s.t_s)
    closure = 0.0 if s.gripper is Gripper.OPEN else 1.0
    return _fast_encode(keys.ARM_JOINT_STATES, (
        sec, ns, JOINT_STATES_FRAME, JOINT_NAMES, (float(s.l1_m), float(s.l2_m), float(s.theta_rad), closure),
        (float(s.l1_rate_m_s), float(s.l2_rate_m_s), float(s.theta_rate_rad_s), 0.0), ()))


def decode_arm_status_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, ArmState, int, int, int]:
    """``(tick, ArmState, commands_received, commands_refused, updates)`` of an ``arm/status`` payload (the checks of :func:`decode`)."""
    key = keys.ARM_STATUS
    f = fast_decode(key, payload, schema)
    _frames(key, f[2], ARM_PLANE_FRAME)
    if f[4] not in _MODE_OF or f[15] not in _GRIPPER_OF:
        raise BusMessageError(key, f"mode = {f[4]} or gripper = {f[15]} is out of its enumeration", "malformed")
    state = ArmState(
        t_s=timebase.from_sec_nanosec(f[0], f[1]), mode=_MODE_OF[f[4]], l1_m=f[20], l2_m=f[21], theta_rad=f[22],
        l1_rate_m_s=f[23], l2_rate_m_s=f[24], theta_rate_rad_s=f[25], tip_x_m=f[9], tip_y_m=f[10],
        reference_l1_m=f[6], reference_l2_m=f[7], reference_theta_rad=f[8], cable_left_m=f[11], cable_right_m=f[12],
        cable_left_tension_n=f[13], cable_right_tension_n=f[14], gripper=_GRIPPER_OF[f[15]], faults=frozenset(f[16]),
        arrived=bool(f[5]), last_refusal_code=f[26], last_refusal=f[27])
    return f[3], state, f[17], f[18], f[19]


def encode_setpoint_fast(t_s: float, setpoint: Setpoint, tick: int = 0, motors_enabled: bool = True) -> bytes:
    """:func:`encode` of :func:`setpoint_to_msg`, byte for byte, on the fast path."""
    sec, ns = _stamp(t_s)
    p, v, a = setpoint.position_world_m, setpoint.velocity_world_m_s, setpoint.accel_world_m_s2
    return _fast_encode(keys.VEHICLE_SETPOINT, (sec, ns, WORLD_FRAME, int(tick), float(p[0]), float(p[1]), float(p[2]), float(setpoint.yaw_rad),
                                                float(v[0]), float(v[1]), float(v[2]), float(a[0]), float(a[1]), float(a[2]), bool(motors_enabled)))


def decode_setpoint_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, float, Setpoint, bool]:
    """``(tick, t_s, Setpoint, motors_enabled)`` of a ``vehicle/setpoint`` payload (the checks of :func:`decode`)."""
    key = keys.VEHICLE_SETPOINT
    f = fast_decode(key, payload, schema)
    _frames(key, f[2], WORLD_FRAME)
    sp = Setpoint(np.array(f[4:7]), float(f[7]), np.array(f[8:11]), np.array(f[11:14]))
    return f[3], timebase.from_sec_nanosec(f[0], f[1]), sp, bool(f[14])


def decode_measurement_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, ArmMeasurement]:
    """``(tick, ArmMeasurement)`` of an ``arm/measurement`` payload: :func:`arm_measurement_from_msg` of :func:`decode`, on the fast path."""
    f = fast_decode(keys.ARM_MEASUREMENT, payload, schema)
    return f[3], ArmMeasurement(
        t_s=timebase.from_sec_nanosec(f[0], f[1]), l1_m=f[4], l2_m=f[5], theta_rad=f[6], l1_rate_m_s=f[7], l2_rate_m_s=f[8],
        theta_rate_rad_s=f[9], cable_left_m=f[10], cable_right_m=f[11], cable_left_tension_n=f[12], cable_right_tension_n=f[13],
        gripper_closed=bool(f[14]), gripper_holding=bool(f[15]), faults=frozenset(f[16]))


def decode_ground_truth_fast(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, float, GroundTruth]:
    """``(tick, t_s, GroundTruth)`` of a ``sim/ground_truth`` payload: :func:`ground_truth_from_msg` of :func:`decode`, on the fast path."""
    key = keys.SIM_GROUND_TRUTH
    f = fast_decode(key, payload, schema)
    _frames(key, f[2], WORLD_FRAME)
    nan3 = (math.nan, math.nan, math.nan)
    has = bool(f[5])
    return f[3], timebase.from_sec_nanosec(f[0], f[1]), GroundTruth(
        vehicle_on_ground=bool(f[4]), has_payload=has, payload_position_world_m=(f[6], f[7], f[8]) if has else nan3,
        payload_grasp_point_world_m=(f[9], f[10], f[11]) if has else nan3, payload_held=bool(f[12]), arm_lowest_z_m=f[13],
        arm_ground_contacts=int(f[14]), arm_base_position_world_m=(f[15], f[16], f[17]), arm_base_quat_wxyz=(f[21], f[18], f[19], f[20]),
        vehicle_body_ground_contacts=int(f[22]), tape_contact_force_n=f[23], arm_swing_deg=f[24],
        vehicle_position_world_m=(f[26], f[27], f[28]) if f[25] else nan3, vehicle_quat_wxyz=(f[32], f[29], f[30], f[31]) if f[25] else (math.nan,) * 4,
        **_side_contact_of(f[33], f[34], f[35], f[36]))


def decode_actuators_stamped(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, float, ActuatorCommand]:
    """``(tick, t_s, ActuatorCommand)`` of an ``arm/actuators`` payload, on the fast path."""
    f = fast_decode(keys.ARM_ACTUATORS, payload, schema)
    return f[3], timebase.from_sec_nanosec(f[0], f[1]), ActuatorCommand(
        q1_m=f[4], q2_m=f[5], cable_left_m=f[6], cable_right_m=f[7], gripper_closed=f[8], q1_rate_m_s=f[9], q2_rate_m_s=f[10],
        cable_left_rate_m_s=f[11], cable_right_rate_m_s=f[12])


def decode_arm_command_stamped(payload: bytes | bytearray | memoryview, schema: str | None = None) -> tuple[int, float, int, int, DriverCommand]:
    """``(tick, t_s, tick_index, tick_count, DriverCommand)`` of an ``arm/command`` payload, on the fast path."""
    f = fast_decode(keys.ARM_COMMAND, payload, schema)
    return f[3], timebase.from_sec_nanosec(f[0], f[1]), f[4], f[5], _arm_command_of(f)
