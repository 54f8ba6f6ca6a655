"""The test stand's simulator node: the arm in MuJoCo (``vehicles/test_stand``), stepped tick by tick over the bus.

Each control tick N (``--dt-s``, 10 ms by default) it publishes the state at t_N, tagged N:
``arm/measurement`` and ``sim/clock``, then ``sim/tick`` {N, t_N, dt, mode, awaited}. Then:

- lockstep (``--timing lockstep``): it waits for ``sim/ack/<node>`` N from every awaited node (``--await``,
  ``arm`` by default), applies the ``arm/actuators`` command tagged N (a node that sent none for N keeps
  its last; one tagged otherwise is counted stale and ignored), steps dt, N += 1. It starts ticking once
  every awaited node's liveliness token is there; if one disappears, or the acks take longer than
  ``--ack-timeout-s`` of wall time, it says which node at which tick and exits 1;
- real time (``--timing realtime``): it steps on the wall clock, one tick per dt, with the latest
  actuator command whatever its tag, and counts acks that arrive after the next tick as deadline misses.

It exits 0 on SIGINT/SIGTERM or after ``--max-ticks``, logging the tick -> acks round trip (median, p99).
"""

from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from collections.abc import Sequence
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
    p = argparse.ArgumentParser(prog="tapearm node sim", description="The test stand's simulator node (MuJoCo arm on the bus).")
    add_bus_arguments(p)
    p.add_argument("--vehicle", default="test_stand", help="vehicle folder or name whose scene is simulated (default: %(default)s)")
    p.add_argument("--arm", default=None, help="arm spec (name or path) instead of the vehicle's")
    p.add_argument("--dt-s", type=float, default=0.01, help="control tick, s; a whole multiple of the physics step (default: %(default)s)")
    p.add_argument("--await", dest="awaited", default="arm", help="comma-separated node ids whose acks lockstep waits for (default: %(default)s)")
    p.add_argument("--actuators-from", default="arm", help="lockstep: the node whose arm/actuators tagged N the sim waits for with its ack (default: %(default)s)")
    p.add_argument("--ack-timeout-s", type=float, default=2.0, help="lockstep: give up when the acks of a tick take longer than this wall time, s (default: %(default)s)")
    p.add_argument("--start-timeout-s", type=float, default=60.0, help="lockstep: give up when the awaited nodes are not all there after this long, s (default: %(default)s)")
    p.add_argument("--max-ticks", type=int, default=0, help="stop after this many ticks (0: run until stopped)")
    p.add_argument("--status-period-s", type=float, default=1.0, help="period of status/sim, s (default: %(default)s)")
    return p


class _Inbox:
    """What the sim's subscribers deliver: acks per node and tick, the latest actuator command, liveliness."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.acked: dict[str, int] = {}
        self.ack_wall: dict[str, float] = {}
        self.actuators: tuple[int, Any] | None = None
        self.alive: set[str] = set()
        self.left: list[str] = []

    def on_ack(self, key: str, msg: Any) -> None:
        with self.cond:
            node = str(msg.node_id)
            self.acked[node] = max(self.acked.get(node, 0), int(msg.tick))
            self.ack_wall[node] = time.monotonic()
            self.cond.notify_all()

    def on_actuators(self, key: str, msg: Any) -> None:
        from aerial_tapearm.bus.messages import actuator_command_from_msg

        tick, cmd = actuator_command_from_msg(msg)
        with self.cond:
            self.actuators = (tick, cmd)

    def on_alive(self, node: str, alive: bool) -> None:
        with self.cond:
            if alive:
                self.alive.add(node)
            else:
                self.alive.discard(node)
                self.left.append(node)
            self.cond.notify_all()


def run(ns: argparse.Namespace, stop: threading.Event, log: logging.Logger) -> int:
    """Run the node until stopped (the body of :func:`main`)."""
    from aerial_tapearm.arm.spec import load_arm_spec
    from aerial_tapearm.bus import keys
    from aerial_tapearm.bus import messages as m
    from aerial_tapearm.bus.guard import GuardedSubscriber
    from aerial_tapearm.bus.session import declare_alive, declare_publisher, watch_alive
    from aerial_tapearm.sim.arm_backend import MujocoArmBackend
    from aerial_tapearm.sim.physics import ArmPhysics
    from aerial_tapearm.vehicle.spec import load_vehicle_spec

    bus = BusArgs.from_namespace(ns)
    awaited = tuple(a for a in (s.strip() for s in ns.awaited.split(",")) if a)
    for node in awaited:
        keys.check_id(node, "node_id")
    vspec = load_vehicle_spec(ns.vehicle)
    arm = vspec.arm if ns.arm is None else load_arm_spec(ns.arm)
    phys = ArmPhysics.from_vehicle(vspec, arm=arm)
    backend = MujocoArmBackend(physics=phys, control_dt_s=ns.dt_s, step_physics=False)
    backend.configure(arm)  # checks dt against the physics step
    backend.activate()
    substeps = round(ns.dt_s / phys.dt_s)
    sync_every = max(1, round(0.005 / phys.dt_s))

    session = bus.open()
    vk = keys.VehicleKeys(bus.vehicle_id)
    inbox = _Inbox()
    sensor_block = None if not bus.realtime else False  # real time: sensor streams drop rather than block
    pub_meas = declare_publisher(session, vk.arm_measurement, block=sensor_block)
    pub_clock = declare_publisher(session, vk.sim_clock, block=sensor_block)
    pub_tick = declare_publisher(session, vk.sim_tick)
    guards = [GuardedSubscriber(session, keys.pattern(keys.SIM_ACK, bus.vehicle_id), inbox.on_ack),
              GuardedSubscriber(session, vk.arm_actuators, inbox.on_actuators)]
    watcher = watch_alive(session, bus.vehicle_id, inbox.on_alive)
    token = declare_alive(session, bus.vehicle_id, NODE_ID)
    tick = 1
    status = StatusPublisher(session, bus.vehicle_id, NODE_ID, guards, lambda: (phys.time_s, tick), ns.status_period_s)
    log.info("sim %s: vehicle %s, %s, dt %g s, awaiting %s", bus.vehicle_id, vspec.name, "real time" if bus.realtime else "lockstep",
             ns.dt_s, ",".join(awaited) or "nobody")
    round_trips: list[float] = []
    stale = misses = 0
    applied_tick = 0
    try:
        if not bus.realtime and awaited:
            t0 = time.monotonic()
            with inbox.cond:
                while not set(awaited) <= inbox.alive:
                    if stop.is_set():
                        return 0
                    if time.monotonic() - t0 > ns.start_timeout_s:
                        log.error("awaited nodes %s not there after %g s (alive: %s)", sorted(set(awaited) - inbox.alive), ns.start_timeout_s, sorted(inbox.alive))
                        return 1
                    inbox.cond.wait(0.05)
                inbox.left.clear()
            log.info("all awaited nodes alive after %.2f s: ticking", time.monotonic() - t0)
        next_wall = time.monotonic()
        while not stop.is_set() and (ns.max_ticks <= 0 or tick <= ns.max_ticks):
            t_s = phys.time_s
            meas = backend.read()
            pub_meas.put(m.encode(keys.ARM_MEASUREMENT, m.arm_measurement_to_msg(meas, tick)))
            pub_clock.put(m.encode_clock(t_s))
            sent = time.monotonic()
            pub_tick.put(m.encode(keys.SIM_TICK, m.tick_msg(tick, t_s, ns.dt_s, awaited, realtime=bus.realtime)))
            if bus.realtime:
                next_wall += ns.dt_s
                delay = next_wall - time.monotonic()
                if delay > 0:
                    stop.wait(delay)
                elif delay < -10 * ns.dt_s:
                    next_wall = time.monotonic()  # far behind (a stall): resynchronise rather than race
                with inbox.cond:
                    misses += sum(1 for a in awaited if inbox.acked.get(a, 0) < tick)
                    act = inbox.actuators
            else:
                with inbox.cond:
                    # every awaited node's ack N, and the actuator command tagged N when its publisher is awaited:
                    # the arm node publishes it before its ack, but the two may take different routes (a
                    # direct link and one brokered by another peer), so the ack alone does not prove it is here
                    def complete(n: int = tick) -> bool:
                        if not all(inbox.acked.get(a, 0) >= n for a in awaited):
                            return False
                        return ns.actuators_from not in awaited or (inbox.actuators is not None and inbox.actuators[0] >= n)

                    while not complete():
                        if inbox.left and any(a in inbox.left for a in awaited):
                            gone = [a for a in awaited if a in inbox.left]
                            log.error("awaited node %s left at tick %d (t = %.3f s): lockstep cannot continue", ",".join(gone), tick, t_s)
                            return 1
                        if stop.is_set():
                            return 0
                        if time.monotonic() - sent > ns.ack_timeout_s:
                            late = [a for a in awaited if inbox.acked.get(a, 0) < tick] or [f"{ns.actuators_from} (arm/actuators)"]
                            log.error("no ack for tick %d (t = %.3f s) from %s within %g s: lockstep cannot continue", tick, t_s, ",".join(late), ns.ack_timeout_s)
                            return 1
                        inbox.cond.wait(0.05)
                    if awaited:
                        round_trips.append(max(inbox.ack_wall[a] for a in awaited) - sent)
                    act = inbox.actuators
            if act is not None and act[0] != applied_tick:
                if bus.realtime or act[0] == tick:
                    backend.write(act[1])  # sets the setpoints (step_physics=False); the physics steps below
                    applied_tick = act[0]
                else:
                    stale += 1
                    if stale <= 5:
                        log.warning("tick %d: the actuator command is tagged %d (last applied %d): ignored", tick, act[0], applied_tick)
                    # lockstep: a command tagged for another tick is ignored, the last one applied stays
            for i in range(substeps):
                if i % sync_every == 0:
                    phys.sync_tape_properties()
                phys.step()
            tick += 1
            status.poll()
    finally:
        if round_trips:
            rt = np.array(round_trips) * 1e6
            log.info("tick -> acks round trip over %d ticks: median %.0f us, p99 %.0f us, max %.0f us", len(rt), np.median(rt), np.percentile(rt, 99), rt.max())
        summary = {"ticks": tick - 1, "sim_time_s": phys.time_s, "stale_actuators": stale, "deadline_misses": misses,
                   "round_trip_median_us": float(np.median(round_trips) * 1e6) if round_trips else None,
                   "round_trip_p99_us": float(np.percentile(round_trips, 99) * 1e6) if round_trips else None}
        print(json.dumps({"sim_summary": summary}), flush=True)
        token.undeclare()
        watcher.undeclare()
        for g in guards:
            g.close()
        session.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the test stand's simulator node; returns the exit code."""
    return run_node(build_parser, run, NODE_ID, argv)


if __name__ == "__main__":
    raise SystemExit(main())
