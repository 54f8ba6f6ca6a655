"""The arm driver: one controller for every backend (simulation, hardware, mock).

It takes commands in joint space (l1, l2, theta), task space (tip x, y in the arm plane) or rates,
plans smooth motions within the spec's rate and acceleration limits, closes the loop on the measured
bend angle (which sags under load), keeps a small pretension on both cables, refuses what the tape
cannot hold, and holds the arm when commands go stale. It imports neither MuJoCo nor Zenoh.

Motion is planned in actuator space (q1 tape growth, q2 node travel, theta): every motion is a straight
line there, so the paper's coordination laws come out of it: a goal with the same l1 keeps the bend
point stationary while l2 changes (q1 dot = -q2 dot), and a goal with the same theta holds the bend
angle while the tape extends or retracts (both cables follow the length, from the exact routing).

Redundancy rule for a task-space target given without l1 or theta: walk the target's family of
configurations from the minimum-|theta| end (node at l1_min, long distal section) towards the node-down
end (short distal section) and take the first configuration whose statics hold with margin: cable
tension times ``planning_margin`` <= the limit, and the cables' pull on the distal tape at most
1 / (``buckling_safety_factor`` x ``planning_margin``) of its buckling load (the pull at which it buckles,
directed at the node's guides, with the load's weight as it is: docs/tape.md), and the same for the
proximal tape, which the cables pull towards the spools on their way from the base to the node. Unloaded, that is the minimum-|theta| configuration;
carrying a load at a bend it moves the node down, shortening the distal column the cable compresses.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np

from aerial_tapearm.arm import ik
from aerial_tapearm.arm.backend import ARM_STOPPED, TAPE_FOLD, ActuatorCommand, ArmBackend, ArmMeasurement
from aerial_tapearm.arm.kinematics import (
    KinematicLimits,
    cables_exact_scalar,
    inputs_from_lengths,
    lengths_from_inputs,
)
from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.arm.tape import GRAVITY_M_S2, BendStatics, bend_statics
from aerial_tapearm.errors import UnreachableError, UserError

STATICS_MEMO_SIZE = 64  # configurations whose statics the driver keeps (a streamed goal asks the same one every tick)


class RefusalReason(enum.Enum):
    """Why the driver refused a command (the ``reason`` of :class:`CommandRefused`, ``last_refusal_code`` on ``arm/status``)."""

    NOT_FINITE = "not_finite"  # a value is NaN or infinite
    BAD_REQUEST = "bad_request"  # the command contradicts itself (l1 and theta both given)
    UNREACHABLE = "unreachable"  # no configuration of the arm reaches the target
    HINGE_LIMIT = "hinge_limit"  # theta beyond the hinge limit less its soft margin
    L1_MINIMUM = "l1_minimum"  # l1 below l1_min (the tape must exit the node)
    L2_MINIMUM = "l2_minimum"  # l2 below l2_min
    TAPE_LENGTH = "tape_length"  # l1 + l2 beyond the tape available
    CABLE_TENSION = "cable_tension"  # the bend needs more cable tension than the limit
    DISTAL_BUCKLING = "distal_buckling"  # the cables' compression would buckle the distal section
    PROXIMAL_BUCKLING = "proximal_buckling"  # ... or the proximal section
    NO_CONFIGURATION_HOLDS = "no_configuration_holds"  # every configuration reaching the target fails a check above
    RATE_LIMIT = "rate_limit"  # a commanded rate beyond the arm's
    NOT_ACTIVE = "not_active"  # the driver cannot take commands now (not active, a peer lost)
    FOLD = "fold"  # the tape has folded: no further extension until it recovers (retracting is allowed)


class CommandRefused(UserError):
    """The driver refuses a command; the message says why (which limit, by how much).

    Args:
        message: One line with the numbers.
        reason: The reason code.
        numbers: The numbers behind it, by name with its unit (``{"theta_deg": 61.2, "limit_deg": 52.0}``).
    """

    def __init__(self, message: str, reason: RefusalReason = RefusalReason.BAD_REQUEST, numbers: dict[str, float] | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.numbers = dict(numbers or {})


class Mode(enum.Enum):
    """What the driver is doing."""

    IDLE = "idle"  # not activated
    HOLD = "hold"  # holding the reference still
    MOVE = "move"  # following a planned motion to a goal
    RATE = "rate"  # following commanded rates


class Gripper(enum.Enum):
    """The gripper's state as the driver knows it."""

    OPEN = "open"
    CLOSED = "closed"  # closed with nothing sensed between the fingers
    HOLDING = "holding"  # closed on an object


@dataclass(frozen=True)
class DriverConfig:
    """Tuning of the driver (not of the arm: the arm's limits are in its spec).

    Attributes:
        command_timeout_s: Hold when no command arrives for this long while moving, s (None: never).
        theta_kp: Proportional gain of the bend-angle loop, rad of cable-geometry correction per rad of error.
            Low enough that the loop holds with its commands taking effect a control period after the
            measurement they answer, as over the seam (docs/bus.md): at 0.5 the stowed arm's bend
            oscillated at 14 Hz there, the cables pulling 20 N in turn; the integral does the tracking.
        theta_ki_per_s: Integral gain of the bend-angle loop, 1/s.
        theta_kd_s_per_kg_m2: Derivative gain of the bend-angle loop per unit of the inertia carried
            about the pinch (tip mount, tool and payload at l2 + tool length), s/(kg m^2): the gain, in rad
            of correction per rad/s of rate error, damps the swing of a loaded distal section and fades
            for a light one (0.3 s for 0.3 kg at 0.5 m).
        theta_rate_filter_hz: Cut-off of the low-pass on the measured bend rate the derivative uses, Hz
            (well below the control rate, so the tension-only cables do not chatter).
        theta_correction_max_deg: Largest correction the loop may add, deg.
        pretension_n: Tension kept on the slack cable so the joint is held both ways, N.
        pretension_gain_m_per_n_s: Rate at which both cables shorten per newton of missing pretension, m/(N s).
        pretension_take_up_max_m: Largest common shortening the pretension loop may apply, m.
        payload_kg: Mass of the object the gripper carries when holding, for the statics checks, kg.
        buckling_safety_factor: Required ratio of a section's buckling load to the cables' pull on it.
        gravity_arm_m_s2: Gravity in the arm plane (x, y), m/s^2; (0, 9.81) is the arm hanging down.
        goal_tolerance_m: Distance in actuator space at which a motion counts as arrived, m (rad for theta).
        family_samples: Configurations tried along a target's family by the redundancy rule.
        tool_length_m: Task-space targets are for the tool point this far beyond the tip mount along
            the distal axis (a gripper's grasp point), m. The tool extends link 2 rigidly, so the
            kinematics stay those of the paper with l2 + tool_length_m.
        tool_mass_kg: Mass of the tool at the tip (a gripper), counted in the statics checks, kg.
        planning_margin: The redundancy rule asks this much more margin (on tension and on buckling)
            than a command must have, so a configuration it picks stays acceptable while the target
            moves a little (a tracked reach from a drifting vehicle).
    """

    command_timeout_s: float | None = 0.2
    theta_kp: float = 0.1
    theta_ki_per_s: float = 1.0
    theta_kd_s_per_kg_m2: float = 4.0
    theta_rate_filter_hz: float = 5.0
    theta_correction_max_deg: float = 15.0
    pretension_n: float = 0.5
    pretension_gain_m_per_n_s: float = 0.002
    pretension_take_up_max_m: float = 0.01
    payload_kg: float = 0.0
    buckling_safety_factor: float = 1.5
    gravity_arm_m_s2: tuple[float, float] = (0.0, GRAVITY_M_S2)
    goal_tolerance_m: float = 1e-4
    family_samples: int = 64
    tool_length_m: float = 0.0
    tool_mass_kg: float = 0.0
    planning_margin: float = 1.15

    def to_json(self) -> str:
        """The configuration as JSON (floats written exactly: ``from_json`` gives back the same values)."""
        import json

        return json.dumps(dataclasses.asdict(self), indent=2)

    @classmethod
    def from_json(cls, text: str, source: str = "<driver config>") -> DriverConfig:
        """A configuration from :meth:`to_json`'s JSON; missing fields keep their defaults.

        Raises:
            SpecError: Not a JSON object, an unknown field, or a value of the wrong kind (names the field).
        """
        import json

        from aerial_tapearm.errors import SpecError

        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SpecError(source, "<file>", f"is not JSON: {exc}") from None
        if not isinstance(data, dict):
            raise SpecError(source, "<file>", "must hold one JSON object of DriverConfig fields")
        known = {f.name: f for f in dataclasses.fields(cls)}
        out: dict[str, object] = {}
        for k, v in data.items():
            if k not in known:
                raise SpecError(source, k, f"is not a driver setting; known: {', '.join(known)}")
            if k == "gravity_arm_m_s2":
                if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
                    raise SpecError(source, k, "must be [x, y] in m/s^2")
                out[k] = (float(v[0]), float(v[1]))
            elif k == "command_timeout_s" and v is None:
                out[k] = None
            elif k == "family_samples":
                if not isinstance(v, int) or v < 2:
                    raise SpecError(source, k, "must be an integer >= 2")
                out[k] = v
            else:
                if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                    raise SpecError(source, k, f"must be a finite number, got {v!r}")
                out[k] = float(v)
        return cls(**out)  # type: ignore[arg-type]


@dataclass(frozen=True)
class ArmState:
    """The driver's state estimate, published every tick.

    Attributes:
        t_s: Time of the underlying measurement, s.
        mode: What the driver is doing.
        l1_m, l2_m, theta_rad: Measured configuration.
        l1_rate_m_s, l2_rate_m_s, theta_rate_rad_s: Measured rates.
        tip_x_m, tip_y_m: Tip position in the arm plane from the measured configuration, m.
        reference_l1_m, reference_l2_m, reference_theta_rad: The reference being tracked.
        cable_left_m, cable_right_m: Measured cable lengths, m.
        cable_left_tension_n, cable_right_tension_n: Measured cable tensions, N.
        gripper: Gripper state.
        faults: Active faults (``command_stale``, ``cable_overtension``, ``fold``: the tape has folded, backend faults).
        arrived: True when the last motion goal has been reached by the reference.
        last_refusal_code: The :class:`RefusalReason` value of the last command refused ("" none yet).
        last_refusal: Its message, with the numbers.
    """

    t_s: float
    mode: Mode
    l1_m: float
    l2_m: float
    theta_rad: float
    l1_rate_m_s: float
    l2_rate_m_s: float
    theta_rate_rad_s: float
    tip_x_m: float
    tip_y_m: float
    reference_l1_m: float
    reference_l2_m: float
    reference_theta_rad: float
    cable_left_m: float
    cable_right_m: float
    cable_left_tension_n: float
    cable_right_tension_n: float
    gripper: Gripper
    faults: frozenset[str] = field(default_factory=frozenset)
    arrived: bool = True
    last_refusal_code: str = ""
    last_refusal: str = ""


@dataclass
class _Motion:
    """A straight-line motion in (q1, q2, theta) with a 1-D trapezoidal speed profile along it."""

    goal: np.ndarray
    speed: float = 0.0  # along the path, in normalised units per s
    speed_cap: float = math.inf  # cruise speed cap that stretches the motion to a wanted duration


class ArmDriver:
    """The arm driver. Call :meth:`update` once per control tick.

    Args:
        spec: The arm spec (limits, geometry).
        backend: The backend that moves the arm.
        config: Driver tuning.
    """

    def __init__(self, spec: ArmSpec, backend: ArmBackend, config: DriverConfig | None = None) -> None:
        self.spec = spec
        self.backend = backend
        self.config = config or DriverConfig()
        g = spec.geometry
        self.limits = KinematicLimits.from_spec(spec)
        lim = spec.limits
        self._theta_cmd_max = math.radians(g.hinge_limit_deg - lim.hinge_soft_margin_deg)
        self._statics_memo: dict[tuple[float, float, float | None, float], BendStatics] = {}
        # per-axis limits in (q1, q2, theta)
        self._vmax = np.array([lim.extension_rate_max_m_s, lim.node_rate_max_m_s, math.radians(lim.bend_rate_max_deg_s)])
        self._amax = np.array([lim.extension_accel_max_m_s2, lim.node_accel_max_m_s2, 4.0 * math.radians(lim.bend_rate_max_deg_s)])
        self._ref = np.zeros(3)
        self._ref_vel = np.zeros(3)
        self._rate_cmd = np.zeros(3)
        self._motion: _Motion | None = None
        self._queue: list[np.ndarray] = []
        self._mode = Mode.IDLE
        self._theta_integral = 0.0
        self._theta_rate_f = 0.0
        self._take_up_m = 0.0
        self._gripper_closed = False
        self._last_command_t: float | None = None
        self._t = 0.0
        self._faults: set[str] = set()
        self._last_meas: ArmMeasurement | None = None
        self._last_state: ArmState | None = None
        self._plan_carrying: bool | None = None
        self._last_refusal: CommandRefused | None = None

    def note_refusal(self, exc: CommandRefused) -> None:
        """Remember a refused command: its reason is the state's ``last_refusal_code`` / ``last_refusal`` from now on."""
        self._last_refusal = exc

    # ----------------------------------------------------------------- lifecycle
    def activate(self) -> ArmState:
        """Configure and activate the backend; the reference starts at the measured configuration."""
        self.backend.configure(self.spec)
        self.backend.activate()
        meas = self.backend.read()
        self._t = meas.t_s
        self._ref = self._q_from_config(meas.l1_m, meas.l2_m, meas.theta_rad)
        self._ref_vel[:] = 0.0
        self._mode = Mode.HOLD
        self._last_command_t = meas.t_s
        self._last_meas = meas
        self._write(meas, 0.0)
        self._last_state = self._state(meas)
        return self._last_state

    def deactivate(self) -> None:
        """Stop and deactivate the backend."""
        self.backend.deactivate()
        self._mode = Mode.IDLE

    # ----------------------------------------------------------------- commands
    def command_joint(self, l1_m: float, l2_m: float, theta_rad: float, duration_s: float | None = None) -> None:
        """Move to a configuration. Re-sending the current goal only refreshes the watchdog.

        Args:
            l1_m, l2_m, theta_rad: The goal.
            duration_s: Take at least this long (slower than the limits allow), s; None: as fast as allowed.

        Raises:
            CommandRefused: Outside a limit or a load the tape cannot hold.
        """
        self._check_config(l1_m, l2_m, theta_rad)
        self._check_fold(l1_m + l2_m)
        goal = self._q_from_config(l1_m, l2_m, theta_rad)
        self._touch()
        if self._mode is Mode.MOVE and self._motion is not None and np.allclose(goal, self._motion.goal, atol=1e-12) and not self._queue:
            return
        self._queue = []
        self._start_motion(goal, duration_s)

    def plan_task(self, x_m: float, y_m: float, l1_m: float | None = None, theta_rad: float | None = None, carrying: bool | None = None) -> tuple[float, float, float]:
        """The configuration the driver would use for a tip target (see the module's redundancy rule).

        Args:
            x_m, y_m: Tool-point target in the arm plane, m.
            l1_m: Use this proximal length (then theta follows).
            theta_rad: Use this bend angle (then l1 follows).
            carrying: Plan for the payload in the gripper (True), without it (False), or as the gripper
                is now (None). Plan a reach for an object as carrying, so the arm can hold it once grasped.

        Returns:
            (l1_m, l2_m, theta_rad).

        Raises:
            CommandRefused: Unreachable, or no configuration holds the load.
        """
        self._plan_carrying = carrying
        try:
            tool = self.config.tool_length_m
            lim = replace(self.limits, theta_max_rad=self._theta_cmd_max, l2_min_m=self.limits.l2_min_m + tool, length_max_m=self.limits.length_max_m + tool)
            try:
                if l1_m is not None and theta_rad is not None:
                    raise CommandRefused("give l1 or theta for a task-space target, not both", RefusalReason.BAD_REQUEST)
                if l1_m is not None:
                    c = ik.solve_given_l1(x_m, y_m, l1_m, lim)
                elif theta_rad is not None:
                    c = ik.solve_given_theta(x_m, y_m, theta_rad, lim)
                else:
                    l1c, l2c, thc = self._choose_from_family(x_m, y_m, lim)
                    return l1c, l2c, thc
            except UnreachableError as exc:
                raise CommandRefused(str(exc), RefusalReason.UNREACHABLE) from None
            out = (float(c.l1_m), float(c.l2_m) - tool, float(c.theta_rad))
            self._check_config(*out)
            return out
        finally:
            self._plan_carrying = None

    def command_task(self, x_m: float, y_m: float, l1_m: float | None = None, theta_rad: float | None = None) -> tuple[float, float, float]:
        """Move the tip to (x, y) in the arm plane; returns the chosen configuration (see :meth:`plan_task`)."""
        cfg = self.plan_task(x_m, y_m, l1_m, theta_rad)
        self.command_joint(*cfg)
        return cfg

    def command_rates(self, l1_rate_m_s: float, l2_rate_m_s: float, theta_rate_rad_s: float) -> None:
        """Move at given rates of (l1, l2, theta), acceleration-limited; stops at the limits.

        ``command_rates(0, v, 0)`` is the paper's stationary bend point; ``command_rates(v, 0, 0)`` extends
        or retracts the proximal section at constant theta.
        """
        for name, v in (("l1_rate_m_s", l1_rate_m_s), ("l2_rate_m_s", l2_rate_m_s), ("theta_rate_rad_s", theta_rate_rad_s)):
            if not math.isfinite(v):
                raise CommandRefused(f"{name} = {v} is not a finite number", RefusalReason.NOT_FINITE)
        q1d = l1_rate_m_s + l2_rate_m_s
        q2d = -l2_rate_m_s
        self._rate_cmd = np.array([q1d, q2d, theta_rate_rad_s])
        over = np.abs(self._rate_cmd) > self._vmax * (1 + 1e-9)
        if over.any():
            names = np.array(["tape growth q1 rate", "node rate", "bend rate"])[over]
            raise CommandRefused(f"rate beyond the arm's limit: {', '.join(names)} (limits {self._vmax[0]:g} m/s, {self._vmax[1]:g} m/s, {math.degrees(self._vmax[2]):g} deg/s)",
                                 RefusalReason.RATE_LIMIT)
        if q1d > 0.0:
            self._check_fold(math.inf)
        self._touch()
        self._motion = None
        self._queue = []
        self._mode = Mode.RATE

    def stationary_bend(self, l2_rate_m_s: float) -> None:
        """The paper's stationary bend point: change l2 at a rate with l1 and theta held."""
        self.command_rates(0.0, l2_rate_m_s, 0.0)

    def constant_theta_extension(self, extension_rate_m_s: float) -> None:
        """The paper's constant bend angle while the tape grows (positive) or retracts (negative)."""
        self.command_rates(extension_rate_m_s, 0.0, 0.0)

    def hold(self) -> None:
        """Stop where the reference is (decelerating within the limits) and hold."""
        self._touch()
        self._queue = []
        self._rate_cmd[:] = 0.0
        self._mode = Mode.RATE  # decelerate to zero rate, then HOLD

    def stow(self) -> None:
        """Straighten at the current lengths, then retract to the stowed (initial) configuration."""
        g = self.spec.geometry
        l1, l2, _ = self._config_from_q(self._ref)
        self._touch()
        first = self._q_from_config(l1, l2, 0.0)
        self._start_motion(first)
        self._queue = [self._q_from_config(g.l1_initial_m, g.l2_initial_m, 0.0)]

    def grab(self) -> None:
        """Close the gripper."""
        self._touch()
        self._gripper_closed = True

    def release(self) -> None:
        """Open the gripper."""
        self._touch()
        self._gripper_closed = False

    def keepalive(self) -> None:
        """Refresh the stale-command watchdog without changing the command."""
        self._touch()

    # ----------------------------------------------------------------- the tick
    def update(self, dt_s: float) -> ArmState:
        """Run one control tick: read, advance the reference, close the loops, write.

        Args:
            dt_s: Time since the previous tick, s.

        Returns:
            The state estimate.
        """
        meas = self.backend.read()
        self._t = meas.t_s
        self._last_meas = meas
        if self._mode is Mode.IDLE:
            self._last_state = self._state(meas)
            return self._last_state
        if ARM_STOPPED in meas.faults:
            self._stop_at(meas)  # the backend stopped the arm: hold where it is, so nothing jumps when it is reset
        if TAPE_FOLD in meas.faults and TAPE_FOLD not in self._faults:
            self._faults.add(TAPE_FOLD)
            self._stop_at(meas)  # the tape folded: hold where it is (once; retracting may follow)
        elif TAPE_FOLD not in meas.faults:
            self._faults.discard(TAPE_FOLD)
        self._watchdog(meas.t_s)
        self._advance_reference(dt_s)
        self._check_tensions(meas)
        self._write(meas, dt_s)
        self._last_state = self._state(meas)
        return self._last_state

    @property
    def state(self) -> ArmState | None:
        """The state of the last tick."""
        return self._last_state

    @property
    def mode(self) -> Mode:
        """What the driver is doing."""
        return self._mode

    @property
    def faults(self) -> frozenset[str]:
        """Active driver faults."""
        return frozenset(self._faults)

    # ----------------------------------------------------------------- internals
    def _touch(self) -> None:
        self._last_command_t = self._t
        if "command_stale" in self._faults:
            self._faults.discard("command_stale")

    def _stop_at(self, meas: ArmMeasurement) -> None:
        self._queue = []
        self._motion = None
        self._rate_cmd[:] = 0.0
        self._ref = self._q_from_config(meas.l1_m, meas.l2_m, meas.theta_rad)
        self._ref_vel[:] = 0.0
        self._theta_integral = 0.0
        self._mode = Mode.HOLD

    def _watchdog(self, t_s: float) -> None:
        timeout = self.config.command_timeout_s
        if timeout is None or self._last_command_t is None:
            return
        moving = self._mode in (Mode.MOVE, Mode.RATE) and (self._motion is not None or np.any(self._rate_cmd != 0.0))
        if t_s - self._last_command_t > timeout and moving:
            self._faults.add("command_stale")
            self._queue = []
            self._motion = None
            self._rate_cmd[:] = 0.0
            self._mode = Mode.RATE  # decelerate, then hold

    def _start_motion(self, goal: np.ndarray, duration_s: float | None = None) -> None:
        direction = goal - self._ref
        dist = float(np.linalg.norm(direction / self._vmax))
        speed = 0.0
        cap = math.inf
        if dist > 0:
            u = direction / self._vmax / dist
            if np.any(self._ref_vel != 0.0):
                speed = max(0.0, float(np.dot(self._ref_vel / self._vmax, u)))
            if duration_s is not None and duration_s > 0:
                # trapezoid time dist / v + v / a = T  ->  the cruise speed that takes T
                a = self._path_accel(u)
                disc = (a * duration_s) ** 2 - 4.0 * a * dist
                if disc >= 0:
                    cap = (a * duration_s - math.sqrt(disc)) / 2.0
        self._motion = _Motion(goal=goal, speed=speed, speed_cap=cap)
        self._mode = Mode.MOVE

    def _path_accel(self, u: np.ndarray) -> float:
        au = np.abs(u)
        moving = au > 0
        return float(np.min(self._amax[moving] / (au[moving] * self._vmax[moving])))

    def _advance_reference(self, dt: float) -> None:
        if dt <= 0.0:
            return
        if self._mode is Mode.MOVE and self._motion is not None:
            m = self._motion
            # Work in coordinates normalised by the axes' rate limits (units of s), so that a unit path
            # speed drives the tightest axis at its limit.
            if np.all(np.abs(m.goal - self._ref) <= self.config.goal_tolerance_m):
                self._ref = m.goal.copy()
                self._ref_vel[:] = 0.0
                if self._queue:
                    self._start_motion(self._queue.pop(0))
                else:
                    self._motion = None
                    self._mode = Mode.HOLD
                return
            delta = (m.goal - self._ref) / self._vmax
            dist = float(np.linalg.norm(delta))
            u = delta / dist
            au = np.abs(u)
            v_path = min(1.0 / float(au.max()), m.speed_cap)
            a_path = self._path_accel(u)
            v = min(m.speed + a_path * dt, v_path, math.sqrt(2.0 * a_path * dist))
            step = min(v * dt, dist)
            self._ref = self._ref + u * step * self._vmax
            self._ref_vel = u * v * self._vmax
            m.speed = v
        elif self._mode is Mode.RATE:
            # change all rates together (one scale for every axis), so the mix of rates the command asks
            # for, e.g. q1 dot = -q2 dot for a stationary bend point, holds while accelerating too
            dv = self._rate_cmd - self._ref_vel
            moving = np.abs(dv) > 0
            scale = min(1.0, float(np.min(self._amax[moving] * dt / np.abs(dv[moving])))) if moving.any() else 1.0
            self._ref_vel = self._ref_vel + scale * dv
            new = self._ref + self._ref_vel * dt
            new, hit = self._clamp_q(new)
            self._ref_vel[hit] = 0.0
            self._ref = new
            if not np.any(self._rate_cmd) and not np.any(self._ref_vel):
                self._mode = Mode.HOLD
        else:
            self._ref_vel[:] = 0.0

    def _clamp_q(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clamp a reference to the kinematic limits; returns it and which axes were clamped."""
        l1, l2, th = self._config_from_q(q)
        lim = self.limits
        hit = np.zeros(3, dtype=bool)
        th_c = float(np.clip(th, -self._theta_cmd_max, self._theta_cmd_max))
        hit[2] = th_c != th
        l2_c = max(l2, lim.l2_min_m)
        l1_c = max(l1, lim.l1_min_m)
        if l1_c + l2_c > lim.length_max_m:
            l1_c = lim.length_max_m - l2_c
        if (l1_c, l2_c) != (l1, l2):
            hit[0] = hit[1] = True
        return self._q_from_config(l1_c, l2_c, th_c), hit

    def _q_from_config(self, l1_m: float, l2_m: float, theta_rad: float) -> np.ndarray:
        g = self.spec.geometry
        q1, q2 = inputs_from_lengths(l1_m, l2_m, g.l1_initial_m, g.l2_initial_m)
        return np.array([float(q1), float(q2), float(theta_rad)])

    def _config_from_q(self, q: np.ndarray) -> tuple[float, float, float]:
        g = self.spec.geometry
        l1, l2 = lengths_from_inputs(q[0], q[1], g.l1_initial_m, g.l2_initial_m)
        return float(l1), float(l2), float(q[2])

    def _statics(self, l2_m: float, theta_rad: float, l1_m: float | None = None) -> BendStatics:
        carrying = self._gripper_closed if self._plan_carrying is None else self._plan_carrying
        payload = self.config.payload_kg if carrying else 0.0
        tip = self.spec.mass.tip_mount_kg + self.config.tool_mass_kg + payload
        # A streamed command repeats its goal every tick: the statics (two buckling loads, each a root search) of
        # the same inputs are the same numbers, kept for the last few configurations asked.
        key = (l2_m, theta_rad, l1_m, tip)
        found = self._statics_memo.get(key)
        if found is None:
            if len(self._statics_memo) >= STATICS_MEMO_SIZE:
                self._statics_memo.clear()
            found = self._statics_memo[key] = bend_statics(self.spec, l2_m, theta_rad, tip_mass_kg=tip, gravity_arm_m_s2=self.config.gravity_arm_m_s2,
                                                           l1_m=l1_m, other_cable_tension_n=self.config.pretension_n)
        return found

    def _check_fold(self, length_m: float) -> None:
        """Refuse a tape length l1 + l2 longer than the measured one while the tape is folded."""
        if TAPE_FOLD not in self._faults or self._last_meas is None:
            return
        now = self._last_meas.l1_m + self._last_meas.l2_m
        if length_m > now + self.config.goal_tolerance_m:
            raise CommandRefused(f"the tape has folded: no extension beyond its {now:.3f} m until it recovers (retract to unload it)", RefusalReason.FOLD,
                                 {"length_m": length_m, "limit_m": now})

    def _check_config(self, l1_m: float, l2_m: float, theta_rad: float, margin: float = 1.0) -> None:
        for name, v in (("l1_m", l1_m), ("l2_m", l2_m), ("theta_rad", theta_rad)):
            if not math.isfinite(v):
                raise CommandRefused(f"{name} = {v} is not a finite number", RefusalReason.NOT_FINITE)
        lim = self.limits
        g = self.spec.geometry
        if abs(theta_rad) > self._theta_cmd_max + 1e-12:
            raise CommandRefused(f"theta = {math.degrees(theta_rad):.2f} deg is beyond the hinge limit less its soft margin, +-{math.degrees(self._theta_cmd_max):.1f} deg",
                                 RefusalReason.HINGE_LIMIT, {"theta_deg": math.degrees(theta_rad), "limit_deg": math.degrees(self._theta_cmd_max)})
        if l1_m < lim.l1_min_m - 1e-12:
            raise CommandRefused(f"l1 = {l1_m:.4f} m is below l1_min = {lim.l1_min_m:g} m (the tape must exit the node)",
                                 RefusalReason.L1_MINIMUM, {"l1_m": l1_m, "limit_m": lim.l1_min_m})
        if l2_m < lim.l2_min_m - 1e-12:
            raise CommandRefused(f"l2 = {l2_m:.4f} m is below l2_min = {lim.l2_min_m:g} m", RefusalReason.L2_MINIMUM, {"l2_m": l2_m, "limit_m": lim.l2_min_m})
        if l1_m + l2_m > lim.length_max_m + 1e-12:
            raise CommandRefused(f"l1 + l2 = {l1_m + l2_m:.3f} m exceeds the tape available, {lim.length_max_m:g} m ({g.tape_length_m:g} m less {g.tape_reserve_m:g} m on the reel)",
                                 RefusalReason.TAPE_LENGTH, {"length_m": l1_m + l2_m, "limit_m": lim.length_max_m})
        s = self._statics(l2_m, theta_rad, l1_m)
        tmax = self.spec.limits.cable_tension_max_n
        if s.tension_n * margin > tmax:
            raise CommandRefused(f"the bend needs {s.tension_n:.1f} N of cable tension, more than the {tmax:g} N limit (l2 = {l2_m:.3f} m, theta = {math.degrees(theta_rad):.1f} deg)",
                                 RefusalReason.CABLE_TENSION, {"tension_n": s.tension_n, "limit_n": tmax})
        sf = self.config.buckling_safety_factor
        if s.distal_cable_pull_n > s.buckling_load_n / (sf * margin):
            raise CommandRefused(
                f"the distal tape would buckle: the cables pull it with {s.distal_cable_pull_n:.1f} N ({s.distal_compression_n:.1f} N of net compression) "
                f"against a buckling load of {s.buckling_load_n:.1f} N (safety factor {sf:g}; shorten l2 or reduce theta)",
                RefusalReason.DISTAL_BUCKLING,
                {"cable_pull_n": s.distal_cable_pull_n, "compression_n": s.distal_compression_n, "buckling_load_n": s.buckling_load_n},
            )
        if s.proximal_cable_pull_n > s.proximal_buckling_load_n / (sf * margin):
            raise CommandRefused(
                f"the proximal tape would buckle: the cables pull it with {s.proximal_cable_pull_n:.1f} N ({s.proximal_compression_n:.1f} N of net compression) "
                f"against a buckling load of {s.proximal_buckling_load_n:.1f} N (safety factor {sf:g}; shorten l1 or reduce the load's lever)",
                RefusalReason.PROXIMAL_BUCKLING,
                {"cable_pull_n": s.proximal_cable_pull_n, "compression_n": s.proximal_compression_n, "buckling_load_n": s.proximal_buckling_load_n},
            )

    def _choose_from_family(self, x_m: float, y_m: float, lim: KinematicLimits) -> tuple[float, float, float]:
        try:
            family = ik.solve_family(x_m, y_m, lim, self.config.family_samples)
        except UnreachableError as exc:
            raise CommandRefused(str(exc), RefusalReason.UNREACHABLE) from None
        reasons: list[str] = []
        for c in family:
            cfg = (float(c.l1_m), float(c.l2_m) - self.config.tool_length_m, float(c.theta_rad))
            try:
                self._check_config(*cfg, margin=self.config.planning_margin)
                return cfg
            except CommandRefused as exc:
                reasons.append(str(exc))
        raise CommandRefused(
            f"no configuration reaching (x={x_m:g} m, y={y_m:g} m) holds the load; node at l1_min: {reasons[0]}; node lowest: {reasons[-1]}",
            RefusalReason.NO_CONFIGURATION_HOLDS,
        )

    def _check_tensions(self, meas: ArmMeasurement) -> None:
        tmax = self.spec.limits.cable_tension_max_n
        if max(meas.cable_left_tension_n, meas.cable_right_tension_n) > tmax:
            self._faults.add("cable_overtension")
        else:
            self._faults.discard("cable_overtension")

    def _write(self, meas: ArmMeasurement, dt: float) -> None:
        cfg = self.config
        l1, l2, th_ref = self._config_from_q(self._ref)
        # bend-angle loop: PI on the measured angle, acting through the cable geometry
        err = th_ref - meas.theta_rad
        lim_corr = math.radians(cfg.theta_correction_max_deg)
        if dt > 0:
            self._theta_integral = float(np.clip(self._theta_integral + cfg.theta_ki_per_s * err * dt, -lim_corr, lim_corr))
        if dt > 0:
            a = 1.0 - math.exp(-2.0 * math.pi * cfg.theta_rate_filter_hz * dt)
            self._theta_rate_f += a * (meas.theta_rate_rad_s - self._theta_rate_f)
        err_rate = float(self._ref_vel[2]) - self._theta_rate_f
        # derivative gain scheduled with the inertia that swings about the pinch (tip mount, tool, payload)
        carried = self.spec.mass.tip_mount_kg + cfg.tool_mass_kg + (cfg.payload_kg if self._gripper_closed else 0.0)
        kd = cfg.theta_kd_s_per_kg_m2 * carried * (l2 + cfg.tool_length_m) ** 2
        corr = float(np.clip(cfg.theta_kp * err + kd * err_rate + self._theta_integral, -lim_corr, lim_corr))
        th_cmd = th_ref + corr
        # pretension loop: shorten both cables until the slacker one carries the pretension. Not further while the
        # bend loop is saturated: the loaded distal tape then bows under the pull and the angle sags, the other
        # cable goes slack, and taking up would tighten the pulling one without end until the tape folds (a 0.2 kg
        # object held at a 7 deg bend from a 0.85 m section: 1.9 mm more take-up, 2.2 N more pull, in 2 s).
        slack = min(meas.cable_left_tension_n, meas.cable_right_tension_n)
        if dt > 0:
            take_up = float(np.clip(self._take_up_m + cfg.pretension_gain_m_per_n_s * (cfg.pretension_n - slack) * dt, 0.0, cfg.pretension_take_up_max_m))
            if take_up < self._take_up_m or abs(self._theta_integral) < lim_corr - 1e-9:
                self._take_up_m = take_up
        d = self.spec.geometry.cable_offset_m
        l1d, l2d, thd = self._rates_from_ref_vel()
        cl, cr, cl_rate, cr_rate = cables_exact_scalar(l1, l2, th_cmd, d, l1d, l2d, thd)
        self.backend.write(
            ActuatorCommand(
                q1_m=float(self._ref[0]),
                q2_m=float(self._ref[1]),
                cable_left_m=cl - self._take_up_m,
                cable_right_m=cr - self._take_up_m,
                gripper_closed=self._gripper_closed,
                q1_rate_m_s=l1d + l2d,
                q2_rate_m_s=-l2d,
                cable_left_rate_m_s=cl_rate,
                cable_right_rate_m_s=cr_rate,
            )
        )

    def _rates_from_ref_vel(self) -> tuple[float, float, float]:
        q1d, q2d, thd = (float(v) for v in self._ref_vel)
        return q1d + q2d, -q2d, thd

    def _state(self, meas: ArmMeasurement) -> ArmState:
        x = meas.l2_m * math.sin(meas.theta_rad)  # forward kinematics, as kinematics.forward
        y = meas.l1_m + meas.l2_m * math.cos(meas.theta_rad)
        l1r, l2r, thr = self._config_from_q(self._ref)
        gripper = Gripper.OPEN
        if meas.gripper_closed:
            gripper = Gripper.HOLDING if meas.gripper_holding else Gripper.CLOSED
        return ArmState(
            t_s=meas.t_s,
            mode=self._mode,
            l1_m=meas.l1_m,
            l2_m=meas.l2_m,
            theta_rad=meas.theta_rad,
            l1_rate_m_s=meas.l1_rate_m_s,
            l2_rate_m_s=meas.l2_rate_m_s,
            theta_rate_rad_s=meas.theta_rate_rad_s,
            tip_x_m=x,
            tip_y_m=y,
            reference_l1_m=l1r,
            reference_l2_m=l2r,
            reference_theta_rad=thr,
            cable_left_m=meas.cable_left_m,
            cable_right_m=meas.cable_right_m,
            cable_left_tension_n=meas.cable_left_tension_n,
            cable_right_tension_n=meas.cable_right_tension_n,
            gripper=gripper,
            faults=frozenset(self._faults) | meas.faults,
            arrived=self._motion is None and not self._queue,
            last_refusal_code="" if self._last_refusal is None else self._last_refusal.reason.value,
            last_refusal="" if self._last_refusal is None else str(self._last_refusal),
        )
