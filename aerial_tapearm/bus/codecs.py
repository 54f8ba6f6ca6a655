"""Each seam topic's codec: the object the tick loop passes (:mod:`aerial_tapearm.bus.seam`) to its ROS 2 CDR payload and back.

Used by :class:`~aerial_tapearm.bus.zenoh_transport.ZenohTransport` only: the in-memory transport passes
the objects themselves. Every codec round-trips exactly (``decode(encode(x)) == x``, floats included), so
a run over Zenoh and a run in memory compute with the same numbers; tests/test_transport.py checks it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from aerial_tapearm import timebase
from aerial_tapearm.bus import keys
from aerial_tapearm.bus import messages as m
from aerial_tapearm.bus.seam import Ack, ArmCommandSample, ArmStatusSample, SetpointSample, Stamped, Tagged


@dataclass(frozen=True)
class Codec:
    """How one topic's objects become payloads and back.

    Attributes:
        encode: Object -> CDR bytes.
        decode: ``(payload, schema or None)`` -> object; raises ``BusMessageError`` on a bad payload.
    """

    encode: Callable[[Any], bytes]
    decode: Callable[[Any, str | None], Any]


def _stamped(decoder: Callable[[Any, str | None], tuple[int, Any]]) -> Callable[[Any, str | None], Stamped]:
    def decode(payload: Any, schema: str | None) -> Stamped:
        ns, value = decoder(payload, schema)
        return Stamped(ns, value)

    return decode


def _decode_clock(payload: Any, schema: str | None) -> Stamped:
    f = m.fast_decode(keys.SIM_CLOCK, payload, schema)
    return Stamped(f[0] * 1_000_000_000 + f[1], None)


def _decode_measurement(payload: Any, schema: str | None) -> Tagged:
    tick, meas = m.decode_measurement_fast(payload, schema)
    return Tagged(tick, meas.t_s, meas)


def _decode_truth(payload: Any, schema: str | None) -> Tagged:
    tick, t_s, truth = m.decode_ground_truth_fast(payload, schema)
    return Tagged(tick, t_s, truth)


def _decode_actuators(payload: Any, schema: str | None) -> Tagged:
    tick, t_s, cmd = m.decode_actuators_stamped(payload, schema)
    return Tagged(tick, t_s, cmd)


def _decode_command(payload: Any, schema: str | None) -> ArmCommandSample:
    return ArmCommandSample(*m.decode_arm_command_stamped(payload, schema))


def _decode_setpoint(payload: Any, schema: str | None) -> SetpointSample:
    return SetpointSample(*m.decode_setpoint_fast(payload, schema))


def _decode_status(payload: Any, schema: str | None) -> ArmStatusSample:
    return ArmStatusSample(*m.decode_arm_status_fast(payload, schema))


def _decode_ack(payload: Any, schema: str | None) -> Ack:
    f = m.fast_decode(keys.SIM_ACK, payload, schema)
    return Ack(f[3], timebase.from_sec_nanosec(f[0], f[1]), f[4], f[5])


def _decode_rotors(payload: Any, schema: str | None) -> Tagged:
    tick, ns, thrusts = m.decode_rotors_fast(payload, schema)
    return Tagged(tick, Stamped(ns, None).t_s, thrusts)


def _encode_joint_states(s: ArmStatusSample) -> bytes:
    return m.encode_joint_states_fast(s.state)


CODECS: dict[str, Codec] = {
    keys.SIM_TICK: Codec(lambda t: m.encode_tick_fast(t.tick, t.t_s, t.dt_s, t.awaited, t.realtime, t.control_dt_s), m.decode_tick_fast),
    keys.VEHICLE_ODOMETRY: Codec(lambda s: m.encode_odometry_sample(s.t_s, s.value), _stamped(m.decode_odometry_sample)),
    keys.ARM_WRENCH: Codec(lambda s: m.encode_wrench_fast(s.t_s, s.value), _stamped(m.decode_wrench_fast)),
    keys.SIM_CLOCK: Codec(lambda s: m.encode_clock_fast(s.t_s), _decode_clock),
    keys.ARM_MEASUREMENT: Codec(lambda s: m.encode_measurement_fast(s.value, s.tick), _decode_measurement),
    keys.SIM_GROUND_TRUTH: Codec(lambda s: m.encode_ground_truth_fast(s.t_s, s.value, s.tick), _decode_truth),
    keys.ARM_ACTUATORS: Codec(lambda s: m.encode_actuators_fast(s.value, s.t_s, s.tick), _decode_actuators),
    keys.ARM_COMMAND: Codec(lambda c: m.encode_arm_command_fast(c.command, c.t_s, c.tick, c.index, c.count), _decode_command),
    keys.VEHICLE_SETPOINT: Codec(lambda s: m.encode_setpoint_fast(s.t_s, s.setpoint, s.tick, s.motors_enabled), _decode_setpoint),
    keys.ARM_STATUS: Codec(lambda s: m.encode_arm_status_fast(s.state, s.tick, s.commands_received, s.commands_refused, s.updates), _decode_status),
    keys.ARM_JOINT_STATES: Codec(_encode_joint_states, lambda p, schema: m.decode(keys.ARM_JOINT_STATES, p, schema)),
    keys.SIM_ACK: Codec(lambda a: m.encode_ack_fast(a.tick, a.t_s, a.node_id, a.compute_s), _decode_ack),
    keys.VEHICLE_ACTUATORS: Codec(lambda s: m.encode_rotors_fast(s.t_s, s.value, s.tick), _decode_rotors),
}


def codec_of(topic: str) -> Codec:
    """The codec of a seam topic (a name in :data:`aerial_tapearm.bus.keys.TOPICS`)."""
    try:
        return CODECS[topic]
    except KeyError:
        from aerial_tapearm.bus import BusConfigError

        raise BusConfigError(f"topic {topic!r} has no seam codec; seam topics: {', '.join(CODECS)}") from None
