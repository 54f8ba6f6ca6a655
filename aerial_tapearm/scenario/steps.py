"""The closed vocabulary of scenario steps: take off, hover, go to, deploy, move node, bend, reach, grasp,
release, retract, stow, land, wait.

Each step is a class with a parameter schema (checked when the file loads), ``start`` (issue commands)
and ``update`` (return whether it is done, or why it failed). The runner enforces each step's timeout in
simulated seconds; nothing here sleeps or reads a wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np

from aerial_tapearm.arm.driver import ArmDriver, ArmState, CommandRefused, Gripper
from aerial_tapearm.errors import SpecError
from aerial_tapearm.scenario.spec import Param

# A flight step is done when the vehicle has stayed within this distance of its goal and below this speed
# for this long (m, m/s, s), unless the step says otherwise (keys tolerance_m, speed_tolerance_m_s, settle_s).
ARRIVE_RADIUS_M = 0.10
ARRIVE_SPEED_M_S = 0.10
SETTLE_S = 0.5
# The setpoint's acceleration along a take-off or a go_to, unless the step says otherwise, m/s^2.
ACCEL_M_S2 = 1.0
# A reach for a named object on a flying vehicle moves the vehicle's setpoint across the arm plane, at
# ALIGN_GAIN_1_S times the object's offset from the plane (its true offset) and at most ALIGN_SPEED_M_S, until
# the object lies within ALIGN_DEADBAND_M of the plane: the planar arm cannot reach out of it. The gain keeps this
# outer loop several times slower than an autopilot's position hold (a time constant of 2 s against about 0.5 s).
ALIGN_GAIN_1_S = 0.5
ALIGN_SPEED_M_S = 0.01
ALIGN_DEADBAND_M = 0.002


class Context(Protocol):
    """What a step may see and do (implemented by the runner)."""

    t_s: float
    control_dt_s: float
    driver: ArmDriver
    has_vehicle: bool

    @property
    def arm_state(self) -> ArmState: ...

    def position_world_m(self) -> np.ndarray: ...

    def velocity_world_m_s(self) -> np.ndarray: ...

    def setpoint_world_m(self) -> np.ndarray: ...

    def set_setpoint_world_m(self, p: np.ndarray, velocity_world_m_s: np.ndarray | None = None) -> None: ...

    def on_ground(self) -> bool: ...

    def set_motors_enabled(self, enabled: bool) -> None: ...

    def target_arm_plane_m(self, target: str) -> tuple[float, float]: ...

    def target_across_plane_m(self, target: str) -> float: ...

    def payload_in_gripper(self) -> bool: ...

    def mark_arm_motion(self) -> None: ...


@dataclass
class Outcome:
    """What ``update`` returns: done, or failed with a reason (else still running)."""

    done: bool = False
    failed: str = ""


RUNNING = Outcome()
DONE = Outcome(done=True)


class Step:
    """Base of every step. Subclasses set ``action``, ``params`` and implement ``start``/``update``."""

    action: ClassVar[str] = ""
    params: ClassVar[dict[str, Param]] = {}
    default_timeout_s: ClassVar[float] = 30.0
    needs_vehicle: ClassVar[bool] = False
    moves_arm: ClassVar[bool] = False

    def __init__(self, params: dict[str, Any]) -> None:
        self.p = params
        self.t0_s = 0.0

    @classmethod
    def validate(cls, path: object, key: str, params: dict[str, Any]) -> None:
        """Check relations between parameters (raise :class:`SpecError`)."""

    def start(self, ctx: Context) -> Outcome:
        """Issue the step's commands; may fail at once (a refused command)."""
        self.t0_s = ctx.t_s
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        """Called every control tick until done or failed."""
        return DONE


_SETTLE_PARAMS = {
    "tolerance_m": Param("float", 0.01, 10.0, default=ARRIVE_RADIUS_M, doc="done within this distance of the goal, m"),
    "speed_tolerance_m_s": Param("float", 0.01, 10.0, default=ARRIVE_SPEED_M_S, doc="... and below this speed, m/s"),
    "settle_s": Param("float", 0.0, 60.0, default=SETTLE_S, doc="... held this long, s"),
}


class _Settle:
    """Arrived and settled: within ``tolerance_m`` of a goal and below ``speed_tolerance_m_s``, without a
    break for ``settle_s``."""

    def __init__(self, p: dict[str, Any]) -> None:
        self.radius_m, self.speed_m_s, self.hold_s = p["tolerance_m"], p["speed_tolerance_m_s"], p["settle_s"]
        self.since_s: float | None = None

    def update(self, ctx: Context, goal_world_m: np.ndarray) -> bool:
        err = float(np.linalg.norm(ctx.position_world_m() - goal_world_m))
        inside = err < self.radius_m and float(np.linalg.norm(ctx.velocity_world_m_s())) < self.speed_m_s
        if not inside:
            self.since_s = None
            return False
        if self.since_s is None:
            self.since_s = ctx.t_s
        return ctx.t_s - self.since_s >= self.hold_s - 1e-9


class _Line:
    """A straight move of the setpoint from ``start`` to ``goal``: speed up to ``speed_m_s``, cruise, slow
    down. Each speed change is a cycloidal ramp (acceleration ``a_peak (1 - cos(2 pi t / T)) / 2``, rising
    from zero to ``accel_m_s2`` and back over ``T = 2 v / accel_m_s2``), so the acceleration and the
    tilt it takes change smoothly. A move too short to reach the speed is two ramps at a lower one.
    :meth:`at` gives the position and velocity at a time from the start; the controller takes the
    acceleration from the velocity's change."""

    def __init__(self, start_world_m: np.ndarray, goal_world_m: np.ndarray, speed_m_s: float, accel_m_s2: float) -> None:
        self.start = np.asarray(start_world_m, dtype=float).copy()
        self.goal = np.asarray(goal_world_m, dtype=float).copy()
        delta = self.goal - self.start
        self.length_m = float(np.linalg.norm(delta))
        self.dir = delta / self.length_m if self.length_m > 0 else np.zeros(3)
        a = float(accel_m_s2)
        v = min(float(speed_m_s), math.sqrt(0.5 * a * self.length_m))  # two ramps cover 2 v^2 / a
        self.v = v
        self.t_ramp_s = 2.0 * v / a
        self.t_cruise_s = (self.length_m - v * self.t_ramp_s) / v if v > 0 else 0.0
        self.duration_s = 2.0 * self.t_ramp_s + self.t_cruise_s

    def _ramp(self, t_s: float) -> tuple[float, float]:
        """(distance, speed) ``t_s`` into a ramp up from rest."""
        v, T = self.v, self.t_ramp_s
        w = 2.0 * math.pi / T
        return v * (t_s * t_s / (2.0 * T) + (math.cos(w * t_s) - 1.0) / (w * w * T)), v * (t_s / T - math.sin(w * t_s) / (2.0 * math.pi))

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) of the setpoint ``t_s`` after the start, world, m and m/s."""
        if t_s <= 0.0 or self.length_m == 0.0:
            return self.start.copy(), np.zeros(3)
        if t_s >= self.duration_s:
            return self.goal.copy(), np.zeros(3)
        tr, tc = self.t_ramp_s, self.t_cruise_s
        if t_s < tr:
            s, sv = self._ramp(t_s)
        elif t_s < tr + tc:
            s, sv = 0.5 * self.v * tr + self.v * (t_s - tr), self.v
        else:
            rest, sv = self._ramp(self.duration_s - t_s)
            s = self.length_m - rest
        return self.start + self.dir * s, self.dir * sv


def _fresh(ctx: Context, step: Step) -> bool:
    """The arm state was produced after the step started (so it reflects the step's own command)."""
    return ctx.arm_state.t_s > step.t0_s + 1e-9


def _refused(exc: CommandRefused) -> Outcome:
    return Outcome(failed=refusal_text(exc.reason.value, str(exc)))


def refusal_text(code: str, message: str) -> str:
    """How a step that failed on a refused arm command says so (the same words in process and over the bus)."""
    return f"arm refused the command ({code}): {message}"


class _Fly(Step):
    """A step that moves the setpoint along a :class:`_Line` and is done once the vehicle has arrived at
    its end and settled there (not when the setpoint has)."""

    needs_vehicle = True

    def _fly(self, ctx: Context, goal_world_m: np.ndarray, speed_m_s: float) -> None:
        self._line = _Line(ctx.setpoint_world_m(), goal_world_m, speed_m_s, self.p["accel_m_s2"])
        self._settle = _Settle(self.p)

    def update(self, ctx: Context) -> Outcome:
        sp, sv = self._line.at(ctx.t_s - self.t0_s)
        ctx.set_setpoint_world_m(sp, sv)
        if ctx.t_s - self.t0_s < self._line.duration_s:
            return RUNNING
        return DONE if self._settle.update(ctx, self._line.goal) else RUNNING


class TakeOff(_Fly):
    """Climb vertically to an altitude above the take-off point; done once settled there."""

    action = "take_off"
    params = {
        "altitude_m": Param("float", 0.2, 100.0, doc="altitude above the ground, m"),
        "climb_rate_m_s": Param("float", 0.05, 10.0, default=1.0, doc="speed of the setpoint on the way up, m/s"),
        "accel_m_s2": Param("float", 0.05, 20.0, default=ACCEL_M_S2, doc="its acceleration, m/s^2"),
    } | _SETTLE_PARAMS

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        here = ctx.position_world_m().copy()
        ctx.set_motors_enabled(True)
        ctx.set_setpoint_world_m(here)
        goal = here.copy()
        goal[2] = self.p["altitude_m"]
        self._fly(ctx, goal, self.p["climb_rate_m_s"])
        return RUNNING


class Hover(Step):
    """Hold the current setpoint for a while; done once the time is up and the vehicle has settled at it."""

    action = "hover"
    needs_vehicle = True
    params = {"duration_s": Param("float", 0.0, 3600.0, doc="how long, s")} | _SETTLE_PARAMS

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        self._settle = _Settle(self.p)
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        settled = self._settle.update(ctx, ctx.setpoint_world_m())
        return DONE if ctx.t_s - self.t0_s >= self.p["duration_s"] and settled else RUNNING


class GoTo(_Fly):
    """Fly to a position (world frame), or by an offset from the current setpoint, along a straight line
    (the setpoint speeds up, cruises and slows down, with its velocity fed forward); done once settled."""

    action = "go_to"
    params = {
        "position_m": Param("vec3", -1000.0, 1000.0, optional=True, doc="target in the world frame (x, y, z), m"),
        "offset_m": Param("vec3", -1000.0, 1000.0, optional=True, doc="target relative to the current setpoint, m"),
        "speed_m_s": Param("float", 0.01, 20.0, default=1.0, doc="speed of the setpoint along the way, m/s"),
        "accel_m_s2": Param("float", 0.05, 20.0, default=ACCEL_M_S2, doc="its acceleration, m/s^2"),
    } | _SETTLE_PARAMS

    @classmethod
    def validate(cls, path: object, key: str, params: dict[str, Any]) -> None:
        if (params["position_m"] is None) == (params["offset_m"] is None):
            raise SpecError(path, key, "go_to needs exactly one of position_m or offset_m")

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        sp = ctx.setpoint_world_m()
        goal = np.array(self.p["position_m"], dtype=float) if self.p["position_m"] is not None else sp + np.array(self.p["offset_m"], dtype=float)
        self._fly(ctx, goal, self.p["speed_m_s"])
        return RUNNING


class _ArmMove(Step):
    """A step that sends one joint-space goal and waits for the driver to arrive."""

    moves_arm = True
    settle_s: ClassVar[float] = 0.5

    def goal(self, ctx: Context) -> tuple[float, float, float]:
        raise NotImplementedError

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        ctx.mark_arm_motion()
        try:
            self._goal = self.goal(ctx)
            ctx.driver.command_joint(*self._goal, duration_s=self.p.get("duration_s"))
        except CommandRefused as exc:
            return _refused(exc)
        self._arrived_t: float | None = None
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        try:
            ctx.driver.command_joint(*self._goal, duration_s=self.p.get("duration_s"))  # streamed: feeds the watchdog
        except CommandRefused as exc:
            return _refused(exc)
        s = ctx.arm_state
        if s.arrived and _fresh(ctx, self):
            ctx.mark_arm_motion()
            if self._arrived_t is None:
                self._arrived_t = ctx.t_s
            if ctx.t_s - self._arrived_t >= self.settle_s:
                return DONE
        return RUNNING


class Deploy(_ArmMove):
    """Extend the straight arm to a total length l1 + l2 (growing the tape; the node keeps its place)."""

    action = "deploy"
    params = {
        "length_m": Param("float", 0.05, 100.0, doc="total length l1 + l2, m"),
        "duration_s": Param("float", 0.1, 3600.0, optional=True, doc="take this long (at most the limits' speed), s"),
    }

    def goal(self, ctx: Context) -> tuple[float, float, float]:
        s = ctx.arm_state
        l2 = s.reference_l2_m
        return self.p["length_m"] - l2, l2, 0.0


class MoveNode(_ArmMove):
    """Move the node to a proximal length l1, keeping the total length and the bend."""

    action = "move_node"
    params = {
        "l1_m": Param("float", 0.0, 100.0, doc="proximal length, m"),
        "duration_s": Param("float", 0.1, 3600.0, optional=True, doc="take this long, s"),
    }

    def goal(self, ctx: Context) -> tuple[float, float, float]:
        s = ctx.arm_state
        total = s.reference_l1_m + s.reference_l2_m
        return self.p["l1_m"], total - self.p["l1_m"], s.reference_theta_rad


class Bend(_ArmMove):
    """Bend the pinch joint to an angle at the current lengths."""

    action = "bend"
    params = {
        "theta_deg": Param("float", -90.0, 90.0, doc="bend angle, deg"),
        "duration_s": Param("float", 0.1, 3600.0, optional=True, doc="take this long, s"),
    }

    def goal(self, ctx: Context) -> tuple[float, float, float]:
        s = ctx.arm_state
        return s.reference_l1_m, s.reference_l2_m, math.radians(self.p["theta_deg"])


class Reach(Step):
    """Move the tool point to a target in the arm plane: explicit (x_m, y_m) or a named object.

    With ``l1_m`` or ``theta_deg`` the configuration is fixed by it; otherwise the driver's redundancy
    rule picks it. With ``track = true`` the target is re-solved every tick from the current vehicle pose
    (so vehicle drift does not move the tip off the target) and, with ``l1_m``, the node travels to that
    l1 along the target's family, keeping the tip on the target (the paper's one target in several
    configurations).

    The arm moves in its plane only. For a named object on a flying vehicle (``align_vehicle``, on by
    default) the step also flies the vehicle across the plane until the object lies within
    :data:`ALIGN_DEADBAND_M` of it, the offset taken from where the vehicle truly is (as a camera on it
    would see the object) and the setpoint moved at :data:`ALIGN_GAIN_1_S` times it, at most
    :data:`ALIGN_SPEED_M_S`: an autopilot holding its own estimate stands off the truth by centimetres
    (ArduCopter's by 1.6 cm across the plane, PX4's hold by up to 3 cm, where a gripper open 10 mm wider than
    the knob each side lands a pad on it). The step is done when the tool point is within ``tolerance_m``
    of the target in the plane and the object within ``tolerance_m`` of the plane.
    """

    action = "reach"
    moves_arm = True
    params = {
        "x_m": Param("float", -100.0, 100.0, optional=True, doc="target across the arm, m"),
        "y_m": Param("float", -100.0, 100.0, optional=True, doc="target along the undeflected arm, m"),
        "target": Param("str", optional=True, choices=("payload", "payload_above"), doc="a named object instead of x_m, y_m"),
        "l1_m": Param("float", 0.0, 100.0, optional=True, doc="use this proximal length, m"),
        "theta_deg": Param("float", -90.0, 90.0, optional=True, doc="use this bend angle, deg"),
        "track": Param("bool", default=False, doc="re-solve every tick (follow the target, keep the tip on it)"),
        "tolerance_m": Param("float", 0.0001, 1.0, default=0.01, doc="done when the measured tool point is this close, m"),
        "plan_for_payload": Param("bool", default=False, doc="choose a configuration that can hold the payload once grasped"),
        "align_vehicle": Param("bool", default=True, doc="fly the vehicle across the arm plane until a named object lies in it"),
    }

    @classmethod
    def validate(cls, path: object, key: str, params: dict[str, Any]) -> None:
        explicit = params["x_m"] is not None or params["y_m"] is not None
        if explicit == (params["target"] is not None) or (explicit and (params["x_m"] is None or params["y_m"] is None)):
            raise SpecError(path, key, "reach needs x_m and y_m, or target")
        if params["l1_m"] is not None and params["theta_deg"] is not None:
            raise SpecError(path, key, "reach takes l1_m or theta_deg, not both")

    def _target(self, ctx: Context) -> tuple[float, float]:
        if self.p["target"] is not None:
            return ctx.target_arm_plane_m(self.p["target"])
        return self.p["x_m"], self.p["y_m"]

    def _solve(self, ctx: Context, l1_m: float | None) -> tuple[float, float, float]:
        x, y = self._target(ctx)
        th = None if self.p["theta_deg"] is None else math.radians(self.p["theta_deg"])
        carrying = True if self.p["plan_for_payload"] else None
        return ctx.driver.plan_task(x, y, l1_m=l1_m, theta_rad=th, carrying=carrying)

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        ctx.mark_arm_motion()
        s = ctx.arm_state
        self._l1_goal = self.p["l1_m"]
        self._arrived_t: float | None = None
        try:
            if self.p["track"] and self._l1_goal is not None:
                # start from the family member at the current l1, then walk the node
                self._l1_now = s.reference_l1_m
                self._goal = self._solve(ctx, self._l1_now)
            else:
                self._goal = self._solve(ctx, self._l1_goal)
            ctx.driver.command_joint(*self._goal)
        except CommandRefused as exc:
            return _refused(exc)
        return RUNNING

    def _align_vehicle(self, ctx: Context) -> float:
        """Move the setpoint across the arm plane towards a named object (one tick's worth); return how far
        the object lies off the plane now, m (0 when the step does not align)."""
        if self.p["target"] is None or not self.p["align_vehicle"] or not ctx.has_vehicle:
            return 0.0
        off = ctx.target_across_plane_m(self.p["target"])
        if abs(off) > ALIGN_DEADBAND_M:
            sp = ctx.setpoint_world_m()
            step = ALIGN_SPEED_M_S * ctx.control_dt_s
            sp[1] += float(np.clip(ALIGN_GAIN_1_S * off * ctx.control_dt_s, -step, step))  # across the plane is the world's y (the vehicle level, facing x)
            ctx.set_setpoint_world_m(sp)
        return off

    def update(self, ctx: Context) -> Outcome:
        across_m = self._align_vehicle(ctx)
        try:
            if self.p["track"]:
                if self._l1_goal is not None:
                    # walk the node at half its rate limit, so the reference keeps up with the target
                    step = 0.5 * ctx.driver.spec.limits.node_rate_max_m_s * ctx.control_dt_s
                    self._l1_now += float(np.clip(self._l1_goal - self._l1_now, -step, step))
                    self._goal = self._solve(ctx, self._l1_now)
                else:
                    self._goal = self._solve(ctx, self._goal[0] if self.p["theta_deg"] is None else None)
            ctx.driver.command_joint(*self._goal)
        except CommandRefused as exc:
            return _refused(exc)
        s = ctx.arm_state
        walking = self._l1_goal is not None and self.p["track"] and abs(self._l1_now - self._l1_goal) > 1e-9
        if s.arrived and not walking and _fresh(ctx, self):
            ctx.mark_arm_motion()
            x, y = self._target(ctx)
            tool = ctx.driver.config.tool_length_m
            tx = s.tip_x_m + tool * math.sin(s.theta_rad)
            ty = s.tip_y_m + tool * math.cos(s.theta_rad)
            if math.hypot(tx - x, ty - y) <= self.p["tolerance_m"] and abs(across_m) <= self.p["tolerance_m"]:
                if self._arrived_t is None:
                    self._arrived_t = ctx.t_s
                if ctx.t_s - self._arrived_t >= 0.3:
                    return DONE
        return RUNNING


class Grasp(Step):
    """Close the gripper; done when it holds the object."""

    action = "grasp"
    default_timeout_s = 5.0
    params = {"hold_s": Param("float", 0.0, 60.0, default=0.5, doc="the object must stay held this long before the step ends, s")}

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        ctx.driver.grab()
        self._held_since: float | None = None
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        ctx.driver.keepalive()
        if ctx.arm_state.gripper is Gripper.HOLDING and ctx.payload_in_gripper():
            if self._held_since is None:
                self._held_since = ctx.t_s
            if ctx.t_s - self._held_since >= self.p["hold_s"]:
                return DONE
        else:
            self._held_since = None
        return RUNNING


class Release(Step):
    """Open the gripper and wait for it to open."""

    action = "release"
    default_timeout_s = 5.0
    params = {"wait_s": Param("float", 0.0, 60.0, default=0.5, doc="time for the fingers to open, s")}

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        ctx.driver.release()
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        ctx.driver.keepalive()
        return DONE if ctx.t_s - self.t0_s >= self.p["wait_s"] else RUNNING


class Retract(Step):
    """Retract the tape at a rate, holding either the bend angle or the bend point.

    ``hold = "theta"`` (the paper's Fig. 6a): the node keeps its place on the tape, l1 shrinks until
    ``until_l1_m`` (default l1_min), theta held. ``hold = "bend_point"`` (the paper's Fig. 7a): the node
    travels as fast as the tape retracts, so l1 stays and l2 shrinks until ``until_l2_m`` (default l2_min).
    """

    action = "retract"
    moves_arm = True
    default_timeout_s = 60.0
    params = {
        "rate_m_s": Param("float", 0.001, 10.0, doc="tape retraction rate, m/s"),
        "hold": Param("str", default="theta", choices=("theta", "bend_point"), doc="what stays: the bend angle or the bend point"),
        "until_l1_m": Param("float", 0.0, 100.0, optional=True, doc="with hold = theta: stop at this l1, m (default l1_min)"),
        "until_l2_m": Param("float", 0.0, 100.0, optional=True, doc="with hold = bend_point: stop at this l2, m (default l2_min)"),
    }

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        ctx.mark_arm_motion()
        g = ctx.driver.spec.geometry
        try:
            if self.p["hold"] == "theta":
                self._until = g.l1_min_m if self.p["until_l1_m"] is None else max(self.p["until_l1_m"], g.l1_min_m)
                ctx.driver.constant_theta_extension(-self.p["rate_m_s"])
            else:
                self._until = g.l2_min_m if self.p["until_l2_m"] is None else max(self.p["until_l2_m"], g.l2_min_m)
                ctx.driver.stationary_bend(-self.p["rate_m_s"])
        except CommandRefused as exc:
            return _refused(exc)
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        ctx.driver.keepalive()
        ctx.mark_arm_motion()
        s = ctx.arm_state
        length = s.reference_l1_m if self.p["hold"] == "theta" else s.reference_l2_m
        if length <= self._until + 1e-4:
            ctx.driver.hold()
            return DONE
        return RUNNING


class Stow(Step):
    """Straighten, then retract to the stowed configuration."""

    action = "stow"
    moves_arm = True
    default_timeout_s = 60.0
    params: ClassVar[dict[str, Param]] = {}

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        ctx.mark_arm_motion()
        ctx.driver.stow()
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        ctx.driver.keepalive()
        if ctx.arm_state.arrived and _fresh(ctx, self):
            ctx.mark_arm_motion()
            return DONE
        return RUNNING


class Land(Step):
    """Descend at a rate to the ground below; once the vehicle has stood still on its legs for ``settle_s``,
    stop the motors."""

    action = "land"
    needs_vehicle = True
    default_timeout_s = 30.0
    params = {
        "descent_rate_m_s": Param("float", 0.05, 5.0, default=0.5, doc="descent rate, m/s"),
        "settle_s": Param("float", 0.0, 60.0, default=SETTLE_S, doc="on the ground and still this long before the motors stop, s"),
    }

    def start(self, ctx: Context) -> Outcome:
        super().start(ctx)
        self._sp = ctx.setpoint_world_m().copy()
        self._down_since: float | None = None
        return RUNNING

    def update(self, ctx: Context) -> Outcome:
        dt = ctx.control_dt_s
        self._sp[2] = max(self._sp[2] - self.p["descent_rate_m_s"] * dt, -0.5)
        ctx.set_setpoint_world_m(self._sp)
        if not ctx.on_ground():
            self._down_since = None
            return RUNNING
        if self._down_since is None:
            self._down_since = ctx.t_s
        if ctx.t_s - self._down_since >= self.p["settle_s"] - 1e-9:
            ctx.set_motors_enabled(False)
            return DONE
        return RUNNING


class Wait(Step):
    """Wait, holding everything as it is."""

    action = "wait"
    params = {"duration_s": Param("float", 0.0, 3600.0, doc="how long, s")}

    def update(self, ctx: Context) -> Outcome:
        ctx.driver.keepalive()
        return DONE if ctx.t_s - self.t0_s >= self.p["duration_s"] else RUNNING


STEPS: dict[str, type[Step]] = {cls.action: cls for cls in (TakeOff, Hover, GoTo, Deploy, MoveNode, Bend, Reach, Grasp, Release, Retract, Stow, Land, Wait)}
