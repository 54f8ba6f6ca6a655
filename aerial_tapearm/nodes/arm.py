"""The arm side of the seam: the arm driver (:class:`~aerial_tapearm.arm.driver.ArmDriver`, unchanged), one update per control tick.

:class:`ArmSide` is a participant of the one tick loop. Per control tick N (lockstep or real time
alike): the ``arm/command`` samples due (tagged N-1 or earlier, or untagged: 0: the mission decides tick
N beside this update, so its commands take effect one control tick later, as on a companion computer
whose mission and driver run concurrently) go to the driver in the order they arrived (a refused one is counted, noted in the driver's state and reported on
``arm/status`` as ``last_refusal``); ``ArmDriver.update`` reads the measurement tagged N and writes
``arm/actuators`` tagged N (:class:`SeamArmBackend`; the vehicle side applies it from t_N+1); then it publishes ``arm/status`` (the whole state
with the node's counters) and ``arm/joint_states``. In lockstep, when the tick awaits the commanding
node (``--commander``, ``mission``), it waits for that node's commands tagged N-1 (a keepalive at least)
before updating, so a run is deterministic. In lockstep it answers every tick in order (the vehicle side
may already have published N + 1); in real time the newest.

Holding, and saying so in ``arm/status`` (a node alone, over Zenoh):
- commands stale: the driver's watchdog (``--command-timeout-s`` of simulation time without a command
  while moving, 0.2 s by default) decelerates and holds, fault ``command_stale``; the next command resumes;
- the vehicle side (``--peer``) gone: when its liveliness token disappears, or no tick comes for
  ``--tick-timeout-s`` of wall time, the node stops updating the driver, keeps publishing its last state
  every 0.1 s with mode ``hold`` and the fault ``peer_lost:<peer>``, and refuses commands; when the token
  is back and ticks come again, it re-activates the driver at the measured configuration (a restarted
  simulator is a new arm state: nothing of the old motion is resumed) and takes commands again.
Malformed, wrong-type or non-finite commands are counted per key in ``status/arm`` and dropped.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import threading
from collections.abc import Sequence
from typing import Any

from aerial_tapearm.arm.backend import ActuatorCommand, ArmBackend, ArmMeasurement
from aerial_tapearm.bus import keys
from aerial_tapearm.bus.mailbox import TickQueue
from aerial_tapearm.bus.seam import ArmStatusSample, Tagged
from aerial_tapearm.errors import TapeArmError, UserError
from aerial_tapearm.nodes.common import BusArgs, StatusPublisher, add_bus_arguments, run_node
from aerial_tapearm.nodes.loop import Participant, monotonic_s

NODE_ID = "arm"
LOST_STATUS_PERIOD_S = 0.1
HIL_MAX_DT_S = 0.1  # hardware in the loop: the longest wall-clock step the driver's reference takes after a stall, s


def build_parser() -> argparse.ArgumentParser:
    """The node's arguments."""
    p = argparse.ArgumentParser(prog="tapearm node arm", description="The arm driver node (ArmDriver over the bus backend).")
    add_bus_arguments(p)
    p.add_argument("--arm", default=None, help="arm spec (name or path; default: the project's arm)")
    p.add_argument("--driver-config", default=None, metavar="JSON", help="driver settings (DriverConfig fields: tool length and mass, payload, gravity in the arm plane, gains); "
                   "--command-timeout-s overrides its timeout")
    p.add_argument("--node-id", default=NODE_ID, help="this node's id: its ack, status and liveliness keys (default: %(default)s)")
    p.add_argument("--peer", default="sim", help="node id of the measurement source (the vehicle side) whose liveliness the node watches (default: %(default)s)")
    p.add_argument("--command-timeout-s", type=float, default=0.2, help="hold when no command comes for this long while moving, s of sim time; 0: never (default: %(default)s)")
    p.add_argument("--tick-timeout-s", type=float, default=1.0, help="report the peer lost when no tick comes for this long (wall), s (default: %(default)s)")
    p.add_argument("--commander", default="mission", help="lockstep: when the tick awaits this node, wait for its arm/command tagged N-1 (a keepalive at least) before updating (default: %(default)s)")
    p.add_argument("--status-period-s", type=float, default=1.0, help="period of status/<node-id>, s (default: %(default)s)")
    hw = p.add_argument_group("hardware (--backend dynamixel: the arm's motors instead of the sim's arm; docs/hardware.md)")
    hw.add_argument("--backend", choices=("bus", "dynamixel"), default="bus", help="where the arm is: bus (the sim node's) or dynamixel (the motors) (default: %(default)s)")
    hw.add_argument("--port", default="/dev/ttyUSB0", help="--backend dynamixel: serial device of the motors' bus (default: %(default)s)")
    hw.add_argument("--baud", type=int, default=None, help="--backend dynamixel: baud rate, bps (default: the hardware file's)")
    hw.add_argument("--hardware", default=None, help="--backend dynamixel: hardware description (default: dynamixel.toml beside the arm spec)")
    hw.add_argument("--calibration", default=None, help="--backend dynamixel: calibration file (default: dynamixel_calibration.toml beside the arm spec)")
    hw.add_argument("--control-dt-s", type=float, default=0.01, help="--backend dynamixel: control period, wall s (default: %(default)s)")
    hw.add_argument("--hil", action="store_true", help="--backend dynamixel: hardware in the loop: update on the vehicle side's ticks (real time) and make "
                    "the simulated arm follow the motors' measured configuration, so the model gives the mount wrench")
    return p


class _Commands:
    """The ``arm/command`` samples waiting for their tick."""

    def __init__(self, log: logging.Logger, cond: threading.Condition | None = None) -> None:
        self._lock = cond if cond is not None else threading.Condition(threading.RLock())
        self.newest_tag = 0  # the highest tick a command was tagged with
        self._pending: list[tuple[int, int, Any]] = []
        self._count: dict[int, int] = {}
        self.answered_tick = 0  # the last tick the node has answered (read without the lock: an int)
        self.late = 0
        self._log = log

    def on_command(self, sample: Any) -> None:
        tick, index, count, cmd = sample.tick, sample.index, sample.count, sample.command
        count = max(1, count)
        with self._lock:
            if 0 < tick < self.answered_tick:  # a command tagged k is due at the update of k + 1: late once that is answered
                self.late += 1
                self._log.warning("command %s tagged tick %d arrived after that tick was answered (%d): applied at the next", cmd.mode, tick, self.answered_tick)
            self._pending.append((tick, index, cmd))
            if tick > 0:
                got = self._count.get(tick, 0) + 1
                self._count[tick] = got
                if got >= count:
                    self.newest_tag = max(self.newest_tag, tick)  # every command tagged ``tick`` is here
                for old in [t for t in self._count if t < tick - 64]:
                    del self._count[old]
            self._lock.notify_all()

    def complete(self, tick: int) -> bool:
        """All the commands tagged ``tick`` (or a later tick) are here."""
        return self.newest_tag >= tick

    def reset(self) -> None:
        """A new sim: its ticks start at 1 again."""
        with self._lock:
            self.newest_tag = 0
            self._count.clear()

    def due(self, tick: int) -> list[Any]:
        """Take the commands due at ``tick`` (untagged, or tagged ``tick`` or earlier): by tick, then by their
        place among the commands of that tick, untagged ones in arrival order."""
        with self._lock:
            now = [(t, i, c) for t, i, c in self._pending if t <= tick]
            self._pending = [(t, i, c) for t, i, c in self._pending if t > tick]
        order = sorted(range(len(now)), key=lambda j: (now[j][0], now[j][1] if now[j][0] > 0 else 0, j))
        return [now[j][2] for j in order]

    def drain(self) -> list[Any]:
        """Take every pending command."""
        with self._lock:
            out, self._pending = [c for _, _, c in self._pending], []
        return out




class SeamArmBackend(ArmBackend):
    """The driver's backend on the companion side of the seam: ``read`` is tick N's ``arm/measurement``, ``write``
    publishes ``arm/actuators`` tagged N. It never waits: the loop hands it each tick (:meth:`set_tick`)."""

    name = "seam"

    def __init__(self) -> None:
        self._publish: Any = None
        self._tick: Any = None
        self._meas: ArmMeasurement | None = None
        self._active = False

    def bind(self, publish: Any) -> None:
        """Where :meth:`write` publishes (the transport's ``arm/actuators`` publisher)."""
        self._publish = publish

    def set_tick(self, tick: Any, measurement: ArmMeasurement) -> None:
        """The tick the next read and write belong to (a :class:`~aerial_tapearm.bus.seam.TickInfo`), and its measurement."""
        self._tick, self._meas = tick, measurement

    def configure(self, spec: Any) -> None:
        if self._publish is None:
            raise TapeArmError("seam arm backend: configure() before bind()")

    def activate(self) -> None:
        self._active = True

    def deactivate(self) -> None:
        self._active = False

    def read(self) -> ArmMeasurement:
        if self._meas is None:
            raise TapeArmError("seam arm backend: read() before any tick")
        return self._meas

    def write(self, command: ActuatorCommand) -> None:
        if not self._active or self._tick is None:
            raise TapeArmError("seam arm backend: write() while not active")
        self._publish(Tagged(self._tick.tick, self._tick.t_s, command))


class MirrorBackend(ArmBackend):
    """Hardware in the loop: the driver's backend is the arm itself, and the simulated arm follows it.

    ``read`` and ``write`` go to the real arm (a hardware backend: the motors, or their emulator); every
    ``write`` also answers the vehicle side's tick N with ``arm/actuators`` tagged N that puts the simulated
    arm in the arm's *measured* configuration (the tape growth and node travel of the measured link
    lengths, the measured cable lengths, the gripper's measured state), so the model gives the reaction
    wrench at the mount of the arm as it really is. The simulation's own ``arm/measurement`` is not read.

    Args:
        hardware: The arm's backend (e.g. :class:`~aerial_tapearm.hardware.node_backend.TickedDynamixelBackend`).
        spec: The arm's spec (its initial link lengths relate the lengths to the actuators' inputs).
    """

    name = "hil"

    def __init__(self, hardware: ArmBackend, spec: Any) -> None:
        self.hardware = hardware
        g = spec.geometry
        self._l1_0, self._l2_0 = float(g.l1_initial_m), float(g.l2_initial_m)
        self._publish: Any = None
        self._tick: Any = None
        self._last: ArmMeasurement | None = None

    def bind(self, publish: Any) -> None:
        """Where the simulated arm's commands go (the transport's ``arm/actuators`` publisher)."""
        self._publish = publish

    def set_tick(self, tick: Any, measurement: ArmMeasurement) -> None:
        """The tick being answered (the simulation's measurement is not used: the arm's own is)."""
        self._tick = tick

    def configure(self, spec: Any) -> None:
        self.hardware.configure(spec)

    def activate(self) -> None:
        self.hardware.activate()

    def deactivate(self) -> None:
        self.hardware.deactivate()

    def read(self) -> ArmMeasurement:
        self._last = self.hardware.read()
        return self._last

    def write(self, command: ActuatorCommand) -> None:
        self.hardware.write(command)
        if self._publish is not None and self._tick is not None and self._last is not None:
            self._publish(Tagged(self._tick.tick, self._tick.t_s, self.follow(self._last, command)))

    def follow(self, m: ArmMeasurement, command: ActuatorCommand | None = None) -> ActuatorCommand:
        """The simulated arm's setpoints for a measured configuration (the inverse of the paper's Eq. 4, m and m/s).

        The rates (with which the simulated drives interpolate between two ticks) are the measured ones for
        the tapes; for the cables, which the motors measure no rate of, the rates the driver commanded.
        """
        q2 = self._l2_0 - m.l2_m
        q1 = m.l1_m - self._l1_0 - q2
        return ActuatorCommand(q1_m=q1, q2_m=q2, cable_left_m=m.cable_left_m, cable_right_m=m.cable_right_m, gripper_closed=m.gripper_closed,
                               q1_rate_m_s=m.l1_rate_m_s + m.l2_rate_m_s, q2_rate_m_s=-m.l2_rate_m_s,
                               cable_left_rate_m_s=command.cable_left_rate_m_s if command is not None else 0.0,
                               cable_right_rate_m_s=command.cable_right_rate_m_s if command is not None else 0.0)

    def close(self) -> None:
        """Close the arm's link when it has one."""
        close = getattr(self.hardware, "close", None)
        if close is not None:
            close()


class ArmSide(Participant):
    """The arm driver, one update per control tick.

    Args:
        spec: The arm.
        config: The driver's configuration (the world facts: tool, payload, gravity; the watchdog).
        node_id: Its id (liveliness, the ticks it answers).
        peer: The vehicle side's node id, whose liveliness it watches.
        commander: Lockstep: the node whose commands tagged N-1 it waits for at tick N when the tick awaits it.
        tick_timeout_s: A node alone: report the peer lost when no tick comes for this long, wall s.
        log: Where to say what happens.
        local_backend: The arm itself (a hardware backend): the participant then ticks on the wall clock every
            ``control_dt_s`` with this backend, instead of answering the vehicle side's ticks over the seam.
        control_dt_s: The control period with a ``local_backend``, wall s.
        hil_backend: Hardware in the loop: the arm itself, driven on the vehicle side's ticks (real time),
            with the simulated arm following its measured configuration (:class:`MirrorBackend`).
    """

    def __init__(self, spec: Any, config: Any, *, node_id: str = NODE_ID, peer: str = "sim", commander: str = "mission",
                 tick_timeout_s: float = 1.0, log: logging.Logger | None = None, local_backend: ArmBackend | None = None,
                 control_dt_s: float = 0.01, hil_backend: ArmBackend | None = None) -> None:
        from aerial_tapearm.arm.driver import ArmDriver

        self.node_id = node_id
        self.peer, self.commander = peer, commander
        self.tick_timeout_s = float(tick_timeout_s)
        self.log = log or logging.getLogger("aerial_tapearm.nodes.arm")
        self.local = local_backend is not None
        self.hil = hil_backend is not None
        self._prev_wall = 0.0
        self.control_dt_s = float(control_dt_s)
        self.ticks_skipped = 0
        self._next_wall = 0.0
        self._local_tick = 0
        if local_backend is not None and hil_backend is not None:
            raise ValueError("an arm node runs either on its own (local_backend) or in the loop (hil_backend), not both")
        self.backend: Any = local_backend if local_backend is not None else MirrorBackend(hil_backend, spec) if hil_backend is not None else SeamArmBackend()
        self.driver = ArmDriver(spec, self.backend, config)
        self.commands = _Commands(self.log)
        self.received = self.refused = self.updates = 0
        self.state: Any = None
        self.active = False
        self.lost_reason: str | None = None
        self._ticks = TickQueue()
        self._meas: dict[int, ArmMeasurement] = {}
        self._prev_t_s: float | None = None
        self._last_tick_wall = monotonic_s()
        self._last_lost_pub = 0.0
        self._waiting_since: float | None = None
        self._forced = 0
        self._seen: set[str] = set()
        self._alive: set[str] = set()

    # ------------------------------------------------------------------ wiring
    def attach(self, transport: Any) -> None:
        self.commands = _Commands(self.log, transport.cond)
        self._pub_status = transport.publisher(keys.ARM_STATUS)
        self._pub_js = transport.publisher(keys.ARM_JOINT_STATES)
        if self.local:
            transport.subscribe(keys.ARM_COMMAND, self.commands.on_command)
            self._next_wall = monotonic_s()
            return
        self.backend.bind(transport.publisher(keys.ARM_ACTUATORS))
        transport.subscribe(keys.SIM_TICK, self._on_tick)
        transport.subscribe(keys.ARM_MEASUREMENT, self._on_meas)
        transport.subscribe(keys.ARM_COMMAND, self.commands.on_command)
        transport.watch_alive(self._on_alive)

    @property
    def _tick(self) -> Any:
        """The tick received last."""
        return self._ticks.newest

    @property
    def _answered(self) -> int:
        """The tick answered last."""
        return self._ticks.answered

    def _on_tick(self, t: Any) -> None:
        if t.awaited and self.node_id not in t.awaited:
            return
        if t.tick + 1 < self._ticks.answered:
            self._ticks.clear()  # a restarted vehicle side: its ticks start at 1 again
        self._ticks.put(t)
        self._last_tick_wall = monotonic_s()

    def _on_meas(self, s: Tagged) -> None:
        self._meas[s.tick] = s.value
        for old in [k for k in self._meas if k < s.tick - 8]:
            del self._meas[old]

    def _on_alive(self, node: str, alive: bool) -> None:
        if node != self.peer:
            return
        if alive:
            self._alive.add(node)
            self._seen.add(node)
        else:
            self._alive.discard(node)

    # ------------------------------------------------------------------ the tick
    def _fresh(self) -> Any:
        t = self._ticks.next()
        if t is None or t.tick not in self._meas:
            return None
        return t

    def ready(self) -> bool:
        if self.local:
            return monotonic_s() >= self._next_wall
        if self.lost_reason is not None:
            return False
        t = self._fresh()
        if t is None:
            return False
        if self.active and not t.realtime and self.commander in t.awaited and not self.commands.complete(t.tick - 1):
            return self._forced == t.tick
        return True

    def waiting_for(self) -> str:
        t = self._ticks.next()
        if t is None:
            return f"a tick after {self._answered}"
        if t.tick not in self._meas:
            return f"the measurement of tick {t.tick}"
        return f"the commands tagged {t.tick - 1} from {self.commander}"

    def wait_s(self) -> float:
        if self.local:
            return max(0.0, min(0.05, self._next_wall - monotonic_s()))
        return 0.05

    def _step_local(self) -> None:
        """One tick on the wall clock over the arm itself: the operator's signals, the commands, the update."""
        take_signals = getattr(self.backend, "take_signals", None)
        if take_signals is not None:
            take_signals()
        self._local_tick += 1
        self._next_wall += self.control_dt_s
        behind = monotonic_s() - self._next_wall
        if behind > 0:
            missed = int(behind / self.control_dt_s) + 1
            self.ticks_skipped += missed
            self._next_wall += missed * self.control_dt_s
        if not self.active:
            self.state = self.driver.activate()
            self.active = True
            self._prev_t_s = self.state.t_s
            self._publish(self.state, self._local_tick)
            return
        self._apply(self.commands.due(self._local_tick + 1_000_000_000))  # every command that has arrived, in order
        self.state = self.driver.update(self.control_dt_s)
        self.updates += 1
        self._publish(self.state, self._local_tick)

    def _apply(self, commands: list[Any]) -> None:
        """Hand the commands to the driver in order; a refused one is counted (the driver notes it in its state)."""
        from aerial_tapearm.arm.driver import CommandRefused

        for c in commands:
            self.received += 1
            try:
                c.apply_to(self.driver)
            except CommandRefused as exc:
                self.refused += 1
                self.log.warning("refused %s: %s (%s)", c.mode, exc, exc.reason.value)

    def step(self) -> None:
        if self.local:
            self._step_local()
            return
        t = self._fresh()
        self.backend.set_tick(t, self._meas[t.tick])
        self._waiting_since = None
        if not self.active:
            self.state = self.driver.activate()  # reads tick N's measurement and writes its actuators
            self.active = True
            self._prev_wall = monotonic_s()
            self._prev_t_s = self.state.t_s
            self._ticks.done(t.tick)
            self.updates = 0
            self._publish(self.state, t.tick)
            return
        self._apply(self.commands.due(t.tick - 1))  # the mission's commands of the tick before (it decides tick N beside this update)
        dt = t.control_dt_s
        if self._prev_t_s is not None and abs(t.t_s - self._prev_t_s - t.control_dt_s) > 1e-6 * t.control_dt_s:
            dt = t.t_s - self._prev_t_s if t.t_s > self._prev_t_s else t.control_dt_s  # ticks missed (real time): the time that passed
        if self.hil:  # the motors move on the wall clock, whatever the simulation's pace: the reference advances with it
            now = monotonic_s()
            dt = min(max(now - self._prev_wall, 0.0), HIL_MAX_DT_S)
            self._prev_wall = now
        self.state = self.driver.update(dt)
        self._prev_t_s = self.state.t_s
        self.updates += 1
        self._ticks.done(t.tick)
        self.commands.answered_tick = t.tick
        self._publish(self.state, t.tick)

    def _publish(self, state: Any, tick: int) -> None:
        s = ArmStatusSample(tick, state, self.received, self.refused, self.updates)
        self._pub_status(s)
        self._pub_js(s)

    # ------------------------------------------------------------------ a node alone
    def idle(self) -> None:
        from aerial_tapearm.arm.driver import Mode

        if self.local:
            return
        now = monotonic_s()
        gone = bool(self._seen - self._alive)
        if self.active and self.lost_reason is None and (gone or now - self._last_tick_wall > self.tick_timeout_s):
            self.lost_reason = "its liveliness token disappeared" if gone else f"no tick for {now - self._last_tick_wall:.1f} s"
            self.log.warning("peer %s lost at tick %d (%s): holding", self.peer, self._answered, self.lost_reason)
            self.driver.hold()
            self._ticks.clear()
            self._meas.clear()
            self.commands.reset()
        if self.lost_reason is not None:
            for c in self.commands.drain():
                self.received += 1
                self.refused += 1
                self.log.warning("refused %s: peer %s lost", c.mode, self.peer)
            if not gone and self._tick is not None and self._tick.tick in self._meas:
                self.log.info("peer %s back (tick %d): re-activating at the measured configuration", self.peer, self._tick.tick)
                self.lost_reason = None
                self.active = False
            elif self.state is not None and now - self._last_lost_pub >= LOST_STATUS_PERIOD_S:
                self._last_lost_pub = now
                held = dataclasses.replace(self.state, mode=Mode.HOLD, faults=self.state.faults | {f"peer_lost:{self.peer}"})
                self._publish(held, self._answered)
            return
        t = self._fresh()
        if t is not None and self.active and not self.commands.complete(t.tick - 1):
            if self._waiting_since is None:
                self._waiting_since = now
            elif now - self._waiting_since > self.tick_timeout_s:
                self.log.warning("tick %d: no arm/command tagged %d from %s within %g s: updating without it", t.tick, t.tick, self.commander, self.tick_timeout_s)
                self._forced = t.tick


def load_driver_config(path: str | None, command_timeout_s: float | None) -> Any:
    """The driver's configuration from a ``--driver-config`` JSON file (the defaults without one), with the watchdog's timeout."""
    from aerial_tapearm.arm.driver import DriverConfig

    config = DriverConfig()
    if path:
        from pathlib import Path

        from aerial_tapearm.errors import SpecError

        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise SpecError(path, "<file>", f"cannot be read: {exc.strerror}") from None
        config = DriverConfig.from_json(text, path)
    return dataclasses.replace(config, command_timeout_s=command_timeout_s)


def run(ns: argparse.Namespace, stop: threading.Event, log: logging.Logger) -> int:
    """Run the node until stopped (the body of :func:`main`)."""
    from aerial_tapearm.arm.spec import load_arm_spec
    from aerial_tapearm.bus.zenoh_transport import ZenohTransport
    from aerial_tapearm.nodes.loop import run_alone

    bus = BusArgs.from_namespace(ns)
    node_id = keys.check_id(ns.node_id, "node_id")
    peer = keys.check_id(ns.peer, "node_id")
    spec = load_arm_spec(ns.arm) if ns.arm else load_arm_spec()
    timeout = ns.command_timeout_s if ns.command_timeout_s > 0 else None
    local = hil = None
    if ns.hil and ns.backend != "dynamixel":
        raise UserError("--hil needs --backend dynamixel (the arm whose configuration the simulated arm follows)")
    if ns.backend == "dynamixel":
        from aerial_tapearm.hardware.node_backend import TickedDynamixelBackend

        motors = TickedDynamixelBackend(ns.port, ns.baud, ns.hardware, ns.calibration, ns.control_dt_s)
        hil, local = (motors, None) if ns.hil else (None, motors)
    side = ArmSide(spec, load_driver_config(ns.driver_config, timeout), node_id=node_id, peer=peer, commander=ns.commander,
                   tick_timeout_s=ns.tick_timeout_s, log=log, local_backend=local, control_dt_s=ns.control_dt_s, hil_backend=hil)
    transport = ZenohTransport(bus.open(), bus.vehicle_id, close_session=True)
    status = StatusPublisher(transport.session, bus.vehicle_id, node_id, transport.guards,
                             lambda: (side.state.t_s if side.state else 0.0, side._answered), ns.status_period_s)
    if local is not None:
        log.info("arm %s: on the motors at %s, ticking every %g s of wall time (command timeout %s)", bus.vehicle_id, ns.port, ns.control_dt_s,
                 "off" if timeout is None else f"{timeout:g} s")
    else:
        log.info("arm %s: waiting for ticks from %s (%s, command timeout %s)%s", bus.vehicle_id, peer, ns.timing, "off" if timeout is None else f"{timeout:g} s",
                 f"; hardware in the loop: the motors at {ns.port}, the simulated arm follows them" if hil is not None else "")
    try:
        run_alone(side, transport, stop, on_idle=status.poll, after_step=status.poll)
    finally:
        log.info("arm: %d updates, %d commands received, %d refused, %d late, %d ticks skipped", side.updates, side.received, side.refused,
                 side.commands.late, side.ticks_skipped)
        for motors in (local, hil):
            if motors is not None:
                motors.deactivate()
                motors.close()
        transport.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the arm node; returns the exit code."""
    return run_node(build_parser, run, NODE_ID, argv)


if __name__ == "__main__":
    raise SystemExit(main())
