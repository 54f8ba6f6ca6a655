"""A scenario over the bus (``tapearm up``): the simulator, the arm driver, the flight controller and a recorder as
separate processes on loopback, the scenario's :class:`~aerial_tapearm.scenario.mission.Mission` in this one.

This process hosts the bus (it listens on a free loopback port; the nodes connect to it, scouting off)
and is the ``mission`` node: each control tick it waits for the tick's state (``vehicle/odometry``,
``arm/wrench``, ``sim/ground_truth``, and the arm's ``arm/joint_states`` + ``arm/status`` of the previous
control tick), lets the mission decide, publishes the arm commands (``arm/command``, tagged with the tick,
numbered within it), the setpoint (``vehicle/setpoint``, with the motor enable) and its ack. It writes the
same ``summary.json`` as ``tapearm run``: in lockstep the same numbers (the nodes compute with the same
inputs in the same order; only the wall time differs), with ``"run": {"transport": "bus", ...}`` added.

Node processes (their output in ``out/nodes/<node>.log``):

- ``sim``: ``python -m aerial_tapearm.nodes.sim --scenario FILE --await arm,vehicle,mission``;
- ``arm``: ``python -m aerial_tapearm.nodes.arm --driver-config out/nodes/driver_config.json --commander mission``;
- ``vehicle`` (a flying vehicle): ``python -m aerial_tapearm.nodes.vehicle --scenario FILE --carried-mass-kg M``;
- ``recorder``: every key into ``out/bus.mcap`` (unless ``record=False``).

``restarts`` kill a node (SIGKILL) at a simulated time and start it again after a wall-clock delay: in
lockstep the sim waits for it (``--rejoin-timeout-s``), the arm node holds while a peer is gone and
re-activates at the measured configuration, and the mission starts the running step again when the arm
comes back with a fresh driver.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from aerial_tapearm.control.flight import Setpoint
from aerial_tapearm.errors import TapeArmError, UserError
from aerial_tapearm.nodes.common import Mailbox
from aerial_tapearm.scenario.mission import RunResult, TickView
from aerial_tapearm.scenario.spec import ScenarioSpec

MISSION_NODE = "mission"
START_TIMEOUT_S = 90.0  # wall time the nodes get to start and the first tick to come
REJOIN_TIMEOUT_S = 60.0  # how long the sim waits for a node that left (restarts)
INPUT_TIMEOUT_S = 5.0  # longest wait for one tick's inputs once the tick is here (wall)
STOP_TIMEOUT_S = 15.0
REALTIME_INPUT_WAIT_S = 0.003
REALTIME_START_GRACE_S = 1.0  # real time: simulated time during which a tick without all its state is skipped  # real time: how long the mission waits for a tick's inputs before using the latest


@dataclass(frozen=True)
class Restart:
    """Kill a node at a simulated time and start it again.

    Attributes:
        node: ``arm`` or ``vehicle`` (or ``recorder``).
        at_s: Simulated time of the kill, s.
        down_s: Wall time it stays down before it is started again, s.
    """

    node: str
    at_s: float
    down_s: float = 0.5

    @classmethod
    def parse(cls, text: str) -> Restart:
        """``NODE@AT_S`` or ``NODE@AT_S:DOWN_S`` (the command line's ``--restart``)."""
        try:
            node, _, rest = text.partition("@")
            at, _, down = rest.partition(":")
            r = cls(node.strip(), float(at), float(down) if down else 0.5)
        except ValueError:
            raise UserError(f"--restart {text!r}: expected NODE@AT_S[:DOWN_S], e.g. arm@5.0:0.5") from None
        if r.node not in ("arm", "vehicle", "recorder"):
            raise UserError(f"--restart {text!r}: the node must be arm, vehicle or recorder (the sim and the mission own the run)")
        if not (math.isfinite(r.at_s) and r.at_s >= 0 and math.isfinite(r.down_s) and 0 <= r.down_s <= 30):
            raise UserError(f"--restart {text!r}: AT_S must be >= 0 and DOWN_S within [0, 30] s")
        return r


def free_port() -> int:
    """A TCP port free on the loopback interface now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class _Node:
    name: str
    args: list[str]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    starts: int = 0
    exit_codes: list[int] = field(default_factory=list)

    def start(self) -> None:
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        with self.log_path.open("ab") as f:
            self.proc = subprocess.Popen([sys.executable, "-m", f"aerial_tapearm.nodes.{self.name}", *self.args],
                                         stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        self.starts += 1

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.exit_codes.append(self.proc.wait())

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> None:
        p = self.proc
        if p is None or p.poll() is not None:
            if p is not None and p.returncode is not None and (not self.exit_codes or self.starts > len(self.exit_codes)):
                self.exit_codes.append(p.returncode)
            return
        p.send_signal(signal.SIGINT)
        try:
            self.exit_codes.append(p.wait(timeout_s))
        except subprocess.TimeoutExpired:
            p.kill()
            self.exit_codes.append(p.wait())

    def tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


class _Inbox(Mailbox):
    """What the mission's subscribers deliver."""

    def __init__(self) -> None:
        super().__init__(64)
        self.tick: tuple[int, int, float, tuple[str, ...]] | None = None
        self.odom: dict[int, Any] = {}
        self.wrench: dict[int, Any] = {}
        self.truth: dict[int, Any] = {}
        self.js: dict[int, Any] = {}
        self.status: dict[int, Any] = {}
        self.on_odom = self.stamped(self.odom)
        self.on_wrench = self.stamped(self.wrench)

    @staticmethod
    def _ns(stamp: Any) -> int:
        return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

    def on_tick(self, _key: str, t: Any) -> None:
        if MISSION_NODE not in t.awaited:
            return
        with self.cond:
            self.tick = (t.tick, t.stamp_ns, t.t_s, t.awaited)
            self.cond.notify_all()

    def on_truth(self, _key: str, msg: Any) -> None:
        from aerial_tapearm.bus.messages import ground_truth_from_msg

        tick, truth = ground_truth_from_msg(msg)
        with self.cond:
            self.keep(self.truth, tick, truth)
            self.cond.notify_all()

    def on_js(self, _key: str, msg: Any) -> None:
        with self.cond:
            self.keep(self.js, self._ns(msg.header.stamp), msg, first=True)  # an arm that holds re-publishes its last state
            self.cond.notify_all()

    def on_status(self, _key: str, msg: Any) -> None:
        with self.cond:
            self.keep(self.status, int(msg.tick), msg, first=True)
            self.cond.notify_all()


def run_over_bus(
    spec: ScenarioSpec,
    out_dir: str | Path,
    *,
    timing: str = "lockstep",
    vehicle_id: str = "sim0",
    record: bool = True,
    restarts: list[Restart] | None = None,
    plots: bool = True,
    progress: TextIO | None = None,
    log: Any = None,
) -> RunResult:
    """Run a scenario with every node a process on loopback; see the module docstring.

    Args:
        spec: The scenario (its file must exist: the nodes load it by path).
        out_dir: Where ``summary.json``, ``log.mcap``, ``bus.mcap``, the plots and ``nodes/*.log`` go.
        timing: ``lockstep`` (deterministic; the same summary as ``tapearm run``) or ``realtime``.
        vehicle_id: The vehicle id in every key.
        record: Run the recorder node (``bus.mcap``).
        restarts: Nodes to kill and start again during the run.
        plots: Write the PNG plots.
        progress: Stream for the progress bar (shown only on a terminal).
        log: A ``logging.Logger`` for what happens to the nodes (None: quiet).

    Returns:
        The result; ``summary`` is what summary.json holds.

    Raises:
        UserError: A bad argument. A node that cannot start or dies is reported in the summary's ``failure``.
    """
    from aerial_tapearm.bus import keys
    from aerial_tapearm.bus import messages as m
    from aerial_tapearm.bus.guard import GuardedSubscriber
    from aerial_tapearm.bus.session import declare_alive, declare_publisher, open_session
    from aerial_tapearm.scenario.runner import mission_for
    from aerial_tapearm.sim.cosim import CoSimulation

    if timing not in ("lockstep", "realtime"):
        raise UserError(f"timing {timing!r}: use lockstep or realtime")
    if not spec.path or not Path(spec.path).is_file():
        raise UserError(f"scenario {spec.name!r} has no file the nodes can load (got {spec.path!r})")
    keys.check_id(vehicle_id, "vehicle_id")
    out = Path(out_dir)
    nodes_dir = out / "nodes"
    nodes_dir.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    # the world as the sim node builds it: the driver's configuration and the controller's nominal load come from it
    world_sim = CoSimulation(spec.vehicle, spec.world, seed=spec.seed)
    mission = mission_for(spec, world_sim, out, progress)
    flying = world_sim.has_vehicle
    (nodes_dir / "driver_config.json").write_text(world_sim.driver_config().to_json() + "\n", encoding="utf-8")
    carried = world_sim.vehicle.nominal_carried_mass_kg if world_sim.vehicle is not None else 0.0
    del world_sim

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    common = ["--vehicle-id", vehicle_id, "--connect", endpoint, "--listen", "tcp/127.0.0.1:0", "--timing", timing]
    scen = str(Path(spec.path).resolve())
    awaited = ["arm", MISSION_NODE] + (["vehicle"] if flying else [])
    nodes: dict[str, _Node] = {
        "sim": _Node("sim", [*common, "--scenario", scen, "--seed", str(spec.seed), "--await", ",".join(awaited),
                             "--rejoin-timeout-s", str(REJOIN_TIMEOUT_S), "--start-timeout-s", str(START_TIMEOUT_S),
                             "--ack-timeout-s", str(REJOIN_TIMEOUT_S)], nodes_dir / "sim.log"),
        "arm": _Node("arm", [*common, "--driver-config", str(nodes_dir / "driver_config.json"), "--commander", MISSION_NODE,
                             "--watch", "vehicle" if flying else "", "--tick-timeout-s", "5"], nodes_dir / "arm.log"),
    }
    if flying:
        nodes["vehicle"] = _Node("vehicle", [*common, "--scenario", scen, "--carried-mass-kg", repr(carried), "--commander", MISSION_NODE],
                                 nodes_dir / "vehicle.log")
    if record:
        nodes["recorder"] = _Node("recorder", [*common[:6], "--out", str(out / "bus.mcap")], nodes_dir / "recorder.log")
    pending = sorted(restarts or [], key=lambda r: r.at_s)
    for r in pending:
        if r.node not in nodes:
            raise UserError(f"--restart {r.node}@{r.at_s:g}: no {r.node} node in this run")
    for f in nodes_dir.glob("*.log"):
        f.unlink()

    session = open_session(connect=[], listen=[endpoint])
    vk = keys.VehicleKeys(vehicle_id)
    inbox = _Inbox()
    guards = [GuardedSubscriber(session, vk.sim_tick, inbox.on_tick, decoder=lambda k, p, s: m.decode_tick_fast(p, s)),
              GuardedSubscriber(session, vk.arm_wrench, inbox.on_wrench, decoder=lambda k, p, s: m.decode_wrench_fast(p, s)),
              GuardedSubscriber(session, vk.sim_ground_truth, inbox.on_truth),
              GuardedSubscriber(session, vk.arm_joint_states, inbox.on_js),
              GuardedSubscriber(session, vk.arm_status, inbox.on_status)]
    if flying:
        guards.append(GuardedSubscriber(session, vk.vehicle_odometry, inbox.on_odom, decoder=lambda k, p, s: m.decode_odometry_sample(p, s)))
    pub_cmd = declare_publisher(session, vk.arm_command)
    pub_sp = declare_publisher(session, vk.vehicle_setpoint)
    pub_ack = declare_publisher(session, vk.ack(MISSION_NODE))
    last_setpoint: list[bytes] = []

    def on_query(query: Any) -> None:  # a vehicle node that (re)starts asks for the setpoint in force
        if last_setpoint:
            query.reply(vk.vehicle_setpoint, last_setpoint[-1])

    queryable = session.declare_queryable(vk.vehicle_setpoint, on_query)
    token = declare_alive(session, vehicle_id, MISSION_NODE)

    def say(msg: str, *a: Any) -> None:
        if log is not None:
            log.info(msg, *a)

    if timing == "realtime" and flying and log is not None:
        log.warning("real time with a flying vehicle: its 2 ms rate loop over the bus may not keep up with the wall clock on this machine (docs/bus.md)")
    for n in nodes.values():
        n.start()
    say("bus on %s: nodes %s", endpoint, ", ".join(nodes))
    restart_log: list[dict[str, Any]] = []
    answered = 0
    prev_control: tuple[int, int] | None = None  # (tick, stamp ns) of the previous control tick
    last_updates = -1
    last_view_t = 0.0
    realtime = timing == "realtime"
    failure = ""
    try:
        while True:
            wait_s = START_TIMEOUT_S if answered == 0 else REJOIN_TIMEOUT_S + START_TIMEOUT_S
            deadline = time.monotonic() + wait_s
            sim_node = nodes["sim"]
            with inbox.cond:
                while (inbox.tick is None or inbox.tick[0] == answered) and time.monotonic() < deadline:
                    if sim_node.proc is not None and sim_node.proc.poll() is not None:
                        break
                    inbox.cond.wait(0.1)
                tick = inbox.tick
            if tick is None or tick[0] == answered:
                code = sim_node.proc.poll() if sim_node.proc is not None else None
                failure = f"the sim node exited with code {code}" if code is not None else f"no tick from the sim within {wait_s:g} s"
                failure += f" (see {sim_node.log_path}):\n{sim_node.tail()}"
                break
            if tick[0] < answered:
                failure = f"the sim restarted (tick {tick[0]} after {answered}): a scenario cannot continue in a new simulation"
                break
            k, t_ns, t_s, _awaited = tick
            dead = [n for n in nodes.values() if n.proc is not None and n.proc.poll() is not None]
            if dead:
                n = dead[0]
                failure = f"the {n.name} node exited with code {n.proc.returncode} at t = {t_s:.3f} s (see {n.log_path}):\n{n.tail()}"  # type: ignore[union-attr]
                break
            while pending and t_s >= pending[0].at_s - 1e-9:
                r = pending.pop(0)
                node = nodes[r.node]
                say("restart: killing %s at t = %.3f s", r.node, t_s)
                node.kill()
                t_kill = time.monotonic()
                time.sleep(r.down_s)
                node.start()
                restart_log.append({"node": r.node, "killed_at_s": t_s, "down_wall_s": time.monotonic() - t_kill})
            need_prev = prev_control is not None
            # lockstep: the tick's inputs will come; real time: take what is there after a short wait
            grace = time.monotonic() + (INPUT_TIMEOUT_S if not realtime else REALTIME_INPUT_WAIT_S)

            def ready() -> bool:
                if t_ns not in inbox.wrench or k not in inbox.truth or (flying and t_ns not in inbox.odom):
                    return False
                return not need_prev or (prev_control[0] in inbox.status and prev_control[1] in inbox.js)  # type: ignore[index]

            with inbox.cond:
                while not ready() and time.monotonic() < grace:
                    inbox.cond.wait(0.05)
                complete = ready()
                wrench = inbox.wrench.get(t_ns) or (inbox.wrench[max(inbox.wrench)] if inbox.wrench else None)
                truth = inbox.truth.get(k) or (inbox.truth[max(inbox.truth)] if inbox.truth else None)
                sample = (inbox.odom.get(t_ns) or (inbox.odom[max(inbox.odom)] if inbox.odom else None)) if flying else None
                status = js = None
                if need_prev:
                    status = inbox.status.get(prev_control[0]) or (inbox.status[max(inbox.status)] if inbox.status else None)  # type: ignore[index]
                    js = inbox.js.get(prev_control[1]) or (inbox.js[max(inbox.js)] if inbox.js else None)  # type: ignore[index]
            if wrench is None or truth is None or (flying and sample is None) or (need_prev and (status is None or js is None)):
                if realtime and t_s < REALTIME_START_GRACE_S:
                    answered = k  # real time, starting up: the first states may not all be here yet
                    continue
                failure = f"tick {k} (t = {t_s:.3f} s): its state did not arrive within {INPUT_TIMEOUT_S if not realtime else REALTIME_INPUT_WAIT_S:g} s"
                break
            if not complete and not realtime:
                say("tick %d: some inputs late; using the latest", k)
            arm_state = m.arm_state_from_msgs(js, status) if need_prev else None
            if status is not None:
                # a fresh driver counts from 0 (in real time a status of an older tick may come after a newer one)
                if last_updates >= 0 and int(status.updates) < last_updates and int(status.updates) <= 1:
                    say("the arm's driver restarted (updates %d -> %d): the running step starts again", last_updates, int(status.updates))
                    mission.restart_step()
                last_updates = int(status.updates)
            view = TickView(tick=k, t_s=t_s, arm=arm_state, vehicle=sample, wrench=wrench, truth=truth)
            last_view_t = t_s
            out_cmd = mission.tick(view)
            if out_cmd is None:
                break
            n_cmd = len(out_cmd.commands)
            for i, c in enumerate(out_cmd.commands):
                pub_cmd.put(m.encode_arm_command_fast(c, t_s, k, i, n_cmd))
            sp = Setpoint(np.array(out_cmd.setpoint_world_m), velocity_world_m_s=np.array(out_cmd.setpoint_velocity_world_m_s))
            payload = m.encode(keys.VEHICLE_SETPOINT, m.setpoint_to_msg(t_s, sp, k, out_cmd.motors_enabled))
            last_setpoint[:] = [payload]
            pub_sp.put(payload)
            pub_ack.put(m.encode_ack_fast(k, t_s, MISSION_NODE))
            answered = k
            prev_control = (k, t_ns)
    except TapeArmError as exc:
        failure = f"mission error: {exc}"
    finally:
        mission.close()
        for name in ("sim", "arm", "vehicle", "recorder"):
            if name in nodes:
                nodes[name].stop()
        token.undeclare()
        queryable.undeclare()
        for g in guards:
            g.close()
        session.close()
    if failure:
        mission.fail(failure)
    wall = time.perf_counter() - wall0
    sim_summary = _sim_summary(nodes["sim"].log_path)
    extra = {"run": {"transport": "bus", "timing": timing, "vehicle_id": vehicle_id, "endpoint": endpoint,
                     "nodes": {n.name: {"starts": n.starts, "exit_codes": n.exit_codes, "log": f"nodes/{n.log_path.name}"} for n in nodes.values()},
                     "restarts": restart_log, "sim": sim_summary}}
    arts = {"bus_log": "bus.mcap"} if record else {}
    return mission.finish(last_view_t, wall, plots=plots, extra=extra, artifacts=arts)


def _sim_summary(path: Path) -> dict[str, Any] | None:
    """The sim node's closing JSON line, if it wrote one."""
    try:
        for line in reversed(path.read_text(encoding="utf-8", errors="replace").splitlines()):
            if line.startswith('{"sim_summary"'):
                return dict(json.loads(line)["sim_summary"])
    except (OSError, ValueError):
        return None
    return None
