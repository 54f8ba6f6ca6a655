"""A scenario over the bus (``tapearm up``): the vehicle side and a recorder as separate processes on loopback,
the companion computer's nodes (the mission, the arm driver) in this one: the one tick loop over Zenoh.

This process hosts the bus (it listens on a free loopback port; the nodes connect to it, scouting off)
and runs the companion side: the :class:`~aerial_tapearm.scenario.mission_node.MissionSide` and
:class:`~aerial_tapearm.nodes.arm.ArmSide` participants, the same ones ``tapearm run`` runs in memory,
composed in one process as a ROS 2 component container composes nodes (what one publishes reaches the
other in memory; the vehicle side's samples come over Zenoh). The arm driver runs as its own node
process instead when a restart names it (``--restart arm@...``: a process to kill) and with the arm's
motors (hardware in the loop). Each control tick the vehicle side publishes its state; the mission and
the arm answer it; the vehicle side steps one control period, its autopilot's rate loop inside it. It
writes the same ``summary.json`` as ``tapearm run``: in lockstep the same numbers (the participants
compute with the same inputs in the same order; only the wall time differs), with
``"run": {"transport": "bus", ...}``.

Node processes (their output in ``out/nodes/<node>.log``):

- ``sim``: ``python -m aerial_tapearm.nodes.sim --scenario FILE --await arm,mission`` (physics, sensors, autopilot);
- ``arm`` (only when restarted, or on the motors): ``python -m aerial_tapearm.nodes.arm --driver-config
  out/nodes/driver_config.json --commander mission``;
- ``recorder``: every key into ``out/bus.mcap`` (unless ``record=False``).

``restarts`` kill a node (SIGKILL) at a simulated time and start it again after a wall-clock delay: in
lockstep the vehicle side waits for it (``--rejoin-timeout-s``) and publishes the tick again, the arm
node re-activates at the measured configuration, and the mission starts the running step again when the
arm comes back with a fresh driver.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from aerial_tapearm.children import die_with_parent
from aerial_tapearm.errors import TapeArmError, UserError
from aerial_tapearm.nodes.common import GIL_SWITCH_INTERVAL_S
from aerial_tapearm.scenario.mission import RunResult
from aerial_tapearm.scenario.spec import ScenarioSpec

MISSION_NODE = "mission"
START_TIMEOUT_S = 90.0  # wall time the nodes get to start and the first tick to come
REJOIN_TIMEOUT_S = 60.0  # how long the sim waits for a node that left (restarts)
TICK_TIMEOUT_S = 5.0  # longest wall wait for the next tick once the nodes run (outside restarts)
ARM_TICK_TIMEOUT_S = 5.0  # the arm driver reports its peer lost after this long without a tick, wall s
ARM_COMMAND_TIMEOUT_S = 0.2  # the arm driver holds after this long without a command while moving, s (tapearm node arm's default)
STOP_TIMEOUT_S = 15.0


@dataclass(frozen=True)
class Restart:
    """Kill a node at a simulated time and start it again.

    Attributes:
        node: ``arm`` or ``recorder``.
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
        if r.node not in ("arm", "recorder"):
            raise UserError(f"--restart {text!r}: the node must be arm or recorder (the sim and the mission own the run; the autopilot runs in the sim)")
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
                                         stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True, preexec_fn=die_with_parent)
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
    autopilot_bin: str | None = None,
    autopilot_instance: int = 0,
    arm_hardware: dict[str, str] | None = None,
    gcs: str | None = None,
    gcs_signing_key: str | None = None,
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
        autopilot_bin: The SITL binary when ``spec.autopilot.kind`` is px4 or ardupilot (else the
            environment, else PATH); the sim node starts it.
        autopilot_instance: Its SITL instance (ports move with it).
        arm_hardware: Hardware in the loop: the arm node drives the real arm (``{"port": ..., "baud": ...,
            "calibration": ..., "hardware": ...}``, the Dynamixel backend's options; port required) on the
            sim's ticks, and the simulated arm follows its measured configuration. Needs ``timing="realtime"``.
        gcs: Also run the MAVLink arm node (component 169) on this link to a ground station (``udpout:HOST:PORT``...).
            Without it, a SITL autopilot gets the node on its payload link (ground stations reach the arm through
            the autopilot's routing: :func:`~aerial_tapearm.autopilot.base.payload_links`).
        gcs_signing_key: A key file: that link is MAVLink 2 signed.

    Returns:
        The result; ``summary`` is what summary.json holds.

    Raises:
        UserError: A bad argument. A node that cannot start or dies is reported in the summary's ``failure``.
    """
    from aerial_tapearm.autopilot.base import AUTOPILOTS, payload_links
    from aerial_tapearm.bus import keys
    from aerial_tapearm.bus.session import open_session
    from aerial_tapearm.bus.zenoh_transport import ZenohTransport
    from aerial_tapearm.nodes.loop import NodeExit, run_alone
    from aerial_tapearm.scenario.mission_node import MISSION_NODE as MISSION_ID
    from aerial_tapearm.scenario.mission_node import MissionSide
    from aerial_tapearm.scenario.runner import autopilot_summary, facts_of, mission_for

    if timing not in ("lockstep", "realtime"):
        raise UserError(f"timing {timing!r}: use lockstep or realtime")
    if arm_hardware is not None and timing != "realtime":
        raise UserError("--arm-backend dynamixel: hardware in the loop runs in real time (--timing realtime); the motors do not wait for the simulation")
    if not spec.path or not Path(spec.path).is_file():
        raise UserError(f"scenario {spec.name!r} has no file the nodes can load (got {spec.path!r})")
    keys.check_id(vehicle_id, "vehicle_id")
    out = Path(out_dir)
    nodes_dir = out / "nodes"
    nodes_dir.mkdir(parents=True, exist_ok=True)
    wall0 = time.perf_counter()
    facts = facts_of(spec)  # from the spec files alone: this process compiles no model
    mission = mission_for(spec, facts, out, progress)
    (nodes_dir / "driver_config.json").write_text(facts.driver_config().to_json() + "\n", encoding="utf-8")

    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    common = ["--vehicle-id", vehicle_id, "--connect", endpoint, "--listen", "tcp/127.0.0.1:0", "--timing", timing]
    scen = str(Path(spec.path).resolve())
    sim_args = [*common, "--scenario", scen, "--seed", str(spec.seed), "--await", f"arm,{MISSION_ID}", "--rejoin-timeout-s", str(REJOIN_TIMEOUT_S),
                "--start-timeout-s", str(START_TIMEOUT_S), "--ack-timeout-s", str(REJOIN_TIMEOUT_S)]
    if not spec.autopilot.feedforward:
        sim_args.append("--no-feedforward")
    sim_args += ["--autopilot", spec.autopilot.kind, "--autopilot-instance", str(autopilot_instance), "--out", str(out.resolve())]
    if autopilot_bin:
        sim_args += ["--autopilot-bin", str(Path(autopilot_bin).expanduser().resolve())]
    arm_process = arm_hardware is not None or any(r.node == "arm" for r in restarts or [])
    nodes: dict[str, _Node] = {"sim": _Node("sim", sim_args, nodes_dir / "sim.log")}
    if arm_process:
        nodes["arm"] = _Node("arm", [*common, "--driver-config", str(nodes_dir / "driver_config.json"), "--commander", MISSION_ID,
                                     "--tick-timeout-s", str(ARM_TICK_TIMEOUT_S), *_hardware_args(arm_hardware)], nodes_dir / "arm.log")
    if gcs:
        signing = ["--signing-key", str(Path(gcs_signing_key).resolve())] if gcs_signing_key else []
        nodes["mavlink"] = _Node("mavlink_arm", [*common, "--gcs", gcs, "--driver-config", str(nodes_dir / "driver_config.json"), *signing],
                                 nodes_dir / "mavlink.log")
    elif spec.autopilot.kind in AUTOPILOTS:
        # the arm as a payload of the autopilot: ground stations on its links reach component 169 through its routing
        link, _ = payload_links(spec.autopilot.kind, autopilot_instance)
        nodes["mavlink"] = _Node("mavlink_arm", [*common, "--autopilot-link", link, "--driver-config", str(nodes_dir / "driver_config.json")],
                                 nodes_dir / "mavlink.log")
    if record:
        nodes["recorder"] = _Node("recorder", [*common[:6], "--out", str(out / "bus.mcap")], nodes_dir / "recorder.log")
    pending = sorted(restarts or [], key=lambda r: r.at_s)
    for r in pending:
        if r.node not in nodes:
            raise UserError(f"--restart {r.node}@{r.at_s:g}: no {r.node} node in this run")
    for f in nodes_dir.glob("*.log"):
        f.unlink()

    transport = ZenohTransport(open_session(connect=[], listen=[endpoint]), vehicle_id, close_session=True)
    side = MissionSide(mission, node_id=MISSION_ID)
    companion: list[Any] = [side]
    if not arm_process:  # the arm driver beside the mission, as tapearm node arm would run it
        from aerial_tapearm.nodes.arm import ArmSide, load_driver_config
        from aerial_tapearm.vehicle.spec import load_vehicle_spec

        companion.append(ArmSide(load_vehicle_spec(spec.vehicle).arm, load_driver_config(str(nodes_dir / "driver_config.json"), ARM_COMMAND_TIMEOUT_S),
                                 commander=MISSION_ID, tick_timeout_s=ARM_TICK_TIMEOUT_S))

    def say(msg: str, *a: Any) -> None:
        if log is not None:
            log.info(msg, *a)

    restart_log: list[dict[str, Any]] = []
    failure = ""
    last_progress = [time.monotonic(), 0]
    wait_budget = [START_TIMEOUT_S]

    def supervise() -> None:
        """Between ticks: restarts due, nodes that died, a run that stopped ticking."""
        t_s = side.last_t_s
        while pending and side.answered and t_s >= pending[0].at_s - 1e-9:
            r = pending.pop(0)
            node = nodes[r.node]
            say("restart: killing %s at t = %.3f s", r.node, t_s)
            node.kill()
            t_kill = time.monotonic()
            time.sleep(r.down_s)
            node.start()
            restart_log.append({"node": r.node, "killed_at_s": t_s, "down_wall_s": time.monotonic() - t_kill})
            wait_budget[0] = REJOIN_TIMEOUT_S + START_TIMEOUT_S
        dead = [n for n in nodes.values() if n.proc is not None and n.proc.poll() is not None]
        if dead:
            n = dead[0]
            raise NodeExit(1, f"the {n.name} node exited with code {n.proc.returncode} at t = {t_s:.3f} s (see {n.log_path}):\n{n.tail()}")  # type: ignore[union-attr]
        if side.answered != last_progress[1]:
            last_progress[:] = [time.monotonic(), side.answered]
            wait_budget[0] = TICK_TIMEOUT_S if not restart_log else REJOIN_TIMEOUT_S + START_TIMEOUT_S
        elif time.monotonic() - last_progress[0] > wait_budget[0]:
            raise NodeExit(1, f"no tick from the sim within {wait_budget[0]:g} s after tick {side.answered} (see {nodes['sim'].log_path}):\n{nodes['sim'].tail()}")

    stop = threading.Event()
    # this process is the mission's node: as in every node (nodes/common.py), a woken loop must not wait
    # milliseconds for the interpreter while Zenoh's threads deliver
    switch = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    try:
        for n in nodes.values():
            n.start()
        say("bus on %s: nodes %s", endpoint, ", ".join(nodes))
        run_alone(companion, transport, stop, on_idle=supervise, after_step=supervise)
    except NodeExit as exc:
        failure = str(exc)
    except TapeArmError as exc:
        failure = f"mission error: {exc}"
    finally:
        sys.setswitchinterval(switch)
        mission.close()
        for name in ("sim", "mavlink", "arm", "recorder"):
            if name in nodes:
                nodes[name].stop()
        transport.close()
    if failure:
        mission.fail(failure)
    wall = time.perf_counter() - wall0
    sim_summary = _sim_summary(nodes["sim"].log_path)
    ap = autopilot_summary(spec, facts)
    if ap is not None and sim_summary and sim_summary.get("autopilot"):
        ap |= sim_summary.pop("autopilot")  # what the sim node knew of the autopilot it ran (a SITL's version and commands)
    extra = {"run": {"transport": "bus", "timing": timing, "vehicle_id": vehicle_id, "endpoint": endpoint, "autopilot": ap,
                     "arm_backend": "dynamixel" if arm_hardware is not None else "simulation",
                     "nodes": {n.name: {"starts": n.starts, "exit_codes": n.exit_codes, "log": f"nodes/{n.log_path.name}"} for n in nodes.values()},
                     "companion_process": [p.node_id for p in companion],
                     "restarts": restart_log, "sim": sim_summary, "mission_late_ticks": side.late_ticks}}
    arts = {"bus_log": "bus.mcap"} if record else {}
    return mission.finish(side.last_t_s, wall, plots=plots, extra=extra, artifacts=arts)


def _hardware_args(arm_hardware: dict[str, str] | None) -> list[str]:
    """The arm node's arguments for hardware in the loop (none without it)."""
    if arm_hardware is None:
        return []
    if not arm_hardware.get("port"):
        raise UserError("--arm-backend dynamixel needs --port (the motors' serial device, or the path tapearm arm emulate printed)")
    args = ["--backend", "dynamixel", "--hil"]
    for key in ("port", "baud", "calibration", "hardware"):
        if arm_hardware.get(key):
            args += [f"--{key}", str(arm_hardware[key])]
    return args


def _sim_summary(path: Path) -> dict[str, Any] | None:
    """The sim node's closing JSON line, if it wrote one."""
    try:
        for line in reversed(path.read_text(encoding="utf-8", errors="replace").splitlines()):
            if line.startswith('{"sim_summary"'):
                return dict(json.loads(line)["sim_summary"])
    except (OSError, ValueError):
        return None
    return None
