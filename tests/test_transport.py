"""The seam's transports: every topic's codec round-trips its object exactly, the in-memory transport delivers
in order to every subscriber, and the Zenoh transport carries the same objects between two real sessions.

Exactness (``==``, floats included) is the tolerance: the in-process and the Zenoh runs must compute with
bit-identical inputs for their summaries to be equal.
"""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from aerial_tapearm import timebase
from aerial_tapearm.arm.backend import ActuatorCommand, ArmMeasurement
from aerial_tapearm.arm.commander import DriverCommand
from aerial_tapearm.arm.driver import ArmState, Gripper, Mode
from aerial_tapearm.bus import BusMessageError, keys
from aerial_tapearm.bus.codecs import CODECS
from aerial_tapearm.bus.seam import Ack, ArmCommandSample, ArmStatusSample, SetpointSample, Stamped, Tagged, TickInfo
from aerial_tapearm.bus.transport import MemoryTransport
from aerial_tapearm.control.flight import MountWrench, Setpoint
from aerial_tapearm.control.vehicle_control import VehicleSample
from aerial_tapearm.truth import GroundTruth

T = timebase.quantize_s(12.345678912)
NS = timebase.to_ns(T)


def _state() -> ArmState:
    return ArmState(t_s=T, mode=Mode.MOVE, l1_m=0.5123456789, l2_m=0.31, theta_rad=0.2, l1_rate_m_s=0.01, l2_rate_m_s=-0.02, theta_rate_rad_s=0.003,
                    tip_x_m=0.06, tip_y_m=0.81, reference_l1_m=0.52, reference_l2_m=0.3, reference_theta_rad=0.21, cable_left_m=0.8,
                    cable_right_m=0.82, cable_left_tension_n=3.5, cable_right_tension_n=1.0, gripper=Gripper.HOLDING,
                    faults=frozenset({"command_stale"}), arrived=False, last_refusal_code="hinge_limit", last_refusal="theta = 61 deg is beyond ...")


SAMPLES = {
    keys.SIM_TICK: TickInfo.at(42, T, 0.01, ("arm", "mission"), False, 0.01),
    keys.VEHICLE_ODOMETRY: Stamped(NS, VehicleSample((1.0, -2.0, 3.1), (0.1, 0.2, -0.3), (0.9998, 0.01, -0.02, 0.003), (0.01, 0.02, 0.03))),
    keys.ARM_WRENCH: Stamped(NS, MountWrench(np.array([0.1, -0.2, -9.3]), np.array([0.01, 0.02, -0.003]))),
    keys.SIM_CLOCK: Stamped(NS, None),
    keys.ARM_MEASUREMENT: Tagged(42, T, ArmMeasurement(t_s=T, l1_m=0.5, l2_m=0.3, theta_rad=0.1, l1_rate_m_s=0.01, cable_left_m=0.8, cable_right_m=0.81,
                                                        cable_left_tension_n=2.0, gripper_closed=True, gripper_holding=True, faults=frozenset({"slip"}))),
    keys.SIM_GROUND_TRUTH: Tagged(42, T, GroundTruth(False, True, (0.1, 0.2, 0.05), (0.1, 0.2, 0.1), True, 0.3, 2, (0.0, 0.0, 3.0), (1.0, 0.0, 0.0, 0.0), 1,
                                                      tape_contact_force_n=1.1, tape_contact_station_m=0.48, tape_contact_deflection_m=-0.012,
                                                      tape_contact_statics_n=1.05)),
    keys.ARM_ACTUATORS: Tagged(42, T, ActuatorCommand(0.1, -0.05, 0.8, 0.81, True, 0.01, 0.0, -0.002, 0.003)),
    keys.ARM_COMMAND: ArmCommandSample(42, T, 1, 2, DriverCommand.task(0.12, 1.5, theta_rad=0.3)),
    keys.SIM_ACK: Ack(42, T, "mission", 0.00025),
    keys.ARM_STATUS: ArmStatusSample(42, _state(), 10, 1, 41),
    keys.VEHICLE_ACTUATORS: Tagged(42, T, (5.1, 5.2, 5.3, 5.4)),
}


def _equal(a: object, b: object) -> bool:
    if isinstance(a, SetpointSample):
        return (a.tick, a.t_s, a.motors_enabled) == (b.tick, b.t_s, b.motors_enabled) and all(  # type: ignore[attr-defined]
            np.array_equal(getattr(a.setpoint, f), getattr(b.setpoint, f)) for f in ("position_world_m", "velocity_world_m_s", "accel_world_m_s2")
        ) and a.setpoint.yaw_rad == b.setpoint.yaw_rad  # type: ignore[attr-defined]
    if isinstance(a, Stamped) and isinstance(a.value, MountWrench):
        return a.stamp_ns == b.stamp_ns and np.array_equal(a.value.force_body_n, b.value.force_body_n) and np.array_equal(  # type: ignore[attr-defined]
            a.value.torque_body_nm, b.value.torque_body_nm)  # type: ignore[attr-defined]
    return a == b


@pytest.mark.parametrize("topic", sorted(SAMPLES))
def test_every_seam_codec_round_trips_exactly(topic: str) -> None:
    c = CODECS[topic]
    obj = SAMPLES[topic]
    back = c.decode(c.encode(obj), None)
    assert _equal(back, obj), (back, obj)


def test_setpoint_round_trips_exactly() -> None:
    obj = SetpointSample(7, T, Setpoint(np.array([1.0, 2.0, 3.0]), 0.5, np.array([0.1, 0.0, -0.2]), np.array([0.0, 0.01, 0.0])), True)
    c = CODECS[keys.VEHICLE_SETPOINT]
    assert _equal(c.decode(c.encode(obj), None), obj)


def test_joint_states_carry_the_arm_state_for_ros_tools() -> None:
    msg = CODECS[keys.ARM_JOINT_STATES].decode(CODECS[keys.ARM_JOINT_STATES].encode(SAMPLES[keys.ARM_STATUS]), None)
    assert list(msg.name) == ["l1", "l2", "theta", "gripper"] and msg.position[0] == _state().l1_m


def test_every_seam_topic_has_a_codec_and_a_sample() -> None:
    assert set(CODECS) - {keys.VEHICLE_SETPOINT, keys.ARM_JOINT_STATES} == set(SAMPLES)


def test_a_bad_payload_is_refused_by_the_codec() -> None:
    with pytest.raises(BusMessageError):
        CODECS[keys.ARM_STATUS].decode(b"\x00\x01\x00\x00garbage", None)


def test_memory_transport_delivers_in_order_to_every_subscriber() -> None:
    tr = MemoryTransport("t")
    got_a: list = []
    got_b: list = []
    tr.subscribe(keys.SIM_ACK, got_a.append)  # every node
    tr.subscribe(keys.SIM_ACK, got_b.append, node_id="arm")  # one node
    pub_arm, pub_mission = tr.publisher(keys.SIM_ACK, "arm"), tr.publisher(keys.SIM_ACK, "mission")
    pub_arm(Ack(1, 0.0, "arm"))
    pub_mission(Ack(1, 0.0, "mission"))
    pub_arm(Ack(2, 0.01, "arm"))
    assert [(a.node_id, a.tick) for a in got_a] == [("arm", 1), ("mission", 1), ("arm", 2)]
    assert [a.tick for a in got_b] == [1, 2]
    seen: list = []
    tr.declare_alive("arm")
    tr.watch_alive(lambda n, alive: seen.append((n, alive)))
    assert seen == [("arm", True)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_zenoh_transport_carries_the_same_objects_between_two_sessions() -> None:
    """Two real sessions on loopback (scouting off, explicit endpoints): what one publishes the other receives, equal."""
    from aerial_tapearm.bus.session import open_session
    from aerial_tapearm.bus.zenoh_transport import ZenohTransport

    ep = f"tcp/127.0.0.1:{_free_port()}"
    a = ZenohTransport(open_session(listen=[ep], connect=[]), "zt", close_session=True)
    b = ZenohTransport(open_session(listen=[], connect=[ep]), "zt", close_session=True)
    try:
        got: dict[str, list] = {t: [] for t in SAMPLES}
        for t in SAMPLES:
            b.subscribe(t, got[t].append)
        alive: list = []
        b.watch_alive(lambda n, up: alive.append((n, up)))
        pubs = {t: a.publisher(t, "mission" if keys.TOPICS[t].per_node else None) for t in SAMPLES}
        time.sleep(0.5)  # the subscriptions propagate to the other session
        a.declare_alive("arm")
        for t, obj in SAMPLES.items():
            pubs[t](obj)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and not (all(got.values()) and alive):
            time.sleep(0.02)
        for t, obj in SAMPLES.items():
            assert got[t] and _equal(got[t][0], obj), (t, got[t])
        assert ("arm", True) in alive
    finally:
        a.close()
        b.close()
    assert math.isfinite(T)
