"""The vehicle side of the seam: the world in MuJoCo, its sensors and the autopilot, one control tick at a time.

:class:`VehicleSide` is a participant of the one tick loop (:mod:`aerial_tapearm.nodes.loop`). The rate
loop never leaves it: the built-in autopilot (:class:`~aerial_tapearm.autopilot.builtin.BuiltinAutopilot`)
answers every rate-loop period inside :meth:`~aerial_tapearm.sim.cosim.CoSimulation.advance`, as PX4's
SIH runs next to its physics. What crosses the seam, once per control tick N:

- out, stamped t_N (before ``sim/tick`` N, which says they are all there): ``vehicle/odometry``,
  ``arm/wrench``, ``arm/measurement``, ``sim/ground_truth``, ``sim/clock``, ``vehicle/actuators`` (the
  rotor thrusts of the last period, telemetry);
- in: ``arm/actuators`` tagged N (the arm driver's answer), ``vehicle/setpoint`` tagged N (the mission's),
  and ``sim/ack/<node>`` N from any other awaited node.

The answers to tick N take effect one control tick later, over [t_N+1, t_N+2]: the vehicle side steps
tick N (from t_N to t_N+1) with the answers to tick N - 1, as an autopilot flies the setpoint that came
in during the last period while the companion computer works out the next one. So the vehicle side and
the companion side compute at the same time, each on its own core, and a tick's exchange is hidden
behind the physics of the next (docs/bus.md, "the handshake").

Lockstep: it steps tick N once every awaited node has answered N - 1, then publishes N + 1. A node that
leaves (its liveliness token goes) is waited for up to ``rejoin_timeout_s``, and the tick is published
again when it is back (the next step then waits for the answers to that tick itself). Real time: it
steps on the wall clock, and a tick whose due answers were not all there at its deadline is a deadline
miss (it then steps with the newest it has).

``tapearm node sim`` runs it alone over Zenoh (:func:`main`): from ``--scenario FILE`` (vehicle, world,
seed, autopilot) or ``--vehicle`` (the scene alone). It prints a closing JSON line ``{"sim_summary": ...}``
(control ticks, simulated time, deadline misses, rejoins, the tick -> answers round trip).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from aerial_tapearm import timebase
from aerial_tapearm.bus import keys
from aerial_tapearm.bus.seam import Stamped, Tagged, TickInfo
from aerial_tapearm.nodes.common import BusArgs, StatusPublisher, add_bus_arguments, run_node
from aerial_tapearm.nodes.loop import NodeExit, Participant, monotonic_s

if TYPE_CHECKING:
    from aerial_tapearm.autopilot.base import Autopilot

NODE_ID = "sim"
ARM_NODE = "arm"
MISSION_NODE = "mission"


class VehicleSide(Participant):
    """Physics, sensors and autopilot; steps one control tick per exchange.

    Args:
        world: The co-simulation (:class:`~aerial_tapearm.sim.cosim.CoSimulation`).
        autopilot: What flies the vehicle (None on a test stand).
        awaited: Node ids whose answers lockstep waits for each tick.
        arm_node: The node whose ``arm/actuators`` tagged N is its answer.
        setpoint_node: The node whose ``vehicle/setpoint`` tagged N is its answer.
        realtime: Step on the wall clock.
        rejoin_timeout_s: Lockstep: how long to wait for an awaited node that left (0: end the run), wall s.
        ack_timeout_s: Lockstep: end the run when a tick's answers take longer than this, wall s.
        start_timeout_s: How long to wait for the awaited nodes to be there at the start, wall s.
        max_ticks: Stop after this many control ticks (0: until stopped).
        log: Where to say what happens.
        on_advance: Called after every control period (a video capture).
    """

    node_id = NODE_ID

    def __init__(self, world: Any, autopilot: Autopilot | None = None, *, awaited: Sequence[str] = (ARM_NODE, MISSION_NODE), arm_node: str = ARM_NODE,
                 setpoint_node: str = MISSION_NODE, realtime: bool = False, rejoin_timeout_s: float = 0.0, ack_timeout_s: float = 2.0,
                 start_timeout_s: float = 60.0, max_ticks: int = 0, log: logging.Logger | None = None,
                 on_advance: Callable[[], None] | None = None) -> None:
        self.world = world
        self.autopilot = autopilot
        if world.has_vehicle and autopilot is None:
            raise ValueError("a flying vehicle needs an autopilot")
        self.awaited = tuple(awaited)
        self.arm_node, self.setpoint_node = arm_node, setpoint_node
        self.realtime = bool(realtime)
        self.rejoin_timeout_s, self.ack_timeout_s, self.start_timeout_s = rejoin_timeout_s, ack_timeout_s, start_timeout_s
        self.max_ticks = int(max_ticks)
        self.log = log or logging.getLogger("aerial_tapearm.nodes.sim")
        self.on_advance = on_advance
        self.dt_s = float(world.control_dt_s)
        self.backend = world.make_backend()
        self.tick = 0  # the tick whose state was published last
        self.due = 0  # the tick whose answers the next step applies (the one before self.tick; 0: none)
        self.thrusts_n: tuple[float, ...] = (0.0,) * 4
        self._arm: dict[int, Any] = {}  # actuator commands by tick, not yet applied
        self._setpoints: dict[int, Any] = {}  # tagged setpoints by tick, not yet in force
        self._untagged_setpoint: Any = None  # an untagged one (a commander outside the lockstep): in force at the next step
        self._setpoint_newest = 0  # the highest tick a setpoint was tagged with
        self._setpoint: Any = None  # the setpoint in force
        self._meas: Any = None
        self._applied_arm = 0
        self._consumed = 0  # the tick whose answers the last step applied
        self._sent_wall: dict[int, float] = {}  # when each tick was published, wall s (for the round trip)
        self.acked: dict[str, int] = {}
        self.alive: set[str] = set()
        self.left: list[str] = []
        self.stale_actuators = 0
        self.deadline_misses = 0
        self.rejoins = 0
        self.stepped = 0
        self.round_trips_s: list[float] = []
        self.step_cpu_s: list[float] = []  # each control tick's step (apply, advance, publish): this thread's CPU time, s
        self.step_wall_s: list[float] = []  # and its wall time, s
        self._last_sent_wall = 0.0
        self._next_wall = 0.0
        self._t0_wall = monotonic_s()
        self._gone_since: float | None = None
        self.warm_up_s = 0.0  # simulated time a SITL autopilot took to be ready to arm, s
        self.warm_up_wall_s = 0.0  # and the wall time it took, s

    # ------------------------------------------------------------------ wiring
    def attach(self, transport: Any) -> None:
        drop = self.realtime
        self._pub_odom = transport.publisher(keys.VEHICLE_ODOMETRY, drop_when_congested=drop) if self.world.has_vehicle else None
        self._pub_rotors = transport.publisher(keys.VEHICLE_ACTUATORS, drop_when_congested=True) if self.world.has_vehicle else None
        self._pub_wrench = transport.publisher(keys.ARM_WRENCH, drop_when_congested=drop)
        self._pub_meas = transport.publisher(keys.ARM_MEASUREMENT, drop_when_congested=drop)
        self._pub_truth = transport.publisher(keys.SIM_GROUND_TRUTH, drop_when_congested=drop)
        self._pub_clock = transport.publisher(keys.SIM_CLOCK, drop_when_congested=drop)
        self._pub_tick = transport.publisher(keys.SIM_TICK)
        transport.subscribe(keys.ARM_ACTUATORS, self._on_arm)
        transport.subscribe(keys.VEHICLE_SETPOINT, self._on_setpoint)
        transport.subscribe(keys.SIM_ACK, self._on_ack)
        transport.watch_alive(self._on_alive)
        self.backend.configure(self.world.arm_spec)
        self.backend.activate()

    def _on_arm(self, s: Tagged) -> None:
        if 0 < s.tick <= self._consumed:
            if s.tick <= self._applied_arm:
                return  # a second write of a tick already applied
            self.stale_actuators += 1  # a tick's command that came after the step that was to apply it
            if not self.realtime:
                return
            # real time: late, but the newest the arm has said; applied at the next step (hardware in the loop answers late every tick)
        self._arm[s.tick] = s.value
        for old in [k for k in self._arm if k < s.tick - 8]:
            del self._arm[old]
        self._note_answer()

    def _on_setpoint(self, s: Any) -> None:
        if s.tick == 0:
            self._untagged_setpoint = s
            return
        self._setpoint_newest = max(self._setpoint_newest, s.tick)
        if s.tick > self._consumed or self.realtime:
            self._setpoints[s.tick] = s
            for old in [k for k in self._setpoints if k < s.tick - 8]:
                del self._setpoints[old]
        self._note_answer()

    def _on_ack(self, a: Any) -> None:
        self.acked[a.node_id] = max(self.acked.get(a.node_id, 0), a.tick)
        self._note_answer()

    def _note_answer(self) -> None:
        """An answer came: once the oldest published tick not yet answered has all of its answers, its round trip (wall s) is kept."""
        while self._sent_wall:
            k = min(self._sent_wall)
            if not all(self._answered(a, k) for a in self.awaited):
                return
            self.round_trips_s.append(monotonic_s() - self._sent_wall.pop(k))

    def _on_alive(self, node: str, alive: bool) -> None:
        if alive:
            self.alive.add(node)
        else:
            self.alive.discard(node)
            self.left.append(node)

    # ------------------------------------------------------------------ the tick
    def _answered(self, node: str, k: int) -> bool:
        """A node has answered tick k (0: nothing to answer): the arm with its actuator command tagged k (an ack alone
        is not enough: the ack may be delivered before the command it follows), the mission with its setpoint
        tagged k or its ack, any other node with its ack."""
        if k <= 0:
            return True
        if node == self.arm_node:
            return k in self._arm or (k <= self._applied_arm)
        if self.acked.get(node, 0) >= k:
            return True
        return node == self.setpoint_node and self._setpoint_newest >= k

    def complete(self) -> bool:
        """Every awaited node has answered the tick the next step applies (:attr:`due`)."""
        return all(self._answered(a, self.due) for a in self.awaited)

    def ready(self) -> bool:
        if self.tick == 0:
            return set(self.awaited) <= self.alive
        if self.realtime:
            return monotonic_s() >= self._next_wall
        return self.complete()

    def wait_s(self) -> float:
        if self.realtime and self.tick > 0:
            return max(0.0, min(0.05, self._next_wall - monotonic_s()))
        return 0.05

    def waiting_for(self) -> str:
        missing = [a for a in self.awaited if not self._answered(a, self.due)]
        return f"the answers of {', '.join(missing) or 'nobody'} to tick {self.due}"

    def step(self) -> None:
        if self.tick == 0:
            self._step()
            return
        cpu0, wall0 = time.thread_time(), time.perf_counter()
        self._step()
        self.step_cpu_s.append(time.thread_time() - cpu0)
        self.step_wall_s.append(time.perf_counter() - wall0)

    def _step(self) -> None:
        if self.tick == 0:
            self.left.clear()
            if self.autopilot is not None:  # a SITL autopilot: on the ground, motors off, until its pre-arm checks pass (the built-in one: at once)
                wall0 = monotonic_s()
                self.warm_up_s = self.autopilot.warm_up(lambda: self.world.advance(self.dt_s, self._rotors), self.log)
                self.warm_up_wall_s = monotonic_s() - wall0
            self.log.info("all awaited nodes there (%s) after %.2f s: ticking", ",".join(self.awaited) or "nobody", monotonic_s() - self._t0_wall)
            self._next_wall = monotonic_s()
            self._publish(1)
            return
        k, due = self.tick, self.due
        if self.realtime:
            if not self.complete():
                self.deadline_misses += 1
            # the newest command up to the due tick; a late one (an older tick) when nothing newer came
            newest = max((t for t in self._arm if t <= due), default=0)
            if newest and newest != self._applied_arm:
                self.backend.write(self._arm[newest])
                self._applied_arm = newest
        else:
            arm = self._arm.pop(due, None)
            if arm is not None:
                self.backend.write(arm)  # the setpoints of a passive backend; the physics steps below
                self._applied_arm = due
        for old in [t for t in self._arm if t <= max(due, self._applied_arm)]:
            del self._arm[old]
        self._consumed = max(self._consumed, due)
        sp = self._take_setpoint(due)
        if self.autopilot is not None and sp is not None:
            self.autopilot.set_setpoint(sp.setpoint.position_world_m, sp.setpoint.velocity_world_m_s, sp.motors_enabled)
        if self.autopilot is not None:
            # a SITL autopilot's link is served once a tick, with the setpoint's age; the built-in one's gains follow the arm
            self.autopilot.on_control_tick(self.world.time_s, (k - sp.tick) * self.dt_s if sp is not None else math.inf)
            if self._meas is not None:  # the arm's measurement of tick N, as the seam carries it
                m = self._meas
                self.autopilot.observe_arm(m.l1_m, m.l2_m, m.theta_rad, m.gripper_holding)
        self.world.advance(self.dt_s, self._rotors if self.autopilot is not None else None)
        self.stepped += 1
        if self.on_advance is not None:
            self.on_advance()
        if self.max_ticks > 0 and k >= self.max_ticks:
            self.finished = True
            return
        if self.realtime:
            self._next_wall += self.dt_s
            if monotonic_s() - self._next_wall > 10 * self.dt_s:
                self._next_wall = monotonic_s()  # far behind (a stall): resynchronise rather than race
        self._publish(k + 1)

    def _take_setpoint(self, due: int) -> Any:
        """The setpoint in force for the step that applies the answers to tick ``due``: the newest tagged ``due`` or
        before (in lockstep, the one tagged ``due``), or an untagged one that came since the last step."""
        ready = [t for t in self._setpoints if t <= due]
        if ready:
            self._setpoint = self._setpoints[max(ready)]
            for t in ready:
                del self._setpoints[t]
        if self._untagged_setpoint is not None:
            self._setpoint, self._untagged_setpoint = self._untagged_setpoint, None
        return self._setpoint

    def _rotors(self, t_s: float, sample: Any, wrench: Any) -> tuple[float, ...]:
        self.thrusts_n = self.autopilot.rotor_thrusts_n(t_s, sample, wrench)
        return self.thrusts_n

    def _publish(self, k: int, due: int | None = None) -> None:
        """Publish the state of tick ``k``; the next step applies the answers to tick ``due`` (default ``k - 1``)."""
        w = self.world
        t_s = w.time_s
        ns = timebase.to_ns(t_s)
        self.tick = k
        self.due = k - 1 if due is None else due
        if self._pub_odom is not None:
            estimate = self.autopilot.odometry() if self.autopilot is not None else None  # a SITL autopilot's own estimate
            self._pub_odom(Stamped(ns, estimate if estimate is not None else w.vehicle_sample()))
            self._pub_rotors(Tagged(k, t_s, tuple(self.thrusts_n)))
        self._pub_wrench(Stamped(ns, w.mount_wrench_on_vehicle()))
        self._meas = self.backend.read()
        self._pub_meas(Tagged(k, t_s, self._meas))
        self._pub_truth(Tagged(k, t_s, w.ground_truth()))
        self._pub_clock(Stamped(ns, None))
        self._last_sent_wall = self._sent_wall[k] = monotonic_s()
        for old in [t for t in self._sent_wall if t < k - 8]:
            del self._sent_wall[old]
        self._pub_tick(TickInfo.at(k, t_s, self.dt_s, self.awaited, self.realtime, self.dt_s))

    # ------------------------------------------------------------------ a node alone
    def idle(self) -> None:
        now = monotonic_s()
        if self.tick == 0:
            if now - self._t0_wall > self.start_timeout_s:
                raise NodeExit(1, f"awaited nodes {sorted(set(self.awaited) - self.alive)} not there after {self.start_timeout_s:g} s (alive: {sorted(self.alive)})")
            return
        if self.realtime:
            return
        gone = [a for a in self.awaited if a in self.left and a not in self.alive]
        if gone:
            if self.rejoin_timeout_s <= 0:
                raise NodeExit(1, f"awaited node {','.join(gone)} left at tick {self.tick} (t = {self.world.time_s:.3f} s): lockstep cannot continue")
            if self._gone_since is None:
                self._gone_since = now
                self.log.warning("awaited node %s left at tick %d (t = %.3f s): waiting up to %g s for it to come back", ",".join(gone), self.tick,
                                 self.world.time_s, self.rejoin_timeout_s)
            if now - self._gone_since > self.rejoin_timeout_s:
                raise NodeExit(1, f"node {','.join(gone)} did not come back within {self.rejoin_timeout_s:g} s: lockstep cannot continue")
            return
        if self._gone_since is not None:
            self.log.info("node %s back after %.2f s: tick %d again", ",".join(self.left), now - self._gone_since, self.tick)
            self._gone_since = None
            self.left.clear()
            self.rejoins += 1
            self._arm.pop(self.tick, None)
            self._publish(self.tick, due=self.tick)  # the node that came back starts from this tick's state; the next step waits for its answer to it
            return
        self.left = [a for a in self.left if a not in self.alive]
        if now - self._last_sent_wall > self.ack_timeout_s:
            late = [a for a in self.awaited if not self._answered(a, self.due)]
            raise NodeExit(1, f"no answer to tick {self.due} (t = {self.world.time_s:.3f} s) from {','.join(late)} within {self.ack_timeout_s:g} s: lockstep cannot continue")

    def summary(self) -> dict[str, Any]:
        """The run's figures: control ticks stepped, simulated time, stale actuator commands, deadline misses, rejoins, round trips
        (a tick's publication to its last answer), and the median step of a control tick (this thread's CPU and wall time, ms)."""
        rt = np.array(self.round_trips_s) * 1e6
        cpu, wall = np.array(self.step_cpu_s) * 1e3, np.array(self.step_wall_s) * 1e3
        return {"ticks": self.stepped, "sim_time_s": self.world.time_s, "stale_actuators": self.stale_actuators,
                "deadline_misses": self.deadline_misses, "rejoins": self.rejoins,
                "round_trip_median_us": float(np.median(rt)) if rt.size else None,
                "round_trip_p99_us": float(np.percentile(rt, 99)) if rt.size else None,
                "step_cpu_median_ms": float(np.median(cpu)) if cpu.size else None,
                "step_wall_median_ms": float(np.median(wall)) if wall.size else None} | self._autopilot_summary()

    def _autopilot_summary(self) -> dict[str, Any]:
        """A SITL autopilot's part: its version, when it was ready, its commands (the built-in one has none)."""
        doc = self.autopilot.summary() if self.autopilot is not None else None
        if doc is None:
            return {}
        return {"warm_up_s": self.warm_up_s, "warm_up_wall_s": self.warm_up_wall_s, "autopilot": {"version": self.autopilot.version} | doc}

    def close(self) -> None:
        if self.autopilot is not None:
            self.autopilot.close()


# ---------------------------------------------------------------------- the node
def build_parser() -> argparse.ArgumentParser:
    """The node's arguments."""
    p = argparse.ArgumentParser(prog="tapearm node sim", description="The vehicle side: MuJoCo physics, sensors and the autopilot on the bus.")
    add_bus_arguments(p)
    p.add_argument("--scenario", default=None, help="simulate this scenario's world (vehicle, payload, shelf, wind, seed, autopilot); default: the --vehicle scene alone")
    p.add_argument("--vehicle", default="test_stand", help="vehicle folder or name whose scene is simulated without --scenario (default: %(default)s)")
    p.add_argument("--arm", default=None, help="arm spec (name or path) instead of the vehicle's")
    p.add_argument("--seed", type=int, default=None, help="seed of the gusts (default: the scenario's, else 0)")
    p.add_argument("--dt-s", type=float, default=0.01, help="control tick, s; a whole multiple of the physics step and of the rate loop (default: %(default)s)")
    ff = p.add_mutually_exclusive_group()
    ff.add_argument("--feedforward", dest="feedforward", action="store_true", default=None, help="the built-in autopilot feeds the mount wrench forward (default: the scenario's, else on)")
    ff.add_argument("--no-feedforward", dest="feedforward", action="store_false")
    from aerial_tapearm.facts import AUTOPILOTS

    p.add_argument("--autopilot", choices=AUTOPILOTS, default=None, help="what flies the vehicle (default: the scenario's [autopilot] kind, else builtin)")
    p.add_argument("--autopilot-bin", default=None, metavar="PATH", help="the PX4 / ArduCopter SITL binary (default: $TAPEARM_PX4_BIN / $TAPEARM_ARDUPILOT_BIN, else PATH)")
    p.add_argument("--autopilot-instance", type=int, default=0, metavar="N", help="the SITL instance (its ports move with it) (default: %(default)s)")
    p.add_argument("--out", default=None, metavar="DIR", help="the run's output folder: a SITL autopilot logs to DIR/nodes/<kind>.log (default: a temporary folder)")
    p.add_argument("--await", dest="awaited", default=None, help="comma-separated node ids whose answers lockstep waits for (default: arm,mission)")
    p.add_argument("--arm-node", default=ARM_NODE, help="the node whose arm/actuators tagged N answers tick N (default: %(default)s)")
    p.add_argument("--setpoint-node", default=MISSION_NODE, help="the node whose vehicle/setpoint tagged N answers tick N (default: %(default)s)")
    p.add_argument("--ack-timeout-s", type=float, default=2.0, help="lockstep: give up when a tick's answers take longer than this wall time, s (default: %(default)s)")
    p.add_argument("--start-timeout-s", type=float, default=60.0, help="give up when the awaited nodes are not all there after this long, s (default: %(default)s)")
    p.add_argument("--rejoin-timeout-s", type=float, default=0.0, help="lockstep: wait this long for a node that left to come back (0: exit at once) (default: %(default)s)")
    p.add_argument("--max-ticks", type=int, default=0, help="stop after this many control ticks (0: run until stopped)")
    p.add_argument("--status-period-s", type=float, default=1.0, help="period of status/sim, s (default: %(default)s)")
    return p


def build_vehicle_side(ns: argparse.Namespace, log: logging.Logger) -> VehicleSide:
    """The world, its autopilot and the participant, from the node's arguments."""
    from aerial_tapearm.arm.spec import load_arm_spec
    from aerial_tapearm.facts import AutopilotOptions, WorldOptions
    from aerial_tapearm.scenario.spec import load_scenario
    from aerial_tapearm.sim.cosim import CoSimulation
    from aerial_tapearm.vehicle.spec import load_vehicle_spec

    if ns.scenario:
        scen = load_scenario(ns.scenario)
        vehicle, world, seed, ap = scen.vehicle, scen.world, scen.seed, scen.autopilot
    else:
        vehicle, world, seed, ap = ns.vehicle, WorldOptions(), 0, AutopilotOptions()
    if ns.feedforward is not None:
        ap = replace(ap, feedforward=ns.feedforward)
    if ns.autopilot is not None:
        ap = replace(ap, kind=ns.autopilot)
    vspec = load_vehicle_spec(vehicle)
    if ns.arm is not None:
        vspec = replace(vspec, arm=load_arm_spec(ns.arm))
    sim = CoSimulation(vspec, world, seed=seed if ns.seed is None else ns.seed, control_dt_s=ns.dt_s)
    awaited = tuple(a for a in (s.strip() for s in ("arm,mission" if ns.awaited is None else ns.awaited).split(",")) if a)
    for node in awaited:
        keys.check_id(node, "node_id")
    return VehicleSide(sim, make_autopilot(sim, ap, out_dir=ns.out, binary=ns.autopilot_bin, instance=ns.autopilot_instance), awaited=awaited, arm_node=keys.check_id(ns.arm_node, "node_id"),
                       setpoint_node=keys.check_id(ns.setpoint_node, "node_id"), realtime=ns.timing == "realtime",
                       rejoin_timeout_s=ns.rejoin_timeout_s, ack_timeout_s=ns.ack_timeout_s, start_timeout_s=ns.start_timeout_s,
                       max_ticks=ns.max_ticks, log=log)


def make_autopilot(sim: Any, options: Any, *, out_dir: str | Path | None = None, binary: str | None = None, instance: int = 0) -> Autopilot | None:
    """The autopilot a world's vehicle flies with (None on a test stand), from the ``[autopilot]`` options.

    Args:
        sim: The co-simulation.
        options: The scenario's :class:`~aerial_tapearm.facts.AutopilotOptions` (``kind``: builtin, px4, ardupilot).
        out_dir: The run's output folder (a SITL autopilot logs to ``nodes/<kind>.log`` in it); None: a
            temporary folder.
        binary: ``--autopilot-bin`` (else the environment, else PATH).
        instance: The SITL instance (its ports move with it).

    Raises:
        UserError: No binary found for a SITL autopilot (one line saying where it was looked for).
    """
    if not sim.has_vehicle:
        return None
    if options.kind in ("px4", "ardupilot"):
        import tempfile

        from aerial_tapearm.autopilot.base import make_autopilot as make_sitl
        from aerial_tapearm.autopilot.sitl_pilot import SitlPilot

        out = Path(out_dir) if out_dir is not None else Path(tempfile.mkdtemp(prefix="tapearm-autopilot-"))
        # PX4's sensors are the project's (its GPS receiver a scenario's choice); ArduPilot's SITL makes its own from the state
        extra = {"gps": options.gps} if options.kind == "px4" else {}
        sitl = make_sitl(options.kind, sim.vehicle_spec, out_dir=out, seed=sim.seed, instance=instance, binary=binary, **extra)
        return SitlPilot(sitl, sim, target_system=instance + 1 if options.kind == "px4" else 1)
    from aerial_tapearm.autopilot.builtin import BuiltinAutopilot

    return BuiltinAutopilot(sim.vehicle.spec, feedforward=options.feedforward, nominal_carried_mass_kg=sim.facts.carried_mass_kg,
                            arm=sim.arm_spec, payload_kg=sim.world.payload_kg)


def run(ns: argparse.Namespace, stop: threading.Event, log: logging.Logger) -> int:
    """Run the node until stopped (the body of :func:`main`)."""
    from aerial_tapearm.bus.zenoh_transport import ZenohTransport
    from aerial_tapearm.nodes.loop import run_alone

    bus = BusArgs.from_namespace(ns)
    side = build_vehicle_side(ns, log)
    transport = ZenohTransport(bus.open(), bus.vehicle_id, close_session=True)
    log.info("sim %s: vehicle %s%s, %s, control tick %g s (rate loop %g s in process), awaiting %s", bus.vehicle_id, side.world.vehicle_spec.name,
             f" ({ns.scenario})" if ns.scenario else "", "real time" if bus.realtime else "lockstep", side.dt_s, side.world.block_s,
             ",".join(side.awaited) or "nobody")
    status = StatusPublisher(transport.session, bus.vehicle_id, NODE_ID, transport.guards, lambda: (side.world.time_s, side.tick), ns.status_period_s)
    code = 0
    try:
        run_alone(side, transport, stop, on_idle=status.poll, after_step=status.poll)
    except NodeExit as exc:
        log.error("%s", exc)
        code = exc.code
    finally:
        summary = side.summary()
        if summary["round_trip_median_us"] is not None:
            log.info("tick -> answers round trip over %d ticks: median %.0f us, p99 %.0f us", len(side.round_trips_s), summary["round_trip_median_us"],
                     summary["round_trip_p99_us"])
        print(json.dumps({"sim_summary": summary}), flush=True)
        side.close()
        transport.close()
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Run the vehicle-side node; returns the exit code."""
    return run_node(build_parser, run, NODE_ID, argv)


if __name__ == "__main__":
    raise SystemExit(main())
