"""The arm driver: one contract suite over every backend, and the driver's own rules (limits, redundancy, watchdog).

The backends: ``mock`` and ``mujoco`` in process, and ``bus``: :class:`~aerial_tapearm.nodes.bus_backend.BusArmBackend`
talking over real Zenoh on loopback (multicast and gossip scouting off, one explicit free ``tcp/127.0.0.1``
port) to a fresh ``python -m aerial_tapearm.nodes.sim`` subprocess per test, in lockstep: the test
declares the ``arm`` liveliness token on the backend's session, so the sim awaits it, and every
``driver.update`` consumes the sim's tick N and acks it, so the sim steps exactly one tick per update.
The subprocess is killed in the fixture's teardown whatever the test did.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from aerial_tapearm.arm.backend import ArmBackend, BackendUnavailable, make_backend
from aerial_tapearm.arm.driver import ArmDriver, CommandRefused, DriverConfig, Gripper, Mode
from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.arm.tape import bend_statics
from aerial_tapearm.children import die_with_parent

DT_S = 0.01


def _backend_params() -> list:
    params = [pytest.param("mock", id="mock")]
    if importlib.util.find_spec("aerial_tapearm.sim.arm_backend") is not None:
        params.append(pytest.param("mujoco", id="mujoco"))
        if importlib.util.find_spec("zenoh") is not None:
            params.append(pytest.param("bus", id="bus", marks=pytest.mark.slow))  # a sim node process per test
    if importlib.util.find_spec("dynamixel_sdk") is not None:
        params.append(pytest.param("dynamixel", id="dynamixel", marks=pytest.mark.slow))  # the emulated motors in real time
    return params


# Tolerances per backend: the mock mirrors commands exactly, so lengths match to 1e-6 m, and its angle
# is the commanded cable geometry's, which still carries the bend loop's decaying correction (0.05 deg);
# MuJoCo is physics (drive servo stiffness, joint compliance, the loop's settling), see the backend.
# The bus backend's other side is the sim node node, the same MuJoCo test stand (MujocoArmBackend on
# vehicles/test_stand, the same arm spec, the same 10 ms tick), so it has MuJoCo's tolerances, no looser.
TOL = {"mock": {"length_m": 1e-6, "theta_deg": 0.05}, "mujoco": {"length_m": 0.01, "theta_deg": 1.0}}
TOL["bus"] = TOL["mujoco"]
# The Dynamixel backend runs the real dynamixel-sdk against the emulator on a pty (aerial_tapearm/hardware/emulator.py,
# its clock stepped one tick per sync write): lengths come from encoder counts (0.06 mm a count on the tape rollers) and a
# first-order lag of 20 ms, the angle from the two spools' counts through the exact routing (0.07 mm a count over the
# 2 cm cable offset is about 0.1 deg): 1 mm and 0.3 deg.
TOL["dynamixel"] = {"length_m": 1e-3, "theta_deg": 0.3}

BUS_VEHICLE_ID = "driver_contract"
BUS_START_S = 60.0  # longest wait for the sim node to start (imports, MuJoCo model) on a loaded machine, wall s
BUS_WAIT_S = 20.0  # longest wall wait for one tick (the sim's ack timeout too): generous, nothing is timed by it


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _SimStand:
    """A lockstep ``sim node`` subprocess listening on ``endpoint`` only (it connects nowhere), output in a file."""

    def __init__(self, tmp_path: Path) -> None:
        self.endpoint = f"tcp/127.0.0.1:{_free_port()}"
        config = tmp_path / "sim.json5"  # the CLI cannot clear the default file's connect endpoint (7447): a file can
        config.write_text(json.dumps({"mode": "peer", "connect": {"endpoints": []}, "listen": {"endpoints": [self.endpoint]},
                                      "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}))
        self.log_path = tmp_path / "sim.log"
        self._log = self.log_path.open("w")
        args = ["--vehicle-id", BUS_VEHICLE_ID, "--config", str(config), "--timing", "lockstep", "--await", "arm",
                "--dt-s", str(DT_S), "--ack-timeout-s", str(BUS_WAIT_S), "--start-timeout-s", str(BUS_START_S)]
        self.proc = subprocess.Popen([sys.executable, "-m", "aerial_tapearm.nodes.sim", *args], stdout=self._log,
                                     stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED="1"), preexec_fn=die_with_parent)

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def wait_listening(self) -> None:
        """Until the sim has opened its session (its first log line after that), so a peer can connect."""
        t0 = time.monotonic()
        while f"sim {BUS_VEHICLE_ID}: vehicle" not in self.output():
            if self.proc.poll() is not None:
                raise AssertionError(f"sim node exited ({self.proc.returncode}) before listening:\n{self.output()}")
            if time.monotonic() - t0 > BUS_START_S:
                raise AssertionError(f"sim node not listening after {BUS_START_S} s (wall):\n{self.output()}")
            time.sleep(0.02)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        self._log.close()


@pytest.fixture()
def bus_backend(tmp_path: Path, arm_spec: ArmSpec) -> Iterator[ArmBackend]:
    """A :class:`BusArmBackend` in lockstep with a fresh sim node subprocess, its first tick waiting; the process is always killed."""
    from aerial_tapearm.bus.session import declare_alive

    sim = _SimStand(tmp_path)
    backend = token = None
    try:
        sim.wait_listening()
        backend = make_backend("bus", vehicle_id=BUS_VEHICLE_ID, connect=[sim.endpoint], listen=[], ack_node="arm",
                               read_timeout_s=BUS_WAIT_S, control_dt_s=DT_S)
        backend.configure(arm_spec)  # subscribe first: the sim starts ticking when the token appears
        # The token on the backend's own session (as the arm node does): its declaration follows the
        # subscribers' on the one link, so the sim cannot publish tick 1 before they are there.
        token = declare_alive(backend._session, BUS_VEHICLE_ID, "arm")
        if backend.wait_tick(BUS_START_S) is None:
            raise AssertionError(f"no tick from sim node within {BUS_START_S} s (wall):\n{sim.output()}")
        yield backend
        assert sim.proc.poll() is None, f"sim node exited ({sim.proc.returncode}) during the test:\n{sim.output()}"
        sim.stop()
        # Lockstep, one tick per update: no tick skipped or repeated, every actuator command applied at its
        # own tick, and the sim stepped one tick more than the driver answered (it steps tick N with the
        # answers to N - 1; the last answer may have been in flight when SIGTERM came: one fewer).
        lines = [json.loads(x) for x in sim.output().splitlines() if x.startswith('{"sim_summary"')]
        assert lines, sim.output()
        summary = lines[-1]["sim_summary"]
        answered = backend.tick.tick
        assert (backend.ticks_skipped, backend.ticks_stale, summary["stale_actuators"]) == (0, 0, 0), (summary, sim.output())
        assert summary["ticks"] in (answered, answered + 1), (summary, answered)
    finally:
        sim.stop()
        if token is not None:
            token.undeclare()
        if backend is not None:
            backend.close()


@pytest.fixture()
def dynamixel_backend(arm_spec: ArmSpec) -> Iterator[ArmBackend]:
    """A :class:`DynamixelBackend` over the real dynamixel-sdk, talking on a pty to a fresh emulator of the arm's
    motors (a thread, stepped one tick per sync write), calibrated with the emulator's true zeros. Afterwards: no
    motor went past the travel limits the backend derives from the spec (one count of slack)."""
    from aerial_tapearm.hardware.dynamixel_spec import load_dynamixel_spec
    from aerial_tapearm.hardware.emulator import DynamixelEmulator

    switch = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # the SDK polls the port while the emulator thread answers: hand the interpreter over quickly
    emu = DynamixelEmulator(arm_spec, load_dynamixel_spec(arm=arm_spec), step_s=DT_S)
    backend = None
    try:
        port = emu.start()
        # rx_timeout_ms: the emulator thread may answer later than the SDK's 34 ms on a loaded machine
        backend = make_backend("dynamixel", port=port, calibration=emu.true_calibration, rx_timeout_ms=150.0)
        yield backend
        for m in emu.hw.motors:
            if m.drives == "gripper":
                continue
            lim, (lo, hi) = emu.map.travel_limits(m), emu.travel_extremes_m()[m.name]
            slack = abs(emu.map.metres_per_count(m))
            assert lim.low - slack <= lo and hi <= lim.high + slack, (m.name, lo, hi, lim)
    finally:
        if backend is not None:
            backend.close()
        emu.stop()
        sys.setswitchinterval(switch)


@pytest.fixture(params=_backend_params())
def backend_name(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture()
def backend(backend_name: str, request: pytest.FixtureRequest) -> ArmBackend:
    """The backend under test: a new one per test (for ``bus``, a new sim node process)."""
    if backend_name in ("bus", "dynamixel"):
        return request.getfixturevalue(f"{backend_name}_backend")
    return make_backend(backend_name, dt_s=DT_S) if backend_name == "mock" else make_backend(backend_name, control_dt_s=DT_S)


def make_driver(backend: str | ArmBackend, spec: ArmSpec, **cfg) -> ArmDriver:
    """An activated driver over ``backend`` (a backend, or the name of an in-process one), the watchdog off unless asked for."""
    if isinstance(backend, str):
        backend = make_backend(backend, dt_s=DT_S) if backend == "mock" else make_backend(backend, control_dt_s=DT_S)
    config = DriverConfig(**({"command_timeout_s": None} | cfg))
    driver = ArmDriver(spec, backend, config)
    driver.activate()
    return driver


def run_until_arrived(driver: ArmDriver, t_max_s: float) -> list:
    states = []
    for _ in range(int(t_max_s / DT_S)):
        s = driver.update(DT_S)
        states.append(s)
        if s.arrived and driver.mode is Mode.HOLD:
            break
    return states


def settle(driver: ArmDriver, t_s: float) -> list:
    return [driver.update(DT_S) for _ in range(int(t_s / DT_S))]


def test_activate_starts_holding_the_stowed_configuration(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    d = make_driver(backend, arm_spec)
    s = settle(d, 0.2)[-1]
    tol = TOL[backend_name]
    assert d.mode is Mode.HOLD
    assert s.l1_m == pytest.approx(arm_spec.geometry.l1_initial_m, abs=tol["length_m"])
    assert s.l2_m == pytest.approx(arm_spec.geometry.l2_initial_m, abs=tol["length_m"])
    assert math.degrees(s.theta_rad) == pytest.approx(0.0, abs=tol["theta_deg"])
    assert all(math.isfinite(v) for v in (s.tip_x_m, s.tip_y_m, s.cable_left_m, s.cable_right_tension_n))


def test_joint_move_arrives_within_rate_and_acceleration_limits(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    d = make_driver(backend, arm_spec)
    goal = (0.5, 0.3, math.radians(20.0))
    d.command_joint(*goal)
    states = run_until_arrived(d, 30.0)
    states += settle(d, 4.0)  # the bend-angle loop's integrator settles in a few seconds
    s = states[-1]
    tol = TOL[backend_name]
    assert s.arrived
    assert s.l1_m == pytest.approx(goal[0], abs=tol["length_m"])
    assert s.l2_m == pytest.approx(goal[1], abs=tol["length_m"])
    assert math.degrees(s.theta_rad) == pytest.approx(20.0, abs=tol["theta_deg"])
    # The reference never exceeds the spec's rate limits (1% for the discrete differences).
    ref = np.array([[x.reference_l1_m + x.reference_l2_m, -x.reference_l2_m, x.reference_theta_rad] for x in states])
    rates = np.abs(np.diff(ref, axis=0)) / DT_S
    lim = arm_spec.limits
    assert rates[:, 0].max() <= lim.extension_rate_max_m_s * 1.01
    assert rates[:, 1].max() <= lim.node_rate_max_m_s * 1.01
    assert rates[:, 2].max() <= math.radians(lim.bend_rate_max_deg_s) * 1.01


def test_stationary_bend_point_keeps_l1(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    """The paper's Fig. 7a: l2 shortens while l1 stays (within 5 mm, the issue's demonstration threshold)."""
    d = make_driver(backend, arm_spec)
    d.command_joint(0.4, 0.6, math.radians(15.0))
    run_until_arrived(d, 40.0)
    settle(d, 1.0)
    d.command_joint(0.4, 0.25, math.radians(15.0))
    states = run_until_arrived(d, 30.0) + settle(d, 1.0)
    l1 = np.array([s.l1_m for s in states])
    assert np.max(np.abs(l1 - 0.4)) < 0.005
    assert states[-1].l2_m == pytest.approx(0.25, abs=TOL[backend_name]["length_m"])


def test_constant_theta_retraction(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    """The paper's Fig. 6a: theta held at 22 deg (within 1.5 deg) while the tape retracts until l1 = l1_min."""
    d = make_driver(backend, arm_spec)
    d.command_joint(0.6, 0.3, math.radians(22.0))
    run_until_arrived(d, 40.0)
    settle(d, 1.5)
    d.constant_theta_extension(-0.1)
    states = []
    for _ in range(int(10.0 / DT_S)):
        states.append(d.update(DT_S))
        d.keepalive()
    theta = np.degrees([s.theta_rad for s in states])
    assert np.max(np.abs(theta - 22.0)) < 1.5
    assert states[-1].l1_m == pytest.approx(arm_spec.geometry.l1_min_m, abs=TOL[backend_name]["length_m"] + 1e-3)


def test_refused_commands_change_nothing(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    d = make_driver(backend, arm_spec)
    before = settle(d, 0.1)[-1]
    for cmd, fragment in (
        (lambda: d.command_joint(0.5, 0.5, math.radians(54.0)), "hinge limit"),
        (lambda: d.command_joint(0.05, 0.5, 0.0), "l1_min"),
        (lambda: d.command_joint(4.0, 4.0, 0.0), "tape available"),
        (lambda: d.command_task(2.0, 0.2), "unreachable"),
        (lambda: d.command_rates(0.0, 0.0, math.radians(90.0)), "bend rate"),
    ):
        with pytest.raises(CommandRefused, match=fragment):
            cmd()
    after = settle(d, 0.2)[-1]
    assert d.mode is Mode.HOLD
    assert after.reference_l1_m == pytest.approx(before.reference_l1_m)
    assert after.reference_l2_m == pytest.approx(before.reference_l2_m)


def test_watchdog_holds_on_stale_commands_and_resumes(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    d = make_driver(backend, arm_spec, command_timeout_s=0.3)
    d.command_rates(0.05, 0.0, 0.0)
    states = settle(d, 1.5)
    assert "command_stale" in states[-1].faults
    assert d.mode is Mode.HOLD
    stale_l1 = states[-1].reference_l1_m
    settle(d, 0.5)
    assert d.state.reference_l1_m == pytest.approx(stale_l1)  # held
    d.command_rates(0.05, 0.0, 0.0)
    s = d.update(DT_S)
    assert "command_stale" not in s.faults
    for _ in range(20):
        d.keepalive()
        s = d.update(DT_S)
    assert s.reference_l1_m > stale_l1


def test_stow_straightens_then_retracts(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    d = make_driver(backend, arm_spec)
    d.command_joint(0.5, 0.2, math.radians(-25.0))
    run_until_arrived(d, 30.0)
    d.stow()
    states = run_until_arrived(d, 60.0) + settle(d, 1.0)
    g = arm_spec.geometry
    tol = TOL[backend_name]
    assert states[-1].l1_m == pytest.approx(g.l1_initial_m, abs=tol["length_m"])
    assert states[-1].l2_m == pytest.approx(g.l2_initial_m, abs=tol["length_m"])
    assert math.degrees(states[-1].theta_rad) == pytest.approx(0.0, abs=tol["theta_deg"])
    # straightened before retracting: by the time l1 has shrunk by 10 cm, the bend is gone
    first_retract = next(s for s in states if s.reference_l1_m < 0.4)
    assert abs(first_retract.reference_theta_rad) < 1e-9


def test_gripper_commands_reach_the_backend(backend_name: str, backend: ArmBackend, arm_spec: ArmSpec) -> None:
    d = make_driver(backend, arm_spec)
    d.grab()
    s = settle(d, 0.5)[-1]
    assert s.gripper in (Gripper.CLOSED, Gripper.HOLDING)
    d.release()
    s = settle(d, 0.5)[-1]
    assert s.gripper is Gripper.OPEN


# ---------------------------------------------------------------- driver rules (backend-independent)


def test_redundancy_rule_unloaded_takes_min_angle(arm_spec: ArmSpec) -> None:
    d = make_driver("mock", arm_spec)
    l1, l2, th = d.plan_task(0.229, 0.838)
    assert l1 == pytest.approx(arm_spec.geometry.l1_min_m)


def test_redundancy_rule_loaded_moves_node_down_and_holds(arm_spec: ArmSpec) -> None:
    """With 0.35 kg in the gripper 0.12 m to the side, 1.2 m below the base, the min-angle configuration's long
    distal column would buckle under the cables' pull; the rule moves the node down until both sections hold
    (the cables pull the proximal section towards the spools too, so it cannot go all the way down)."""
    d = make_driver("mock", arm_spec, payload_kg=0.35)
    d.grab()
    x, y = 0.12, 1.2
    l1, l2, th = d.plan_task(x, y)
    assert l1 > arm_spec.geometry.l1_min_m + 0.05
    s = bend_statics(arm_spec, l2, th, tip_mass_kg=arm_spec.mass.tip_mount_kg + 0.35, l1_m=l1, other_cable_tension_n=d.config.pretension_n)
    assert s.distal_cable_pull_n <= s.buckling_load_n / 1.5
    assert s.proximal_cable_pull_n <= s.proximal_buckling_load_n / 1.5
    assert s.tension_n <= arm_spec.limits.cable_tension_max_n
    # and the min-angle configuration is indeed one the tape cannot hold
    with pytest.raises(CommandRefused, match="distal tape would buckle"):
        d.plan_task(x, y, l1_m=arm_spec.geometry.l1_min_m)


def test_long_loaded_bend_buckles_the_proximal_section(arm_spec: ArmSpec) -> None:
    """0.2 kg on a 0.3 m distal section bent 40 deg at the end of a 1.8 m proximal one: the cable's pull of
    about 30 N on the proximal tape, towards the spools, is far beyond its buckling load (pi^2 EI / l1^2, about
    7 N, plus what hangs below the node): refused."""
    d = make_driver("mock", arm_spec, payload_kg=0.2)
    d.grab()
    th = math.radians(40.0)
    with pytest.raises(CommandRefused, match="proximal tape would buckle"):
        d.plan_task(0.3 * math.sin(th), 1.8 + 0.3 * math.cos(th), l1_m=1.8)


def test_no_configuration_holds_is_refused_with_reasons(arm_spec: ArmSpec) -> None:
    d = make_driver("mock", arm_spec, payload_kg=0.2)
    d.grab()
    with pytest.raises(CommandRefused, match="no configuration .* holds the load"):
        d.plan_task(0.6, 1.0)


def test_a_backend_that_stops_the_arm_is_followed(arm_spec: ArmSpec) -> None:
    """While a backend reports ``arm_stopped`` (it holds the motors itself), the driver drops its motion and holds
    its reference at the measurement, so nothing jumps when the stop clears; commands meanwhile are dropped."""
    from aerial_tapearm.arm.backend import ARM_STOPPED
    from aerial_tapearm.arm.backends.mock import MockBackend

    class Stopping(MockBackend):
        stopped = False

        def read(self):  # type: ignore[override]
            meas = super().read()
            return dataclasses.replace(meas, faults=meas.faults | {ARM_STOPPED}) if self.stopped else meas

        def write(self, command) -> None:  # type: ignore[override]
            if not self.stopped:  # a stopped backend ignores commands, as the Dynamixel backend does
                super().write(command)

    backend = Stopping(dt_s=DT_S)
    d = make_driver(backend, arm_spec)
    d.command_joint(0.5, 0.3, math.radians(10.0))
    settle(d, 1.0)
    assert d.mode is Mode.MOVE
    backend.stopped = True
    s = d.update(DT_S)
    assert d.mode is Mode.HOLD and ARM_STOPPED in s.faults
    assert (s.reference_l1_m, s.reference_l2_m, s.reference_theta_rad) == pytest.approx((s.l1_m, s.l2_m, s.theta_rad), abs=1e-9)
    d.command_joint(0.2, 0.2, 0.0)
    s = d.update(DT_S)
    assert d.mode is Mode.HOLD and s.reference_l1_m == pytest.approx(s.l1_m, abs=1e-9)
    backend.stopped = False
    held = settle(d, 0.5)
    assert all(x.reference_l1_m == pytest.approx(s.l1_m, abs=1e-9) for x in held)  # holds where it stopped, no jump


def test_unknown_backend_names_known_ones() -> None:
    with pytest.raises(BackendUnavailable, match="mock"):
        make_backend("warp_drive")


def test_driver_imports_neither_mujoco_nor_zenoh() -> None:
    import subprocess
    import sys

    code = (
        "import sys; import aerial_tapearm.arm.driver, aerial_tapearm.arm.backend, aerial_tapearm.arm.backends.mock;"
        "bad = [m for m in ('mujoco', 'zenoh') if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
