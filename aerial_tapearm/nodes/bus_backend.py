"""The arm driver's backend over the bus: ``read`` is the latest ``arm/measurement``, ``write`` publishes ``arm/actuators`` (and the tick's ack).

The simulator (or the hardware's driver) on the other side publishes ``arm/measurement`` tagged with tick
N, then ``sim/tick`` N. This backend follows the lockstep handshake of docs/bus.md:

- :meth:`wait_tick` blocks until a tick newer than the last one consumed is there, with its measurement
  (same session, same priority: the measurement arrives first; the backend still checks the tags); in
  lockstep that is the oldest tick not consumed (the sim may already have published the next one: it
  steps tick N with the answers to N - 1), in real time the newest;
- :meth:`read` consumes that tick and returns its measurement (waiting for it when none is pending);
- :meth:`write` publishes the actuator command tagged with the consumed tick, then, when ``ack_node`` is
  among the tick's awaited nodes, ``sim/ack/<ack_node>``; the sim steps once every awaited node has acked.

So ``ArmDriver.update(dt)`` over this backend is one tick of the handshake, in lockstep and in real-time
mode alike (in real time the sim does not wait; a tick missed is simply skipped, :attr:`ticks_skipped`).
The backend registers as ``bus`` (:mod:`aerial_tapearm.nodes`); with no session given it opens its own.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

from aerial_tapearm.arm.backend import ActuatorCommand, ArmBackend, ArmMeasurement
from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.bus import keys
from aerial_tapearm.bus import messages as m
from aerial_tapearm.bus.guard import GuardedSubscriber
from aerial_tapearm.bus.mailbox import TickQueue
from aerial_tapearm.bus.session import DEFAULT_CONFIG, declare_publisher, open_session
from aerial_tapearm.errors import TapeArmError


class BusTimeout(TapeArmError):
    """No new tick (or its measurement) arrived within the wait: the sim is gone, paused or hung."""


@dataclass(frozen=True)
class Tick:
    """One ``sim/tick`` as the backend keeps it.

    Attributes:
        tick: N (from 1).
        t_s: Simulation time of the state at tick N, s.
        dt_s: The step the sim takes after tick N, s.
        realtime: The sim runs on the wall clock.
        awaited: Node ids the sim waits for.
        received_wall_s: ``time.monotonic()`` when it arrived, s.
        control_dt_s: Period of the control ticks (the ones the arm answers), s.
    """

    tick: int
    t_s: float
    dt_s: float
    realtime: bool
    awaited: tuple[str, ...]
    received_wall_s: float
    control_dt_s: float = 0.0


class BusArmBackend(ArmBackend):
    """The arm behind the bus.

    Args:
        session: An open zenoh session (None: open one from ``config``, ``connect``, ``listen``; closed by :meth:`close`).
        vehicle_id: The vehicle.
        ack_node: Node id whose ack :meth:`write` publishes when the tick awaits it (None: never ack).
        read_timeout_s: Longest wall-clock wait for a tick in :meth:`read` and :meth:`activate`, s.
        config, connect, listen: For the session this backend opens itself.
        control_dt_s: Accepted for symmetry with the other backends (the sim's tick gives the step); unused.
    """

    name = "bus"

    def __init__(self, session: Any = None, vehicle_id: str = "test_stand", ack_node: str | None = "arm", read_timeout_s: float = 5.0,
                 config: str = DEFAULT_CONFIG, connect: list[str] | None = None, listen: list[str] | None = None,
                 control_dt_s: float | None = None) -> None:
        self.vehicle_id = keys.check_id(vehicle_id, "vehicle_id")
        self.ack_node = None if ack_node is None else keys.check_id(ack_node, "node_id")
        self.read_timeout_s = float(read_timeout_s)
        self._own_session = session is None
        self._session = open_session(config, connect=connect, listen=listen) if session is None else session
        self._keys = keys.VehicleKeys(self.vehicle_id)
        self._cond = threading.Condition()
        self._meas: dict[int, ArmMeasurement] = {}  # by tick, the few newest
        self._ticks = TickQueue()  # the ticks not consumed yet
        self._consumed: Tick | None = None  # tick whose measurement read() returned last
        self._compute_t0 = 0.0
        self.ticks_skipped = 0
        self.ticks_stale = 0
        self._subs: list[GuardedSubscriber] = []
        self._pub_act: Any = None
        self._pub_ack: Any = None
        self._active = False

    # ----------------------------------------------------------------- subscriptions
    def _on_meas(self, _key: str, msg: Any) -> None:
        tick, meas = m.arm_measurement_from_msg(msg)
        with self._cond:
            self._meas[tick] = meas
            for old in [k for k in self._meas if k < tick - 8]:
                del self._meas[old]
            self._cond.notify_all()

    def _on_tick(self, _key: str, info: m.TickInfo) -> None:
        t = Tick(info.tick, info.t_s, info.dt_s, info.realtime, info.awaited, time.monotonic(), info.control_dt_s)
        if t.awaited and self.ack_node is not None and self.ack_node not in t.awaited:
            return  # a tick for the other nodes only (a flying vehicle's rate-loop ticks)
        with self._cond:
            if self._consumed is not None and t.tick <= self._consumed.tick:
                self.ticks_stale += 1  # a tick at or before the one answered: a restarted sim, or a duplicate
                if t.tick + 1 < self._consumed.tick:
                    self._ticks.clear()  # a restarted sim: its ticks start at 1 again
            self._ticks.put(t)
            self._cond.notify_all()

    @property
    def guards(self) -> list[GuardedSubscriber]:
        """The backend's guarded subscribers (for the node's ``status``)."""
        return list(self._subs)

    # ----------------------------------------------------------------- ArmBackend
    def configure(self, spec: ArmSpec) -> None:
        if self._pub_act is None:
            self._pub_act = declare_publisher(self._session, self._keys.arm_actuators)
            if self.ack_node is not None:
                self._pub_ack = declare_publisher(self._session, self._keys.ack(self.ack_node))
            self._subs = [GuardedSubscriber(self._session, self._keys.arm_measurement, self._on_meas),
                          GuardedSubscriber(self._session, self._keys.sim_tick, self._on_tick, decoder=lambda k, p, s: m.decode_tick_fast(p, s))]

    def activate(self) -> None:
        if self._pub_act is None:
            raise TapeArmError("bus arm backend: activate() before configure()")
        self._active = True

    def deactivate(self) -> None:
        self._active = False

    def _ready(self) -> Tick | None:
        """The tick to consume next if its measurement is here (call with the lock held): ticks consumed, or the same tick
        published again (for a node that rejoined), are answered already."""
        t = self._ticks.next()
        if t is None or t.tick not in self._meas:
            return None
        return t

    def wait_tick(self, timeout_s: float) -> Tick | None:
        """The next tick, once it and its measurement are here (not consumed); None after ``timeout_s`` of wall time."""
        with self._cond:
            self._cond.wait_for(self._ready, timeout=timeout_s)
            return self._ready()

    def reset(self) -> None:
        """Forget the ticks and measurements seen (the sim restarted: its ticks start at 1 again)."""
        with self._cond:
            self._meas.clear()
            self._ticks.clear()
            self._consumed = None

    @property
    def tick(self) -> Tick | None:
        """The tick consumed last (the one :meth:`write` answers)."""
        return self._consumed

    def read(self) -> ArmMeasurement:
        with self._cond:
            if not self._cond.wait_for(self._ready, timeout=self.read_timeout_s):
                last = self._consumed.tick if self._consumed else 0
                raise BusTimeout(f"no tick after {last} on {self._keys.sim_tick} with its arm/measurement within {self.read_timeout_s:g} s")
            t = self._ready()
            assert t is not None
            if self._consumed is not None and t.t_s - self._consumed.t_s > 1.5 * t.control_dt_s:
                self.ticks_skipped += round((t.t_s - self._consumed.t_s) / t.control_dt_s) - 1
            self._consumed = t
            self._ticks.done(t.tick)
            self._compute_t0 = time.monotonic()
            return self._meas[t.tick]

    def write(self, command: ActuatorCommand) -> None:
        if not self._active:
            raise TapeArmError("bus arm backend: write() while not active")
        t = self._consumed
        if t is None:
            raise TapeArmError("bus arm backend: write() before any read()")
        self._pub_act.put(m.encode_actuators_fast(command, t.t_s, t.tick))
        if self._pub_ack is not None and self.ack_node in t.awaited:
            compute_s = time.monotonic() - t.received_wall_s
            self._pub_ack.put(m.encode_ack_fast(t.tick, t.t_s, self.ack_node, compute_s))

    def close(self) -> None:
        """Undeclare everything; close the session if this backend opened it."""
        for s in self._subs:
            s.close()
        self._subs = []
        for p in (self._pub_act, self._pub_ack):
            if p is not None:
                p.undeclare()
        self._pub_act = self._pub_ack = None
        if self._own_session:
            self._session.close()
