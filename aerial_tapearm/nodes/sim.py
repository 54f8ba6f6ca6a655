"""The simulator node: a scenario's world (or a vehicle's bare scene) in MuJoCo, stepped tick by tick over the bus.

The world is the in-process co-simulation's (:class:`~aerial_tapearm.sim.cosim.CoSimulation`): from
``--scenario FILE`` (vehicle, world, seed) or from ``--vehicle`` (the scene alone). Only the flight
controller and the arm driver are elsewhere: the vehicle node and the arm node.

Ticks. On a test stand one tick is one control period (``--dt-s``, 10 ms). With a flying vehicle one tick
is one rate-loop period of its flight controller (2 ms for the X500): every tick awaits the vehicle node,
and every ``dt-s / rate period``-th tick (a *control tick*) also the arm and the mission. Each tick k it
publishes the state at t_k, tagged k: ``arm/wrench`` and ``vehicle/odometry`` (flying) every tick;
``arm/measurement``, ``sim/ground_truth`` and ``sim/clock`` on control ticks; then ``sim/tick``
{k, t_k, dt, control_dt, mode, awaited}. Then:

- lockstep (``--timing lockstep``): it waits for ``sim/ack/<node>`` k from every node the tick lists, for
  the ``arm/actuators`` tagged k (control ticks, when ``--actuators-from`` is listed) and for the
  ``vehicle/actuators`` tagged k (when ``--vehicle-node`` is listed: the vehicle's rotor command is its
  ack, as an autopilot's actuator outputs answer each sensor message); applies them, steps one tick.
  If a listed node leaves, it exits 1,
  or, with ``--rejoin-timeout-s`` > 0, waits that long for it to come back and publishes tick k again;
  the acks of a tick taking longer than ``--ack-timeout-s`` of wall time also end the run (exit 1);
- real time (``--timing realtime``): it steps on the wall clock, one tick per dt, with the latest
  commands whatever their tags, and counts acks that arrive after the next tick as deadline misses.

Either way it starts once every awaited node's liveliness token is there. It exits 0 on SIGINT/SIGTERM or after ``--max-ticks``, printing a JSON line ``{"sim_summary": ...}``
(ticks, simulated time, tick -> acks round trip median and p99).
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from aerial_tapearm.nodes.common import (
    BusArgs,
    StatusPublisher,
    add_bus_arguments,
    run_node,
)

NODE_ID = "sim"


def build_parser() -> argparse.ArgumentParser:
    """The node's arguments."""
    p = argparse.ArgumentParser(prog="tapearm node sim", description="The simulator node: MuJoCo physics and sensors on the bus.")
    add_bus_arguments(p)
    p.add_argument("--scenario", default=None, help="simulate this scenario's world (vehicle, payload, shelf, wind, seed); default: the --vehicle scene alone")
    p.add_argument("--vehicle", default="test_stand", help="vehicle folder or name whose scene is simulated without --scenario (default: %(default)s)")
    p.add_argument("--arm", default=None, help="arm spec (name or path) instead of the vehicle's")
    p.add_argument("--seed", type=int, default=None, help="seed of the gusts (default: the scenario's, else 0)")
    p.add_argument("--dt-s", type=float, default=0.01, help="control tick, s; a whole multiple of the physics step and of the rate loop (default: %(default)s)")
    p.add_argument("--await", dest="awaited", default=None, help="comma-separated node ids whose acks lockstep waits for (default: arm, and vehicle when the vehicle flies)")
    p.add_argument("--actuators-from", default="arm", help="lockstep: the node whose arm/actuators tagged k the sim waits for with its ack (default: %(default)s)")
    p.add_argument("--vehicle-node", default="vehicle", help="node id of the flight controller: listed in every tick, its vehicle/actuators tagged k awaited (default: %(default)s)")
    p.add_argument("--ack-timeout-s", type=float, default=2.0, help="lockstep: give up when the acks of a tick take longer than this wall time, s (default: %(default)s)")
    p.add_argument("--start-timeout-s", type=float, default=60.0, help="lockstep: give up when the awaited nodes are not all there after this long, s (default: %(default)s)")
    p.add_argument("--rejoin-timeout-s", type=float, default=0.0, help="lockstep: wait this long for a node that left to come back (0: exit at once) (default: %(default)s)")
    p.add_argument("--max-ticks", type=int, default=0, help="stop after this many control ticks (0: run until stopped)")
    p.add_argument("--status-period-s", type=float, default=1.0, help="period of status/sim, s (default: %(default)s)")
    return p


class _Inbox:
    """What the sim's subscribers deliver: acks per node, the latest commands with their tags, liveliness."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.acked: dict[str, int] = {}
        self.ack_wall: dict[str, float] = {}
        self.arm: tuple[int, Any] | None = None
        self.rotors: tuple[int, tuple[float, ...]] | None = None
        self.rotors_wall = 0.0
        self.alive: set[str] = set()
        self.left: list[str] = []

    def on_ack(self, key: str, ack: tuple[int, str]) -> None:
        tick, node = ack
        with self.cond:
            self.acked[node] = max(self.acked.get(node, 0), tick)
            self.ack_wall[node] = time.monotonic()
            self.cond.notify_all()

    def on_arm(self, key: str, decoded: tuple[int, Any]) -> None:
        tick, cmd = decoded
        with self.cond:
            self.arm = (tick, cmd)
            self.cond.notify_all()

    def on_rotors(self, key: str, cmd: tuple[int, int, tuple[float, ...]]) -> None:
        tick, _stamp_ns, thrusts = cmd
        with self.cond:
            self.rotors = (tick, thrusts)
            self.rotors_wall = time.monotonic()
            self.cond.notify_all()

    def on_alive(self, node: str, alive: bool) -> None:
        with self.cond:
            if alive:
                self.alive.add(node)
            else:
                self.alive.discard(node)
                self.left.append(node)
            self.cond.notify_all()


class _Stop(Exception):
    """End of the run: ``code`` is the node's exit code."""

    def __init__(self, code: int) -> None:
        self.code = code


def _build_sim(ns: argparse.Namespace) -> Any:
    from aerial_tapearm.arm.spec import load_arm_spec
    from aerial_tapearm.scenario.spec import load_scenario
    from aerial_tapearm.sim.cosim import CoSimulation
    from aerial_tapearm.sim.world_options import WorldOptions
    from aerial_tapearm.vehicle.spec import load_vehicle_spec

    if ns.scenario:
        scen = load_scenario(ns.scenario)
        vehicle, world, seed = scen.vehicle, scen.world, scen.seed
    else:
        vehicle, world, seed = ns.vehicle, WorldOptions(), 0
    vspec = load_vehicle_spec(vehicle)
    if ns.arm is not None:
        vspec = replace(vspec, arm=load_arm_spec(ns.arm))
    return CoSimulation(vspec, world, seed=seed if ns.seed is None else ns.seed, control_dt_s=ns.dt_s)


def run(ns: argparse.Namespace, stop: threading.Event, log: logging.Logger) -> int:
    """Run the node until stopped (the body of :func:`main`)."""
    from aerial_tapearm.bus import keys
    from aerial_tapearm.bus import messages as m
    from aerial_tapearm.bus.guard import GuardedSubscriber
    from aerial_tapearm.bus.session import declare_alive, declare_publisher, watch_alive

    bus = BusArgs.from_namespace(ns)
    sim = _build_sim(ns)
    flying = sim.has_vehicle
    vnode = keys.check_id(ns.vehicle_node, "node_id")
    default_await = "arm,vehicle" if flying else "arm"
    awaited = tuple(a for a in (s.strip() for s in (default_await if ns.awaited is None else ns.awaited).split(",")) if a)
    for node in awaited:
        keys.check_id(node, "node_id")
    per = sim.control_dt_s / (sim.dt_s * sim.block_steps) if flying else 1.0
    if abs(per - round(per)) > 1e-9 or round(per) < 1:
        from aerial_tapearm.errors import UserError

        raise UserError(f"--dt-s {ns.dt_s:g} s is not a whole multiple of the flight controller's rate-loop period {sim.dt_s * sim.block_steps:g} s")
    per = int(round(per))
    tick_dt = sim.control_dt_s / per
    sub_awaited = (vnode,) if vnode in awaited else ()
    backend = sim.make_backend()
    backend.configure(sim.arm_spec)
    backend.activate()

    session = bus.open()
    vk = keys.VehicleKeys(bus.vehicle_id)
    inbox = _Inbox()
    sensor_block = None if not bus.realtime else False  # real time: sensor streams drop rather than block
    pub_meas = declare_publisher(session, vk.arm_measurement, block=sensor_block)
    pub_wrench = declare_publisher(session, vk.arm_wrench, block=sensor_block)
    pub_odom = declare_publisher(session, vk.vehicle_odometry, block=sensor_block) if flying else None
    pub_truth = declare_publisher(session, vk.sim_ground_truth, block=sensor_block)
    pub_clock = declare_publisher(session, vk.sim_clock, block=sensor_block)
    pub_tick = declare_publisher(session, vk.sim_tick)
    guards = [GuardedSubscriber(session, keys.pattern(keys.SIM_ACK, bus.vehicle_id), inbox.on_ack, decoder=lambda k, p, s: m.decode_ack_fast(p, s)),
              GuardedSubscriber(session, vk.arm_actuators, inbox.on_arm, decoder=lambda k, p, s: m.decode_actuators_fast(p, s))]
    if flying:
        guards.append(GuardedSubscriber(session, vk.vehicle_actuators, inbox.on_rotors, decoder=lambda k, p, s: m.decode_rotors_fast(p, s)))
    watcher = watch_alive(session, bus.vehicle_id, inbox.on_alive)
    token = declare_alive(session, bus.vehicle_id, NODE_ID)
    tick = 1
    status = StatusPublisher(session, bus.vehicle_id, NODE_ID, guards, lambda: (sim.time_s, tick), ns.status_period_s)
    log.info("sim %s: vehicle %s%s, %s, tick %g s (control %g s), awaiting %s", bus.vehicle_id, sim.vehicle_spec.name,
             f" ({ns.scenario})" if ns.scenario else "", "real time" if bus.realtime else "lockstep", tick_dt, sim.control_dt_s,
             ",".join(awaited) or "nobody")
    round_trips: list[float] = []
    stale = misses = rejoins = 0
    applied_arm = 0
    thrusts: tuple[float, ...] = (0.0,) * 4

    def publish(k: int, control: bool, listed: tuple[str, ...]) -> float:
        t_s = sim.time_s
        pub_wrench.put(m.encode_wrench_fast(t_s, sim.mount_wrench_on_vehicle()))
        if pub_odom is not None:
            pub_odom.put(m.encode_odometry_sample(t_s, sim.vehicle_sample()))
        if control:
            pub_meas.put(m.encode_measurement_fast(backend.read(), k))
            pub_truth.put(m.encode_ground_truth_fast(t_s, sim.ground_truth(), k))
            pub_clock.put(m.encode_clock_fast(t_s))
        sent = time.monotonic()
        pub_tick.put(m.encode_tick_fast(k, t_s, tick_dt, listed, realtime=bus.realtime, control_dt_s=sim.control_dt_s))
        return sent

    def wait_complete(k: int, control: bool, listed: tuple[str, ...], sent: float) -> bool:
        """Lockstep: True when tick k is complete; False when a node came back (publish k again)."""
        nonlocal rejoins

        def complete() -> bool:
            # the vehicle's rotor command tagged k is its ack (as PX4's actuator outputs answer each sensor message)
            if not all(inbox.acked.get(a, 0) >= k for a in listed if a != vnode):
                return False
            if control and ns.actuators_from in listed and (inbox.arm is None or inbox.arm[0] < k):
                return False
            return not (vnode in listed and (inbox.rotors is None or inbox.rotors[0] < k))

        with inbox.cond:
            while not complete():
                gone = [a for a in listed if a in inbox.left and a not in inbox.alive]
                inbox.left = [a for a in inbox.left if a not in inbox.alive]
                if gone:
                    if ns.rejoin_timeout_s <= 0:
                        log.error("awaited node %s left at tick %d (t = %.3f s): lockstep cannot continue", ",".join(gone), k, sim.time_s)
                        raise _Stop(1)
                    log.warning("awaited node %s left at tick %d (t = %.3f s): waiting up to %g s for it to come back", ",".join(gone), k, sim.time_s, ns.rejoin_timeout_s)
                    t0 = time.monotonic()
                    while not set(gone) <= inbox.alive:
                        if stop.is_set():
                            raise _Stop(0)
                        if time.monotonic() - t0 > ns.rejoin_timeout_s:
                            log.error("node %s did not come back within %g s: lockstep cannot continue", ",".join(gone), ns.rejoin_timeout_s)
                            raise _Stop(1)
                        inbox.cond.wait(0.05)
                    inbox.left.clear()
                    rejoins += 1
                    log.info("node %s back after %.2f s: tick %d again", ",".join(gone), time.monotonic() - t0, k)
                    return False
                if stop.is_set():
                    raise _Stop(0)
                if time.monotonic() - sent > ns.ack_timeout_s:
                    late = [a for a in listed if inbox.acked.get(a, 0) < k] or ["(actuator commands)"]
                    log.error("no ack for tick %d (t = %.3f s) from %s within %g s: lockstep cannot continue", k, sim.time_s, ",".join(late), ns.ack_timeout_s)
                    raise _Stop(1)
                inbox.cond.wait(0.05)
            if listed:
                round_trips.append(max(inbox.rotors_wall if a == vnode else inbox.ack_wall.get(a, sent) for a in listed) - sent)
        return True

    code = 0
    try:
        if awaited:  # in real time too: the clock starts once everyone is there
            t0 = time.monotonic()
            with inbox.cond:
                while not set(awaited) <= inbox.alive:
                    if stop.is_set():
                        raise _Stop(0)
                    if time.monotonic() - t0 > ns.start_timeout_s:
                        log.error("awaited nodes %s not there after %g s (alive: %s)", sorted(set(awaited) - inbox.alive), ns.start_timeout_s, sorted(inbox.alive))
                        raise _Stop(1)
                    inbox.cond.wait(0.05)
                inbox.left.clear()
            log.info("all awaited nodes alive after %.2f s: ticking", time.monotonic() - t0)
        next_wall = time.monotonic()
        while not stop.is_set() and (ns.max_ticks <= 0 or (tick - 1) // per < ns.max_ticks):
            control = (tick - 1) % per == 0
            listed = awaited if control else sub_awaited
            if bus.realtime:
                publish(tick, control, listed)
                next_wall += tick_dt
                delay = next_wall - time.monotonic()
                if delay > 0:
                    stop.wait(delay)
                elif delay < -10 * sim.control_dt_s:
                    next_wall = time.monotonic()  # far behind (a stall): resynchronise rather than race
                with inbox.cond:
                    misses += sum(1 for a in listed if (inbox.rotors[0] if a == vnode and inbox.rotors else inbox.acked.get(a, 0)) < tick)
                    arm, rotors = inbox.arm, inbox.rotors
            else:
                while True:
                    sent = publish(tick, control, listed)
                    if wait_complete(tick, control, listed, sent):
                        break
                with inbox.cond:
                    arm, rotors = inbox.arm, inbox.rotors
            if control and arm is not None and arm[0] != applied_arm:
                if bus.realtime or arm[0] == tick:
                    backend.write(arm[1])  # sets the setpoints (a passive backend); the physics steps below
                    applied_arm = arm[0]
                else:
                    stale += 1
                    if stale <= 5:
                        log.warning("tick %d: the arm's actuator command is tagged %d (last applied %d): ignored", tick, arm[0], applied_arm)
            if flying:
                if rotors is not None and (bus.realtime or rotors[0] == tick or vnode not in listed):
                    thrusts = rotors[1]
                sim.step_block(thrusts)
                if tick % per == 0:
                    sim.arm.check()
            else:
                sim.advance(sim.control_dt_s)
            tick += 1
            status.poll()
    except _Stop as s:
        code = s.code
    finally:
        rt = np.array(round_trips) * 1e6
        if rt.size:
            log.info("tick -> acks round trip over %d ticks: median %.0f us, p99 %.0f us, max %.0f us", len(rt), np.median(rt), np.percentile(rt, 99), rt.max())
        summary = {"ticks": tick - 1, "sim_time_s": sim.time_s, "stale_actuators": stale, "deadline_misses": misses, "rejoins": rejoins,
                   "round_trip_median_us": float(np.median(rt)) if rt.size else None,
                   "round_trip_p99_us": float(np.percentile(rt, 99)) if rt.size else None}
        print(json.dumps({"sim_summary": summary}), flush=True)
        token.undeclare()
        watcher.undeclare()
        for g in guards:
            g.close()
        session.close()
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulator node; returns the exit code."""
    return run_node(build_parser, run, NODE_ID, argv)


if __name__ == "__main__":
    raise SystemExit(main())
