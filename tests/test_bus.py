"""The bus on real Zenoh sessions (loopback, multicast scouting off, explicit tcp/127.0.0.1 endpoints on free ports).

Round trips of every key through a publisher in one session and a guarded subscriber in another; an
independent CDR decoder (pycdr2) against rosbags' bytes; malformed payloads counted and dropped; one-line
errors for bad ids and configuration files; liveliness; no wildcard in a built key.
"""

# No "from __future__ import annotations": pycdr2 reads the IdlStruct annotations as live types.
import json
import logging
import math
import re
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import zenoh
from _pycdr2_types import PHeader, PJointState, POdometry, PTime, PWrenchStamped
from rosbags.typesys import Stores, get_typestore

from aerial_tapearm.arm.backend import ActuatorCommand, ArmMeasurement
from aerial_tapearm.arm.driver import ArmState, Gripper, Mode
from aerial_tapearm.bus import BusConfigError, BusMessageError, keys
from aerial_tapearm.bus import messages as m
from aerial_tapearm.bus.guard import GuardedSubscriber, node_status_msg
from aerial_tapearm.bus.session import (
    alive_nodes,
    declare_alive,
    declare_publisher,
    load_config,
    open_session,
    watch_alive,
)
from aerial_tapearm.control.flight import MountWrench, Setpoint, VehicleState
from aerial_tapearm.truth import GroundTruth

ROOT = Path(__file__).resolve().parents[1]
VID = "x500"
WAIT_S = 5.0  # longest wait for anything to arrive on loopback (they take milliseconds)


# ----------------------------------------------------------------------------- fixtures
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(predicate, timeout_s: float = WAIT_S, period_s: float = 0.005) -> float:
    """Poll until true; return the seconds it took; fail after the timeout."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(period_s)
    return time.monotonic() - t0


@pytest.fixture()
def two_sessions() -> Iterator[tuple[zenoh.Session, zenoh.Session, str]]:
    """A hub peer listening on a free port and a second peer connected to it (the default loopback-peer file)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    hub = open_session(listen=[endpoint], connect=[])
    other = open_session(connect=[endpoint])
    wait_for(lambda: len(other.info.peers_zid()) >= 1)
    yield hub, other, endpoint
    other.close()
    hub.close()


def matched(pub: zenoh.Publisher) -> None:
    wait_for(lambda: pub.matching_status.matching)


# ----------------------------------------------------------------------------- samples of every topic
def arm_state() -> ArmState:
    return ArmState(t_s=12.345678901, mode=Mode.MOVE, l1_m=0.31, l2_m=0.42, theta_rad=-0.35, l1_rate_m_s=0.01,
                    l2_rate_m_s=-0.02, theta_rate_rad_s=0.05, tip_x_m=-0.12, tip_y_m=0.7, reference_l1_m=0.311,
                    reference_l2_m=0.421, reference_theta_rad=-0.351, cable_left_m=0.9, cable_right_m=0.95,
                    cable_left_tension_n=3.5, cable_right_tension_n=0.5, gripper=Gripper.HOLDING,
                    faults=frozenset({"cable_overtension", "command_stale"}), arrived=False)


def vehicle_state() -> VehicleState:
    q = np.array([math.cos(0.3), 0.1, -0.05, math.sin(0.3)])
    return VehicleState.of([1.0, -2.0, 3.5], [0.4, -0.3, 0.2], q, [0.01, -0.02, 0.3])


def samples() -> dict[str, tuple[str, object]]:
    """topic -> (key, message) for every key a node publishes on."""
    t = 12.345678901
    js, status = m.arm_state_to_msgs(arm_state(), tick=7, commands_received=5, commands_refused=1, updates=1234)
    meas = ArmMeasurement(t_s=t, l1_m=0.3, l2_m=0.4, theta_rad=0.2, l1_rate_m_s=0.01, cable_left_m=0.8,
                          cable_right_m=0.81, cable_left_tension_n=2.0, gripper_closed=True, gripper_holding=True,
                          faults=frozenset({"link_lost"}))
    act = ActuatorCommand(q1_m=0.05, q2_m=-0.01, cable_left_m=0.8, cable_right_m=0.82, gripper_closed=True, q1_rate_m_s=0.02)
    sp = Setpoint(np.array([1.0, 2.0, 3.0]), 0.5, np.array([0.1, 0.0, -0.1]), np.array([0.0, 0.2, 0.0]))
    k = keys.VehicleKeys(VID)
    return {
        keys.ARM_JOINT_STATES: (k.arm_joint_states, js),
        keys.ARM_STATUS: (k.arm_status, status),
        keys.ARM_WRENCH: (k.arm_wrench, m.wrench_msg(t, MountWrench(np.array([0.1, -0.2, -9.5]), np.array([0.01, 0.3, -0.02])))),
        keys.ARM_COMMAND: (k.arm_command, m.arm_command_to_msg(m.DriverCommand.task(0.1, 0.6, theta_rad=0.25), t, tick=7)),
        keys.ARM_ACTUATORS: (k.arm_actuators, m.actuator_command_to_msg(act, t, tick=7)),
        keys.ARM_MEASUREMENT: (k.arm_measurement, m.arm_measurement_to_msg(meas, tick=7)),
        keys.VEHICLE_ODOMETRY: (k.vehicle_odometry, m.odometry_msg(t, vehicle_state())),
        keys.VEHICLE_SETPOINT: (k.vehicle_setpoint, m.setpoint_to_msg(t, sp, tick=7)),
        keys.VEHICLE_ACTUATORS: (k.vehicle_actuators, m.rotor_command_msg(t, [4.1, 4.2, 4.3, 4.4], tick=7)),
        keys.SIM_CLOCK: (k.sim_clock, m.clock_msg(t)),
        keys.SIM_TICK: (k.sim_tick, m.tick_msg(7, t, 0.002, ["vehicle", "arm"], control_dt_s=0.01)),
        keys.SIM_GROUND_TRUTH: (k.sim_ground_truth, m.ground_truth_to_msg(t, GroundTruth(
            vehicle_on_ground=False, has_payload=True, payload_position_world_m=(0.12, 0.0, 0.03), payload_grasp_point_world_m=(0.12, 0.0, 0.05),
            payload_held=True, arm_lowest_z_m=0.04, arm_ground_contacts=2, arm_base_position_world_m=(0.0, 0.0, 1.1),
            arm_base_quat_wxyz=(1.0, 0.0, 0.0, 0.0), tape_contact_force_n=1.1, tape_contact_station_m=0.48, tape_contact_deflection_m=-0.012,
            tape_contact_statics_n=1.05), tick=7)),
        keys.SIM_ACK: (k.ack("arm"), m.ack_msg(7, t, "arm", compute_s=0.0004)),
        keys.NODE_STATUS: (k.status("arm"), node_status_msg("arm", t, [], tick=7)),
        keys.LINK_STATUS: (k.link_status("mavlink"), m.link_status_msg(t, "mavlink", "autopilot", "udpin:127.0.0.1:14030", connected=False,
                                                                      heartbeat_age_s=3.5, timeout_s=3.0, system_id=1, heartbeats=41, losses=1)),
    }


def test_every_topic_has_a_sample() -> None:
    assert set(samples()) == {name for name, t in keys.TOPICS.items() if t.msgtype}


# ----------------------------------------------------------------------------- round trips
def test_round_trip_every_message_type(two_sessions) -> None:
    """Every key: publisher in one session, guarded subscriber in the other; the bytes arrive unchanged
    (exact), decode to a message that re-encodes to the same bytes (exact), and convert back to the
    project's dataclass within 1 ns on times and 1e-12 on rotated velocities."""
    hub, other, _ = two_sessions
    got: dict[str, object] = {}
    done = threading.Event()
    table = samples()

    def handler(key: str, msg: object) -> None:
        got[key] = msg
        if len(got) == len(table):
            done.set()

    guard = GuardedSubscriber(other, keys.pattern(vehicle_id=VID), handler)
    payloads = {}
    for key, msg in table.values():
        pub = declare_publisher(hub, key)
        matched(pub)
        payloads[key] = m.encode(key, msg)
        pub.put(payloads[key])
    assert done.wait(WAIT_S), f"missing: {sorted(set(payloads) - set(got))}"
    assert guard.total().dropped == 0
    for key, payload in payloads.items():
        assert m.encode(key, got[key]) == payload, key

    k = keys.VehicleKeys(VID)
    back, ref_state = m.arm_state_from_msgs(got[k.arm_joint_states], got[k.arm_status]), arm_state()
    assert abs(back.t_s - ref_state.t_s) <= 1e-9 and replace(back, t_s=ref_state.t_s) == ref_state
    t_s, w = m.wrench_from_msg(got[k.arm_wrench])
    assert abs(t_s - 12.345678901) <= 1e-9 and w.force_body_n.tolist() == [0.1, -0.2, -9.5] and w.torque_body_nm.tolist() == [0.01, 0.3, -0.02]
    t_s, vs = m.odometry_from_msg(got[k.vehicle_odometry])
    ref = vehicle_state()
    assert np.allclose(vs.position_world_m, ref.position_world_m, atol=0, rtol=0)
    assert np.allclose(vs.velocity_world_m_s, ref.velocity_world_m_s, atol=1e-12, rtol=0)
    assert np.allclose(vs.quat_wxyz, ref.quat_wxyz, atol=1e-15, rtol=0)
    assert np.allclose(vs.rates_body_rad_s, ref.rates_body_rad_s, atol=0, rtol=0)
    tick, cmd = m.arm_command_from_msg(got[k.arm_command])
    assert tick == 7 and cmd == m.DriverCommand.task(0.1, 0.6, theta_rad=0.25)
    tick, act = m.actuator_command_from_msg(got[k.arm_actuators])
    assert tick == 7 and act == ActuatorCommand(q1_m=0.05, q2_m=-0.01, cable_left_m=0.8, cable_right_m=0.82, gripper_closed=True, q1_rate_m_s=0.02)
    tick, meas = m.arm_measurement_from_msg(got[k.arm_measurement])
    assert tick == 7 and meas.faults == {"link_lost"} and meas.gripper_holding and abs(meas.t_s - 12.345678901) <= 1e-9
    _, sp = m.setpoint_from_msg(got[k.vehicle_setpoint])
    assert sp.position_world_m.tolist() == [1.0, 2.0, 3.0] and sp.yaw_rad == 0.5
    assert got[k.sim_tick].awaited == ["vehicle", "arm"] and got[k.sim_tick].dt_s == 0.002 and got[k.sim_tick].control_dt_s == 0.01
    tick, truth = m.ground_truth_from_msg(got[k.sim_ground_truth])
    assert tick == 7 and truth.payload_held and truth.arm_ground_contacts == 2 and truth.payload_grasp_point_world_m == (0.12, 0.0, 0.05)
    assert got[k.ack("arm")].node_id == "arm" and got[k.ack("arm")].tick == 7
    guard.close()


def test_driver_command_modes_round_trip() -> None:
    """Every mode of arm/command survives encode/decode exactly (no sessions)."""
    commands = [m.DriverCommand.joint(0.3, 0.4, 0.1, duration_s=2.0), m.DriverCommand.joint(0.3, 0.4, 0.1),
                m.DriverCommand.task(0.1, 0.5), m.DriverCommand.task(0.1, 0.5, l1_m=0.3),
                m.DriverCommand.rates(0.01, -0.02, 0.1)] + [m.DriverCommand.simple(s) for s in ("grab", "release", "stow", "hold", "keepalive")]
    for cmd in commands:
        tick, back = m.arm_command_from_msg(m.decode(keys.ARM_COMMAND, m.encode(keys.ARM_COMMAND, m.arm_command_to_msg(cmd, 1.0, 3))))
        assert (tick, back) == (3, cmd)



def test_independent_decoder_reads_rosbags_bytes() -> None:
    """pycdr2 (CycloneDDS's IDL/CDR layer) decodes the bytes rosbags produced: every value bit-exact."""
    js = PJointState.deserialize(m.encode_joint_states(3.000000007, 0.3, 0.45, -0.2, 1.0, 0.01, -0.02, 0.03))
    assert (js.header.stamp.sec, js.header.stamp.nanosec, js.header.frame_id) == (3, 7, "arm_plane")
    assert js.name == ["l1", "l2", "theta", "gripper"]
    assert js.position == [0.3, 0.45, -0.2, 1.0] and js.velocity == [0.01, -0.02, 0.03, 0.0] and js.effort == []

    wr = PWrenchStamped.deserialize(m.encode_wrench(0.5, [0.1, -0.2, -9.5], [0.01, 0.3, -0.02]))
    assert (wr.header.stamp.sec, wr.header.stamp.nanosec, wr.header.frame_id) == (0, 500_000_000, "arm_mount")
    assert (wr.wrench.force.x, wr.wrench.force.y, wr.wrench.force.z) == (0.1, -0.2, -9.5)
    assert (wr.wrench.torque.x, wr.wrench.torque.y, wr.wrench.torque.z) == (0.01, 0.3, -0.02)

    vs = vehicle_state()
    od = POdometry.deserialize(m.encode_odometry(12.25, vs))
    assert (od.header.frame_id, od.child_frame_id) == ("world", "base_link")
    p, q = od.pose.pose.position, od.pose.pose.orientation
    assert [p.x, p.y, p.z] == vs.position_world_m.tolist()
    assert [q.w, q.x, q.y, q.z] == vs.quat_wxyz.tolist()  # ROS order (x, y, z, w) on the wire
    tw = od.twist.twist
    assert [tw.angular.x, tw.angular.y, tw.angular.z] == vs.rates_body_rad_s.tolist()
    from aerial_tapearm.frames import quat_to_matrix

    v_body = quat_to_matrix(vs.quat_wxyz).T @ vs.velocity_world_m_s
    assert np.allclose([tw.linear.x, tw.linear.y, tw.linear.z], v_body, atol=1e-15, rtol=0)
    assert list(od.pose.covariance) == [0.0] * 36


def test_rosbags_reads_independent_bytes() -> None:
    """The other way: bytes pycdr2 wrote decode through messages.decode, with the key's checks."""
    src = PJointState(PHeader(PTime(4, 2), "arm_plane"), ["l1", "l2", "theta", "gripper"], [0.1, 0.2, 0.3, 0.0], [], [])
    msg = m.decode(keys.key(keys.ARM_JOINT_STATES, VID), src.serialize())
    assert msg.position.tolist() == [0.1, 0.2, 0.3, 0.0] and m.from_time(msg.header.stamp) == 4.000000002


def test_standard_types_same_bytes_in_humble_and_jazzy() -> None:
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    for topic, (key, msg) in samples().items():
        t = keys.TOPICS[topic].msgtype
        if t.startswith("tapearm_msgs/"):
            continue
        assert bytes(jazzy.serialize_cdr(jazzy.deserialize_cdr(m.encode(key, msg), t), t)) == m.encode(key, msg), t


# ----------------------------------------------------------------------------- bad payloads
def nan_joint_states() -> bytes:
    return PJointState(PHeader(PTime(1, 0), "arm_plane"), ["l1", "l2", "theta", "gripper"], [0.1, float("nan"), 0.3, 0.0], [], []).serialize()


def test_decode_errors_name_key_and_reason() -> None:
    key = keys.key(keys.ARM_JOINT_STATES, VID)
    good = m.encode_joint_states(1.0, 0.3, 0.4, 0.1, 0.0)
    wrench = m.encode_wrench(1.0, [0, 0, 1], [0, 0, 0])
    cases = {
        "truncated": (good[:-6], "malformed"),
        "trailing bytes": (good + b"\x00" * 8, "malformed"),
        "empty": (b"", "malformed"),
        "bad encapsulation": (b"\x07\x07\x00\x00" + good[4:], "malformed"),
        "NaN": (nan_joint_states(), "non_finite"),
        "another type": (wrench, None),  # undecodable or refused by content: both are drops
    }
    for name, (payload, kind) in cases.items():
        with pytest.raises(BusMessageError) as err:
            m.decode(key, payload)
        assert key in str(err.value) and "\n" not in str(err.value), name
        if kind:
            assert err.value.kind == kind, (name, err.value)
    with pytest.raises(BusMessageError, match="wrong_type|payload is geometry_msgs") as err:
        m.decode(key, good, schema="geometry_msgs/msg/WrenchStamped")
    assert err.value.kind == "wrong_type"
    with pytest.raises(BusMessageError) as err:
        m.decode(keys.key(keys.ARM_WRENCH, VID), m.encode(keys.ARM_WRENCH, m.wrench_msg(0.0, MountWrench.zero())).replace(b"arm_mount", b"base_lnk\x00"))
    assert err.value.kind == "wrong_type" and "frame_id" in err.value.reason
    with pytest.raises(BusMessageError) as err:
        m.encode_wrench(0.0, [float("inf"), 0, 0], [0, 0, 0])
    assert err.value.kind == "non_finite" and "wrench.force.x" in str(err.value)


def test_malformed_payloads_counted_and_dropped(two_sessions, caplog) -> None:
    """Bad samples are counted per key and kind, logged once per key within the interval, dropped; a
    handler that raises is counted; the subscriber keeps delivering good samples afterwards."""
    hub, other, _ = two_sessions
    key = keys.key(keys.ARM_JOINT_STATES, VID)
    accepted: list[float] = []

    def handler(_key: str, msg) -> None:
        if msg.position[0] < 0:
            raise RuntimeError("handler bug")
        accepted.append(float(msg.position[0]))

    guard = GuardedSubscriber(other, keys.pattern(vehicle_id=VID), handler, log_interval_s=60.0)
    pub = declare_publisher(hub, key)
    matched(pub)
    good = m.encode_joint_states(1.0, 0.3, 0.4, 0.1, 0.0)
    caplog.set_level(logging.WARNING, logger="aerial_tapearm.bus.guard")
    pub.put(good)
    for _ in range(5):
        pub.put(good[:-6])                                   # truncated
    pub.put(good + b"\x00" * 8)                              # trailing bytes
    pub.put(nan_joint_states())                              # NaN
    pub.put(good, encoding=zenoh.Encoding("application/cdr;geometry_msgs/msg/WrenchStamped"))  # schema of another type
    pub.put(good, encoding=zenoh.Encoding("application/json"))                                 # not CDR
    pub.put(m.encode_joint_states(1.0, -0.3, 0.4, 0.1, 0.0))  # the handler raises
    hub.put(keys.key(keys.ARM_WRENCH, VID), b"\x00\x01\x00\x00")  # another key, truncated
    pub.put(m.encode_joint_states(2.0, 0.5, 0.4, 0.1, 0.0))  # still delivered
    wait_for(lambda: guard.total().received >= 13)
    wait_for(lambda: len(accepted) >= 2)
    c = guard.counters()[key]
    assert (c.received, c.accepted, c.malformed, c.non_finite, c.wrong_type, c.callback_errors) == (12, 3, 6, 1, 2, 1)
    assert guard.counters()[keys.key(keys.ARM_WRENCH, VID)].malformed == 1
    assert accepted == [0.3, 0.5]
    logged = [r for r in caplog.records if r.name == "aerial_tapearm.bus.guard"]
    per_key = {k: sum(k in r.getMessage() for r in logged) for k in (key, keys.key(keys.ARM_WRENCH, VID))}
    assert per_key == {key: 1, keys.key(keys.ARM_WRENCH, VID): 1}, [r.getMessage() for r in logged]
    status = m.decode(keys.NODE_STATUS, m.encode(keys.NODE_STATUS, node_status_msg("arm", 1.0, [guard])))
    row = status.keys.index(key)
    assert (status.received[row], status.malformed[row], status.non_finite[row], status.wrong_type[row]) == (12, 6, 1, 2)
    guard.close()


# ----------------------------------------------------------------------------- ids, keys, configuration
@pytest.mark.parametrize("bad", ["", "x/500", "x*", "$x", "x#1", "x?", "x 500", "5x", "x-500", "x.500", "a" * 64, "**"])
def test_bad_ids_give_one_line_errors(bad: str) -> None:
    with pytest.raises(BusConfigError) as err:
        keys.key(keys.ARM_STATUS, bad)
    text = str(err.value)
    assert "\n" not in text and repr(bad) in text and "A-Z a-z 0-9 _" in text
    with pytest.raises(BusConfigError, match="node_id"):
        keys.key(keys.SIM_ACK, VID, bad)


def test_keys_have_no_wildcard_unless_asked() -> None:
    for vid in ("x500", "X", "drone_2"):
        vk = keys.VehicleKeys(vid)
        for name, topic in keys.TOPICS.items():
            k = keys.key(name, vid, "arm" if topic.per_node else None)
            assert not keys.is_wildcard(k) and k.startswith(f"tapearm/v1/{vid}/")
            assert keys.check_publishable(k) == k if topic.msgtype else True
            parts = keys.parse(k)
            assert (parts.vehicle_id, parts.topic.name, parts.node_id) == (vid, name, "arm" if topic.per_node else None)
        for attr in ("arm_joint_states", "arm_wrench", "arm_command", "arm_status", "arm_actuators", "arm_measurement",
                     "vehicle_odometry", "vehicle_setpoint", "vehicle_actuators", "sim_clock", "sim_tick"):
            assert not keys.is_wildcard(getattr(vk, attr))
    assert keys.pattern(keys.SIM_ACK, VID) == "tapearm/v1/x500/sim/ack/*"
    assert keys.pattern(keys.ARM_STATUS) == "tapearm/v1/*/arm/status"
    assert keys.pattern(vehicle_id=VID) == "tapearm/v1/x500/**"
    for wild in (keys.pattern(keys.SIM_ACK, VID), keys.pattern(vehicle_id=VID), "tapearm/v1/x500/arm/$*"):
        with pytest.raises(BusConfigError, match="wildcard"):
            keys.check_publishable(wild)
    with pytest.raises(BusConfigError):
        keys.key(keys.SIM_ACK, VID)  # per-node key without a node
    with pytest.raises(BusConfigError):
        keys.key("arm/state", VID)  # unknown topic
    assert keys.ros2_topic(keys.key(keys.ARM_JOINT_STATES, VID)) == "/tapearm/v1/x500/arm/joint_states"
    assert keys.ros2_topic("bot1/tapearm/v1/x500/arm/wrench", namespace="/bot1") == "/tapearm/v1/x500/arm/wrench"


def test_publisher_refuses_wildcards(two_sessions) -> None:
    hub, _, _ = two_sessions
    with pytest.raises(BusConfigError, match="wildcard"):
        declare_publisher(hub, keys.pattern(keys.SIM_ACK, VID))
    with pytest.raises(BusConfigError, match="liveliness"):
        declare_publisher(hub, keys.key(keys.NODE_ALIVE, VID, "arm"))


def test_bad_config_files_give_one_line_errors(tmp_path: Path) -> None:
    broken = tmp_path / "broken.json5"
    broken.write_text('{ mode: "peer", ')
    typo = tmp_path / "typo.json5"
    typo.write_text('{ mode: "peer", scouting: { multicast: { enabld: false } } }')
    cases = [
        (lambda: load_config(broken), str(broken)),
        (lambda: load_config(typo), "enabld"),
        (lambda: load_config(tmp_path / "missing.json5"), "missing.json5"),
        (lambda: load_config("no-such-config"), "loopback-peer"),
        (lambda: load_config(mode="server"), "server"),
        (lambda: load_config(connect=["127.0.0.1:7447"]), "127.0.0.1:7447"),
        (lambda: load_config(listen="tcp/127.0.0.1:7447"), "list"),
    ]
    for make, needle in cases:
        with pytest.raises(BusConfigError) as err:
            make()
        text = str(err.value)
        assert "\n" not in text and needle in text and ".rs:" not in text, text


def test_endpoint_that_cannot_be_bound(two_sessions) -> None:
    _, _, endpoint = two_sessions
    with pytest.raises(BusConfigError) as err:
        open_session(listen=[endpoint], connect=[])
    text = str(err.value)
    assert "\n" not in text and "loopback-peer.json5" in text and endpoint in text and "in use" in text.lower()


def test_shipped_configs_load() -> None:
    for name in ("loopback-peer", "router", "client-userpass", "client-tls"):
        cfg, path = load_config(name)
        assert path.name == f"{name}.json5"
        assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False


# ----------------------------------------------------------------------------- liveliness
LIVELINESS_LIMIT_S = 2.0  # a session closed cleanly withdraws its token at once; this is the allowance


def test_liveliness_token_disappears_when_its_session_closes(two_sessions) -> None:
    hub, _, endpoint = two_sessions
    node = open_session(connect=[endpoint])
    wait_for(lambda: len(node.info.peers_zid()) >= 1)
    changes: list[tuple[str, bool, float]] = []
    watcher = watch_alive(hub, VID, lambda n, alive: changes.append((n, alive, time.monotonic())))
    token = declare_alive(node, VID, "arm")
    wait_for(lambda: "arm" in alive_nodes(hub, VID, timeout_s=0.5))
    wait_for(lambda: ("arm", True) in [(n, a) for n, a, _ in changes])
    t_close = time.monotonic()
    node.close()
    gone_s = wait_for(lambda: "arm" not in alive_nodes(hub, VID, timeout_s=0.2), timeout_s=LIVELINESS_LIMIT_S)
    wait_for(lambda: ("arm", False) in [(n, a) for n, a, _ in changes], timeout_s=LIVELINESS_LIMIT_S)
    seen_s = next(t for n, a, t in changes if n == "arm" and not a) - t_close
    print(f"liveliness: token gone from a query after {gone_s * 1e3:.1f} ms, from the watcher after {seen_s * 1e3:.1f} ms (limit {LIVELINESS_LIMIT_S} s)")
    assert seen_s < LIVELINESS_LIMIT_S
    del token
    watcher.undeclare()


# ----------------------------------------------------------------------------- package data and docs
def test_project_messages_ship_as_a_ros2_package() -> None:
    files = m.project_msg_files()
    assert len(files) == 11
    cmake = (ROOT / "aerial_tapearm/bus/ros2/tapearm_msgs/CMakeLists.txt").read_text()
    for name in files:
        assert f'"msg/{name.rsplit("/", 1)[1]}.msg"' in cmake, name
    assert "<name>tapearm_msgs</name>" in (ROOT / "aerial_tapearm/bus/ros2/tapearm_msgs/package.xml").read_text()
    for topic in keys.TOPICS.values():
        if topic.msgtype:
            m.msg_class(topic.msgtype)


def test_docs_key_table_lists_every_key() -> None:
    doc = (ROOT / "docs/bus.md").read_text()
    for name, topic in keys.TOPICS.items():
        template = f"tapearm/v1/<vehicle_id>/{name}" + ("/<node_id>" if topic.per_node else "")
        assert f"`{template}`" in doc, template
        if topic.msgtype:
            assert topic.msgtype in doc, topic.msgtype
    assert re.search(r"zenoh-bridge-ros2dds", doc)


def test_docs_key_table_gives_each_keys_qos() -> None:
    """The QoS column of docs/bus.md's key table is the QoS each key is published with (keys.TOPICS)."""
    rows = {line.split(" | ")[0].split("/<vehicle_id>/")[1].rstrip("`").removesuffix("/<node_id>"): line.split(" | ")
            for line in (ROOT / "docs/bus.md").read_text().splitlines() if line.startswith("| `tapearm/v1/<vehicle_id>/")}
    for name, topic in keys.TOPICS.items():
        want = topic.qos.describe() if topic.msgtype else "liveliness"  # a token carries no samples
        assert rows[name][3] == want, (name, rows[name][3], want)


# ----------------------------------------------------------------------------- the hot path
def test_hot_path_encoders_give_the_reference_bytes_and_values_back() -> None:
    """The fast encoders give exactly the bytes of ``encode`` of the message objects, and the fast decoders give
    back exactly the values (floats bit for bit), with the same refusals."""
    from aerial_tapearm.control.vehicle_control import VehicleSample

    t = 12.345678901
    sample = VehicleSample((1.0, -2.5, 3.25), (0.1, -0.2, 1e-300), (0.9998, 0.01, -0.0175, 0.003), (0.5, -0.0, 2.0))
    b = m.encode_odometry_sample(t, sample)
    assert b == m.encode(keys.VEHICLE_ODOMETRY, m.odometry_of_sample(t, sample))
    ns, back = m.decode_odometry_sample(b)
    assert back == sample and ns == m.timebase.to_ns(t)
    assert m.sample_of_odometry(m.decode(keys.VEHICLE_ODOMETRY, b))[1] == sample
    w = MountWrench(np.array([0.1, -0.2, -9.5]), np.array([0.01, 0.3, -0.02]))
    b = m.encode_wrench_fast(t, w)
    assert b == m.encode(keys.ARM_WRENCH, m.wrench_msg(t, w))
    _, wb = m.decode_wrench_fast(b)
    assert wb.force_body_n.tolist() == [0.1, -0.2, -9.5] and wb.torque_body_nm.tolist() == [0.01, 0.3, -0.02]
    b = m.encode_tick_fast(7, t, 0.002, ("vehicle", "arm"), control_dt_s=0.01)
    assert b == m.encode(keys.SIM_TICK, m.tick_msg(7, t, 0.002, ["vehicle", "arm"], control_dt_s=0.01))
    info = m.decode_tick_fast(b)
    assert (info.tick, info.dt_s, info.control_dt_s, info.awaited, info.realtime) == (7, 0.002, 0.01, ("vehicle", "arm"), False)
    assert info.t_s == m.from_time(m.to_time(t))
    b = m.encode_ack_fast(7, t, "arm", 0.0004)
    assert b == m.encode(keys.SIM_ACK, m.ack_msg(7, t, "arm", 0.0004)) and m.decode_ack_fast(b) == (7, "arm")
    b = m.encode_rotors_fast(t, (4.1, 4.2, 4.3, 4.4), 7)
    assert b == m.encode(keys.VEHICLE_ACTUATORS, m.rotor_command_msg(t, [4.1, 4.2, 4.3, 4.4], tick=7))
    assert m.decode_rotors_fast(b)[::2] == (7, (4.1, 4.2, 4.3, 4.4))
    meas = ArmMeasurement(t_s=t, l1_m=0.3, l2_m=0.4, theta_rad=-0.2, l1_rate_m_s=0.01, cable_left_m=0.8, cable_right_m=0.81,
                          cable_left_tension_n=2.0, gripper_closed=True, gripper_holding=False, faults=frozenset({"link_lost", "b"}))
    assert m.encode_measurement_fast(meas, 7) == m.encode(keys.ARM_MEASUREMENT, m.arm_measurement_to_msg(meas, 7))
    assert m.arm_measurement_from_msg(m.decode(keys.ARM_MEASUREMENT, m.encode_measurement_fast(meas, 7)))[1] == replace(meas, t_s=m.from_time(m.to_time(t)))
    for truth in (samples()[keys.SIM_GROUND_TRUTH][1], m.ground_truth_to_msg(t, GroundTruth(True, False, (math.nan,) * 3, (math.nan,) * 3, False, 0.5, 0, (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)), 3)):
        tick, gt = m.ground_truth_from_msg(truth)
        assert m.encode_ground_truth_fast(m.from_time(truth.header.stamp), gt, tick) == m.encode(keys.SIM_GROUND_TRUTH, truth)
    assert m.encode_clock_fast(t) == m.encode_clock(t)
    for gripper in Gripper:
        state = replace(arm_state(), t_s=t, gripper=gripper)
        assert m.encode_joint_states_fast(state) == m.encode(keys.ARM_JOINT_STATES, m.arm_state_to_msgs(state)[0])
    act = ActuatorCommand(q1_m=0.05, q2_m=-0.01, cable_left_m=0.8, cable_right_m=0.82, gripper_closed=True, q1_rate_m_s=0.02)
    b = m.encode_actuators_fast(act, t, 7)
    assert b == m.encode(keys.ARM_ACTUATORS, m.actuator_command_to_msg(act, t, 7)) and m.decode_actuators_fast(b) == (7, act)
    for cmd in (m.DriverCommand.joint(0.3, 0.4, 0.1, duration_s=2.0), m.DriverCommand.joint(0.3, 0.4, 0.1), m.DriverCommand.task(0.1, 0.5),
                m.DriverCommand.task(0.1, 0.5, l1_m=0.3), m.DriverCommand.task(0.1, 0.5, theta_rad=0.2), m.DriverCommand.rates(0.01, -0.02, 0.1),
                *(m.DriverCommand.simple(s) for s in ("grab", "release", "stow", "hold", "keepalive"))):
        b = m.encode_arm_command_fast(cmd, t, 7, 1, 2)
        assert b == m.encode(keys.ARM_COMMAND, m.arm_command_to_msg(cmd, t, 7, 1, 2))
        assert m.decode_arm_command_fast(b) == (7, 1, 2, cmd) and m.arm_command_from_msg(m.decode(keys.ARM_COMMAND, b)) == (7, cmd)
    # the refusals of decode(): non-finite values, another frame, a quaternion that is not unit, a truncated payload
    with pytest.raises(BusMessageError) as err:
        m.encode_rotors_fast(t, (4.1, float("nan"), 4.3, 4.4), 7)
    assert err.value.kind == "non_finite"
    bad_frame = m.encode(keys.ARM_WRENCH, m.msg_class("geometry_msgs/msg/WrenchStamped")(header=m.header(t, "base_link"), wrench=m.wrench_msg(t, w).wrench))
    with pytest.raises(BusMessageError) as err:
        m.decode_wrench_fast(bad_frame)
    assert err.value.kind == "wrong_type"
    with pytest.raises(BusMessageError) as err:
        m.decode_odometry_sample(m.encode_odometry_sample(t, VehicleSample((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))))
    assert err.value.kind == "malformed"
    with pytest.raises(BusMessageError):
        m.decode_tick_fast(m.encode_tick_fast(7, t, 0.002, ("arm",))[:-3])


EXIT_S = 60.0  # a process that opens a session and exits takes about 1 s (imports, open); the bound is for a loaded machine


def test_a_program_that_leaves_a_session_open_still_exits() -> None:
    """A program that opens a session and a subscriber and never closes them exits once ``close_open_sessions`` runs.

    zenoh-python gives each subscriber callback a non-daemon Python thread that lives until its session is
    closed, and the interpreter waits for such threads before it exits: without this the program (a node or
    a test session with an error before its teardown) hangs after its last line. The command line and the
    nodes call it on the way out.
    """
    import subprocess
    import sys

    program = (
        "from aerial_tapearm.bus.session import close_open_sessions, open_session\n"
        f"s = open_session(listen=['tcp/127.0.0.1:{free_port()}'], connect=[])\n"
        "s.declare_subscriber('tapearm/v1/x/leak', lambda sample: None)\n"
        "print(close_open_sessions())\n"
    )
    proc = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=EXIT_S)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "1"  # the one session it left open
