"""The closed vocabulary of scenario checks, each evaluated on the recorded run and reporting measured vs limit.

A check is ``sense = "max"`` (passes when measured <= limit) or ``"min"`` (measured >= limit). Its window
is the whole run, the manipulation phase (first arm motion to last, so take-off and landing transients do
not count), one step (``during``), or the end of one step (``at_step``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from aerial_tapearm.scenario.spec import CheckSpec, Param

PHASES = ("manipulation", "all")


@dataclass(frozen=True)
class CheckResult:
    """One check's verdict, as written to summary.json."""

    name: str
    passed: bool
    measured: float
    limit: float
    unit: str
    detail: str = ""

    def as_dict(self) -> dict[str, Any]:
        """The summary.json form: name, passed, measured, limit, unit (and detail)."""
        return {"name": self.name, "passed": self.passed, "measured": self.measured, "limit": self.limit, "unit": self.unit, "detail": self.detail}


@dataclass
class RunRecord:
    """What a run recorded, as arrays over control ticks, and its step intervals.

    Attributes:
        channels: name -> array, first axis time; names carry units (``tilt_deg``, ``l1_m``).
        steps: label -> (t_start_s, t_end_s) of the last step with that label.
        manipulation_s: (t_first_arm_motion, t_last_arm_motion), or None when the arm never moved.
        payload_z0_m: Height of the payload at the start, m (NaN without a payload).
        tool_length_m: The gripper's grasp point beyond the tip, m.
    """

    channels: dict[str, np.ndarray]
    steps: dict[str, tuple[float, float]]
    manipulation_s: tuple[float, float] | None
    payload_z0_m: float = math.nan
    tool_length_m: float = 0.0

    def window(self, phase: str | None, during: str | None) -> np.ndarray:
        """Boolean mask over ticks for a phase or a step."""
        t = self.channels["t_s"]
        if during is not None:
            a, b = self.steps.get(during, (math.inf, -math.inf))
            return (t >= a) & (t <= b)
        if phase == "manipulation" and self.manipulation_s is not None:
            a, b = self.manipulation_s
            return (t >= a) & (t <= b)
        return np.ones_like(t, dtype=bool)

    def index_at_end(self, label: str) -> int:
        """Index of the last tick of a step."""
        t = self.channels["t_s"]
        _, b = self.steps[label]
        return int(np.searchsorted(t, b, side="right") - 1)

    def index_at_start(self, label: str) -> int:
        """Index of the first tick of a step."""
        t = self.channels["t_s"]
        a, _ = self.steps[label]
        return int(min(np.searchsorted(t, a, side="left"), len(t) - 1))


class Check:
    """Base of the check vocabulary."""

    kind: ClassVar[str] = ""
    unit: ClassVar[str] = ""
    sense: ClassVar[str] = "max"
    params: ClassVar[dict[str, Param]] = {}

    def __init__(self, spec: CheckSpec) -> None:
        self.spec = spec
        self.p = spec.params

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        """The measured value (in ``unit``) and a detail line."""
        raise NotImplementedError

    def evaluate(self, rec: RunRecord) -> CheckResult:
        """Measure and compare with the limit. A step that never ran fails the check with that reason."""
        for key in ("during", "at_step", "from_step"):
            label = self.p.get(key)
            if label is not None and label not in rec.steps:
                return CheckResult(self.spec.name, False, math.nan, self.spec.limit, self.unit, f"step {label!r} never ran")
        value, detail = self.measure(rec)
        if not math.isfinite(value):
            return CheckResult(self.spec.name, False, value, self.spec.limit, self.unit, detail or "no data")
        ok = value <= self.spec.limit if self.sense == "max" else value >= self.spec.limit
        return CheckResult(self.spec.name, bool(ok), float(value), self.spec.limit, self.unit, detail)


_WINDOW = {
    "phase": Param("str", default="manipulation", choices=PHASES, doc="manipulation (first to last arm motion) or all"),
    "during": Param("str", optional=True, doc="a step label: only while that step runs"),
}


def _max_over(rec: RunRecord, channel: str, phase: str, during: str | None) -> tuple[float, str]:
    mask = rec.window(phase, during)
    values = rec.channels[channel][mask]
    if values.size == 0:
        return math.nan, "empty window"
    i = int(np.argmax(values))
    return float(values[i]), f"at t = {rec.channels['t_s'][mask][i]:.2f} s"


class MaxTilt(Check):
    """Largest tilt of the vehicle (angle between its z axis and the vertical)."""

    kind, unit = "max_tilt_deg", "deg"
    params = dict(_WINDOW)

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        return _max_over(rec, "tilt_deg", self.p["phase"], self.p["during"])


class MaxArmSwing(Check):
    """Largest angle of the arm (the line from its base to its tip) from the downward vertical: the vehicle's
    tilt, the bend and the tape's flex in the wind together (ground truth)."""

    kind, unit = "max_arm_swing_deg", "deg"
    params = dict(_WINDOW)

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        return _max_over(rec, "arm_swing_deg", self.p["phase"], self.p["during"])


class MaxPositionError(Check):
    """Largest distance of the vehicle from its position setpoint."""

    kind, unit = "max_position_error_m", "m"
    params = dict(_WINDOW)

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        return _max_over(rec, "position_error_m", self.p["phase"], self.p["during"])


class ArmLengthError(Check):
    """|l1 + l2 - commanded| at the end of a step."""

    kind, unit = "arm_length_error_m", "m"
    params = {"at_step": Param("str", doc="step label"), "length_m": Param("float", 0.0, 100.0, optional=True, doc="commanded length (default: the reference)")}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        i = rec.index_at_end(self.p["at_step"])
        c = rec.channels
        measured = c["l1_m"][i] + c["l2_m"][i]
        goal = self.p["length_m"] if self.p["length_m"] is not None else c["reference_l1_m"][i] + c["reference_l2_m"][i]
        return abs(measured - goal), f"length {measured:.4f} m vs commanded {goal:.4f} m"


class ArmStowed(Check):
    """Largest departure of l1 and l2 from their stowed values (and of theta, at d per rad)."""

    kind, unit = "arm_stowed_error_m", "m"
    params = dict(_WINDOW) | {"phase": Param("str", default="all", choices=PHASES)}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        mask = rec.window(self.p["phase"], self.p["during"])
        dev = np.maximum(np.abs(c["l1_m"] - c["l1_stowed_m"]), np.abs(c["l2_m"] - c["l2_stowed_m"]))[mask]
        return float(dev.max()) if dev.size else math.nan, ""


class GroundClearance(Check):
    """Lowest height of any part of the arm above the ground (sense: at least the limit)."""

    kind, unit, sense = "arm_ground_clearance_m", "m", "min"
    params = dict(_WINDOW) | {"phase": Param("str", default="all", choices=PHASES)}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        mask = rec.window(self.p["phase"], self.p["during"])
        z = c["arm_lowest_z_m"][mask]
        contacts = int(c["arm_ground_contacts"][mask].sum())
        if z.size == 0:
            return math.nan, "empty window"
        return float(z.min()), f"{contacts} ticks with arm-ground contact"


class ObjectHeld(Check):
    """How long the object stays in the gripper without a break, from the start of a step to the end of the run."""

    kind, unit, sense = "object_held_s", "s", "min"
    params = {"from_step": Param("str", doc="step label where holding must begin")}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        i0 = rec.index_at_end(self.p["from_step"])
        held = c["payload_held"][i0:].astype(bool)
        t = c["t_s"][i0:]
        if held.size == 0 or not held[0]:
            return 0.0, "not held at the end of the step"
        broken = np.flatnonzero(~held)
        end = t[broken[0]] if broken.size else t[-1]
        return float(end - t[0]), "dropped" if broken.size else "held to the end"


class ObjectLift(Check):
    """Greatest height the object reaches above where it started."""

    kind, unit, sense = "object_lift_m", "m", "min"
    params: ClassVar[dict[str, Param]] = {}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        z = rec.channels["payload_world_m"][:, 2]
        return float(np.nanmax(z) - rec.payload_z0_m), ""


class ThetaHold(Check):
    """Largest departure of the bend angle during a step from its value at the step's start (or a given angle)."""

    kind, unit = "theta_hold_deg", "deg"
    params = {"during": Param("str", doc="step label"), "theta_deg": Param("float", -90.0, 90.0, optional=True, doc="the angle to hold (default: at the step's start)")}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        mask = rec.window(None, self.p["during"])
        th = np.degrees(c["theta_rad"][mask])
        if th.size == 0:
            return math.nan, "empty window"
        ref = self.p["theta_deg"] if self.p["theta_deg"] is not None else th[0]
        return float(np.max(np.abs(th - ref))), f"around {ref:.2f} deg"


class L1Hold(Check):
    """Largest departure of l1 during a step from its value at the step's start (stationary bend point)."""

    kind, unit = "l1_hold_m", "m"
    params = {"during": Param("str", doc="step label")}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        mask = rec.window(None, self.p["during"])
        l1 = c["l1_m"][mask]
        return (float(np.max(np.abs(l1 - l1[0]))), f"around {l1[0]:.4f} m") if l1.size else (math.nan, "empty window")


class TipError(Check):
    """Distance of the tool point from a target in the arm plane, at the end of a step (or its worst over a step)."""

    kind, unit = "tip_error_m", "m"
    params = {
        "x_m": Param("float", -100.0, 100.0, doc="target across the arm, m"),
        "y_m": Param("float", -100.0, 100.0, doc="target along the undeflected arm, m"),
        "at_step": Param("str", optional=True, doc="step label: error at its end"),
        "during": Param("str", optional=True, doc="step label: worst error while it runs"),
    }

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        err = np.hypot(c["tool_x_m"] - self.p["x_m"], c["tool_y_m"] - self.p["y_m"])
        if self.p["during"] is not None:
            mask = rec.window(None, self.p["during"])
            return (float(err[mask].max()), "worst during the step") if mask.any() else (math.nan, "empty window")
        if self.p["at_step"] is None:
            return float(err[-1]), "at the end of the run"
        return float(err[rec.index_at_end(self.p["at_step"])]), ""


class MaxCableTension(Check):
    """Largest cable tension."""

    kind, unit = "max_cable_tension_n", "N"
    params = dict(_WINDOW) | {"phase": Param("str", default="all", choices=PHASES)}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        tension = np.maximum(c["cable_left_tension_n"], c["cable_right_tension_n"])
        mask = rec.window(self.p["phase"], self.p["during"])
        return (float(tension[mask].max()), "") if mask.any() else (math.nan, "empty window")


class TapeFolded(Check):
    """Time the tape spent folded (the driver's ``fold`` fault), s: a limit of 0 asks that it never folds."""

    kind, unit = "tape_folded_s", "s"
    params = dict(_WINDOW) | {"phase": Param("str", default="all", choices=PHASES)}

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        mask = rec.window(self.p["phase"], self.p["during"])
        if not mask.any():
            return math.nan, "empty window"
        folded = np.asarray(c["tape_folded"], dtype=bool) & mask
        if not folded.any():
            return 0.0, ""
        t = c["t_s"]
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        return float(folded.sum() * dt), f"first at t = {t[folded][0]:.2f} s"


class TapeContactStatics(Check):
    """The tape's contact force against its statics, while the world presses one proximal segment from the side.

    Over the window, the mean contact force on the tape against the mean of what the statics gives for the
    measured deflection at the measured station, with the rest of the arm hanging beyond it
    (:func:`aerial_tapearm.arm.tape.side_contact_force_n`): the relative difference |F / F_statics - 1|.
    The window must be a side contact throughout (90 % of its ticks) and press at least ``min_force_n``.
    """

    kind, unit = "tape_contact_statics", "fraction"
    params = {
        "during": Param("str", doc="the step label the tape is held pressed in"),
        "min_force_n": Param("float", 0.0, 1000.0, default=0.2, doc="the mean contact force must be at least this, N"),
    }

    def measure(self, rec: RunRecord) -> tuple[float, str]:
        c = rec.channels
        mask = rec.window(None, self.p["during"])
        if not mask.any():
            return math.nan, "empty window"
        statics = c["tape_contact_statics_n"][mask]
        side = np.isfinite(statics)
        if side.sum() < 0.9 * mask.sum():
            return math.nan, f"a side contact on the proximal tape in {int(side.sum())} of {int(mask.sum())} ticks (at least 90 % needed)"
        force = float(c["tape_contact_force_n"][mask][side].mean())
        expected = float(statics[side].mean())
        station = float(c["tape_contact_station_m"][mask][side].mean())
        deflection = float(c["tape_contact_deflection_m"][mask][side].mean())
        detail = f"{force:.3f} N against {expected:.3f} N from the statics, deflection {abs(deflection) * 1e3:.1f} mm at {station:.3f} m"
        if force < self.p["min_force_n"]:
            return math.nan, f"{detail}: below the {self.p['min_force_n']:g} N the check asks for"
        return abs(force / expected - 1.0), detail


CHECKS: dict[str, type[Check]] = {
    cls.kind: cls for cls in (MaxTilt, MaxArmSwing, MaxPositionError, ArmLengthError, ArmStowed, GroundClearance, ObjectHeld, ObjectLift, ThetaHold, L1Hold, TipError, MaxCableTension,
                              TapeContactStatics, TapeFolded)
}


def evaluate_checks(specs: tuple[CheckSpec, ...], rec: RunRecord) -> list[CheckResult]:
    """Evaluate every check of a scenario on a run."""
    return [CHECKS[s.kind](s).evaluate(rec) for s in specs]
