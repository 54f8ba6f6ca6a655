"""Every Zenoh key expression of the project, built here: ``tapearm/v1/<vehicle_id>/<topic>[/<node_id>]``.

One chunk per id, variable parts late: the vehicle id is the third chunk, a node id (for the per-node
keys ``sim/ack``, ``status`` and ``alive``) the last. A ROS 2 topic ``/tapearm/v1/<vehicle_id>/<topic>``
is the same name with a leading ``/``: zenoh-bridge-ros2dds (namespace ``/``) maps a ROS 2 name to the key
without its first ``/`` (see docs/bus.md).

Publishers only ever get concrete keys from :func:`key` or :class:`VehicleKeys`; wildcards come only from
:func:`pattern`, for subscribers and queries, and :func:`check_publishable` refuses them. The table
:data:`TOPICS` says what each key carries (the ROS 2 type) and with which QoS it is published; the
messages and session modules read it, so a key, its type and its QoS are named once.

This module imports neither Zenoh nor rosbags.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from aerial_tapearm.bus import BusConfigError

ROOT = "tapearm"
VERSION = "v1"
PREFIX = f"{ROOT}/{VERSION}"

# Ids become one chunk of a key and one token of a ROS 2 topic name, so they follow the stricter of the
# two: ROS 2 tokens are [A-Za-z0-9_] and must not start with a digit; Zenoh reserves / * $ # ? and more.
_ID_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")
ID_RULE = "1 to 63 characters from A-Z a-z 0-9 _, starting with a letter (no '/', '*', '$', '#', '?', '-', '.', spaces)"

# Priorities as Zenoh numbers them (1 highest ... 7 lowest); session.py maps them to zenoh.Priority.
PRIORITY_REAL_TIME = 1
PRIORITY_INTERACTIVE_HIGH = 2
PRIORITY_INTERACTIVE_LOW = 3
PRIORITY_DATA_HIGH = 4
PRIORITY_DATA = 5
PRIORITY_DATA_LOW = 6
PRIORITY_BACKGROUND = 7


@dataclass(frozen=True)
class Qos:
    """How a key is published.

    Attributes:
        reliable: Reliable (True) or best effort (False).
        block: Congestion control: block the publisher (True) or drop the sample (False) when the link is congested.
        priority: Zenoh priority, 1 (real time) ... 7 (background).
        express: Send at once, without batching.
    """

    reliable: bool = True
    block: bool = False
    priority: int = PRIORITY_DATA
    express: bool = False

    def describe(self) -> str:
        """In words, as docs/bus.md's key table gives it: ``reliable, block, 2 interactive_high, express``."""
        return ", ".join(("reliable" if self.reliable else "best effort", "block" if self.block else "drop",
                          f"{self.priority} {PRIORITY_NAMES[self.priority]}", "express" if self.express else "no"))


PRIORITY_NAMES = {1: "real_time", 2: "interactive_high", 3: "interactive_low", 4: "data_high", 5: "data", 6: "data_low", 7: "background"}


# The lockstep path (sim outputs, controller outputs, tick and acks) shares one priority: Zenoh keeps the
# samples of one session and one priority in order on a reliable link, so what the sim publishes before a
# tick arrives before it, and what a controller publishes before its ack arrives before the ack.
LOCKSTEP = Qos(reliable=True, block=True, priority=PRIORITY_INTERACTIVE_HIGH, express=True)
COMMAND = Qos(reliable=True, block=True, priority=PRIORITY_INTERACTIVE_HIGH, express=True)
STATE = Qos(reliable=True, block=False, priority=PRIORITY_DATA_HIGH, express=False)
STATUS = Qos(reliable=True, block=False, priority=PRIORITY_BACKGROUND, express=False)


@dataclass(frozen=True)
class Topic:
    """One kind of key: what follows ``tapearm/v1/<vehicle_id>/``.

    Attributes:
        name: The topic below the vehicle, e.g. ``arm/joint_states``.
        msgtype: The ROS 2 message type of its payload (``""`` for liveliness tokens, which carry none).
        qos: How it is published.
        per_node: True when a node id follows the name (``sim/ack/<node_id>``).
        rate: How often it is published, in words (for the docs).
    """

    name: str
    msgtype: str
    qos: Qos
    per_node: bool = False
    rate: str = ""


ARM_JOINT_STATES = "arm/joint_states"
ARM_WRENCH = "arm/wrench"
ARM_COMMAND = "arm/command"
ARM_STATUS = "arm/status"
ARM_ACTUATORS = "arm/actuators"
ARM_MEASUREMENT = "arm/measurement"
VEHICLE_ODOMETRY = "vehicle/odometry"
VEHICLE_SETPOINT = "vehicle/setpoint"
VEHICLE_ACTUATORS = "vehicle/actuators"
SIM_CLOCK = "sim/clock"
SIM_TICK = "sim/tick"
SIM_GROUND_TRUTH = "sim/ground_truth"
SIM_ACK = "sim/ack"
NODE_STATUS = "status"
NODE_ALIVE = "alive"
LINK_STATUS = "link_status"

TOPICS: dict[str, Topic] = {
    t.name: t
    for t in (
        Topic(ARM_JOINT_STATES, "sensor_msgs/msg/JointState", STATE, rate="every control tick (100 Hz)"),
        Topic(ARM_WRENCH, "geometry_msgs/msg/WrenchStamped", LOCKSTEP, rate="every control tick"),
        Topic(ARM_COMMAND, "tapearm_msgs/msg/ArmCommand", COMMAND, rate="on demand (<= 100 Hz)"),
        Topic(ARM_STATUS, "tapearm_msgs/msg/ArmStatus", LOCKSTEP, rate="every control tick"),  # the mission waits for it: express
        Topic(ARM_ACTUATORS, "tapearm_msgs/msg/ActuatorCommand", LOCKSTEP, rate="every control tick"),
        Topic(ARM_MEASUREMENT, "tapearm_msgs/msg/ArmMeasurement", LOCKSTEP, rate="every control tick"),
        Topic(VEHICLE_ODOMETRY, "nav_msgs/msg/Odometry", LOCKSTEP, rate="every control tick"),
        Topic(VEHICLE_SETPOINT, "tapearm_msgs/msg/VehicleSetpoint", COMMAND, rate="every control tick"),
        Topic(VEHICLE_ACTUATORS, "tapearm_msgs/msg/RotorCommand", STATE, rate="every control tick (telemetry)"),
        Topic(SIM_CLOCK, "rosgraph_msgs/msg/Clock", LOCKSTEP, rate="every control tick"),
        Topic(SIM_TICK, "tapearm_msgs/msg/SimTick", LOCKSTEP, rate="every control tick"),
        Topic(SIM_GROUND_TRUTH, "tapearm_msgs/msg/SimGroundTruth", LOCKSTEP, rate="every control tick"),
        Topic(SIM_ACK, "tapearm_msgs/msg/TickAck", LOCKSTEP, per_node=True, rate="every tick that awaits the node"),
        Topic(NODE_STATUS, "tapearm_msgs/msg/NodeStatus", STATUS, per_node=True, rate="1 Hz, per node"),
        Topic(NODE_ALIVE, "", STATUS, per_node=True, rate="liveliness token, per node"),
        Topic(LINK_STATUS, "tapearm_msgs/msg/LinkStatus", STATUS, per_node=True, rate="on change and 1 Hz, per node with an autopilot link"),
    )
}

_WILD = ("*", "$", "#", "?")


def check_id(value: str, what: str = "vehicle_id") -> str:
    """Check an id that becomes one key chunk (and one ROS 2 name token).

    Args:
        value: The id.
        what: What it is, for the message (``vehicle_id``, ``node_id``).

    Returns:
        The id, unchanged.

    Raises:
        BusConfigError: The id is not allowed; the message names it and what is allowed.
    """
    if not isinstance(value, str) or _ID_RE.fullmatch(value) is None:
        raise BusConfigError(f"{what} {value!r} is not allowed: use {ID_RULE}")
    return value


def _topic(name: str) -> Topic:
    try:
        return TOPICS[name]
    except KeyError:
        raise BusConfigError(f"unknown topic {name!r}; known: {', '.join(TOPICS)}") from None


def key(topic: str, vehicle_id: str, node_id: str | None = None) -> str:
    """The concrete key of a topic for one vehicle (and one node, for the per-node topics).

    Args:
        topic: A name from :data:`TOPICS`, e.g. ``arm/joint_states`` or ``sim/ack``.
        vehicle_id: The vehicle (see :func:`check_id`).
        node_id: The node, required exactly for the per-node topics.

    Returns:
        ``tapearm/v1/<vehicle_id>/<topic>[/<node_id>]``, with no wildcard.

    Raises:
        BusConfigError: Unknown topic, bad id, or a node id missing or given where none belongs.
    """
    t = _topic(topic)
    check_id(vehicle_id, "vehicle_id")
    if t.per_node:
        if node_id is None:
            raise BusConfigError(f"topic {topic!r} is per node: give a node_id")
        return f"{PREFIX}/{vehicle_id}/{topic}/{check_id(node_id, 'node_id')}"
    if node_id is not None:
        raise BusConfigError(f"topic {topic!r} is not per node: give no node_id (got {node_id!r})")
    return f"{PREFIX}/{vehicle_id}/{topic}"


def pattern(topic: str | None = None, vehicle_id: str | None = None, node_id: str | None = None) -> str:
    """A key expression for subscribers and queries; what is left as None becomes a wildcard.

    Args:
        topic: A topic name, or None for every topic (``**``).
        vehicle_id: A vehicle, or None for every vehicle (``*``).
        node_id: For a per-node topic, a node, or None for every node (``*``).

    Returns:
        E.g. ``pattern("sim/ack", "x500")`` -> ``tapearm/v1/x500/sim/ack/*``;
        ``pattern(vehicle_id="x500")`` -> ``tapearm/v1/x500/**``. Never use it to publish.
    """
    vid = "*" if vehicle_id is None else check_id(vehicle_id, "vehicle_id")
    if topic is None:
        if node_id is not None:
            raise BusConfigError("a node_id needs a per-node topic")
        return f"{PREFIX}/{vid}/**"
    t = _topic(topic)
    if t.per_node:
        nid = "*" if node_id is None else check_id(node_id, "node_id")
        return f"{PREFIX}/{vid}/{topic}/{nid}"
    if node_id is not None:
        raise BusConfigError(f"topic {topic!r} is not per node: give no node_id (got {node_id!r})")
    return f"{PREFIX}/{vid}/{topic}"


def is_wildcard(key_expr: str) -> bool:
    """True when a key expression holds a wildcard (``*``, ``**``, ``$*``) or another reserved character."""
    return any(c in key_expr for c in _WILD)


def check_publishable(key_expr: str) -> str:
    """Refuse a key a publisher must not use (a wildcard, or not one of ours); return it unchanged otherwise.

    Raises:
        BusConfigError: The key holds a wildcard or does not parse as one of this module's keys.
    """
    if is_wildcard(key_expr):
        raise BusConfigError(f"refusing to publish on {key_expr!r}: it holds a wildcard (use keys.key(), not keys.pattern())")
    parse(key_expr)
    return key_expr


@dataclass(frozen=True)
class KeyParts:
    """A concrete key taken apart."""

    vehicle_id: str
    topic: Topic
    node_id: str | None = None


def parse(key_expr: str) -> KeyParts:
    """Take a concrete key apart (the inverse of :func:`key`).

    Raises:
        BusConfigError: Not a key of this project (wrong prefix or version, unknown topic, bad id).
    """
    head = f"{PREFIX}/"
    if not key_expr.startswith(head):
        raise BusConfigError(f"key {key_expr!r} is not under {head}")
    rest = key_expr[len(head):]
    vehicle_id, _, tail = rest.partition("/")
    check_id(vehicle_id, "vehicle_id")
    if tail in TOPICS and not TOPICS[tail].per_node:
        return KeyParts(vehicle_id, TOPICS[tail])
    topic, _, node_id = tail.rpartition("/")
    if topic in TOPICS and TOPICS[topic].per_node:
        return KeyParts(vehicle_id, TOPICS[topic], check_id(node_id, "node_id"))
    raise BusConfigError(f"key {key_expr!r} names no known topic; known: {', '.join(TOPICS)}")


def ros2_topic(key_expr: str, namespace: str = "/") -> str:
    """The ROS 2 topic name zenoh-bridge-ros2dds gives a key (the inverse of its name-to-key mapping).

    The bridge maps ROS 2 name ``/a/b`` to key ``a/b``, or, with ``namespace: "/ns"``, to ``ns/a/b``.

    Args:
        key_expr: A key of this module.
        namespace: The bridge's ``namespace`` setting (``/`` by default).

    Returns:
        The ROS 2 topic name, e.g. ``/tapearm/v1/x500/arm/joint_states``.
    """
    if namespace != "/":
        ns = namespace.strip("/")
        if not key_expr.startswith(ns + "/"):
            raise BusConfigError(f"key {key_expr!r} is outside the bridge namespace {namespace!r}")
        key_expr = key_expr[len(ns) + 1:]
    return "/" + key_expr


@dataclass(frozen=True)
class VehicleKeys:
    """The concrete keys of one vehicle, for a node that publishes and subscribes to them.

    Args:
        vehicle_id: The vehicle (checked).
    """

    vehicle_id: str

    def __post_init__(self) -> None:
        check_id(self.vehicle_id, "vehicle_id")

    @property
    def arm_joint_states(self) -> str:
        """``.../arm/joint_states``."""
        return key(ARM_JOINT_STATES, self.vehicle_id)

    @property
    def arm_wrench(self) -> str:
        """``.../arm/wrench``."""
        return key(ARM_WRENCH, self.vehicle_id)

    @property
    def arm_command(self) -> str:
        """``.../arm/command``."""
        return key(ARM_COMMAND, self.vehicle_id)

    @property
    def arm_status(self) -> str:
        """``.../arm/status``."""
        return key(ARM_STATUS, self.vehicle_id)

    @property
    def arm_actuators(self) -> str:
        """``.../arm/actuators``."""
        return key(ARM_ACTUATORS, self.vehicle_id)

    @property
    def arm_measurement(self) -> str:
        """``.../arm/measurement``."""
        return key(ARM_MEASUREMENT, self.vehicle_id)

    @property
    def vehicle_odometry(self) -> str:
        """``.../vehicle/odometry``."""
        return key(VEHICLE_ODOMETRY, self.vehicle_id)

    @property
    def vehicle_setpoint(self) -> str:
        """``.../vehicle/setpoint``."""
        return key(VEHICLE_SETPOINT, self.vehicle_id)

    @property
    def vehicle_actuators(self) -> str:
        """``.../vehicle/actuators``."""
        return key(VEHICLE_ACTUATORS, self.vehicle_id)

    @property
    def sim_clock(self) -> str:
        """``.../sim/clock``."""
        return key(SIM_CLOCK, self.vehicle_id)

    @property
    def sim_tick(self) -> str:
        """``.../sim/tick``."""
        return key(SIM_TICK, self.vehicle_id)

    @property
    def sim_ground_truth(self) -> str:
        """``.../sim/ground_truth``."""
        return key(SIM_GROUND_TRUTH, self.vehicle_id)

    def ack(self, node_id: str) -> str:
        """``.../sim/ack/<node_id>``: a node's reply to a tick."""
        return key(SIM_ACK, self.vehicle_id, node_id)

    def status(self, node_id: str) -> str:
        """``.../status/<node_id>``: a node's counters."""
        return key(NODE_STATUS, self.vehicle_id, node_id)

    def link_status(self, node_id: str) -> str:
        """``.../link_status/<node_id>``: a node's MAVLink link to the autopilot (heard, lost)."""
        return key(LINK_STATUS, self.vehicle_id, node_id)

    def alive(self, node_id: str) -> str:
        """``.../alive/<node_id>``: a node's liveliness token."""
        return key(NODE_ALIVE, self.vehicle_id, node_id)

    def all(self) -> str:
        """``tapearm/v1/<vehicle_id>/**``: every key of the vehicle (for a recorder)."""
        return pattern(vehicle_id=self.vehicle_id)
