"""The package's exception hierarchy: one base, and the user-facing errors the CLI reports in one line."""

from __future__ import annotations


class TapeArmError(Exception):
    """Base of every error this package raises on purpose."""


class UserError(TapeArmError):
    """A mistake in what a user asked for or wrote: the CLI prints it in one line and exits with code 2."""


class SpecError(UserError):
    """A data file (arm spec, vehicle spec, scenario) is malformed or out of range.

    Args:
        path: The file, or a description of where the value came from.
        key: The dotted key inside the file, e.g. ``tape.thickness_m``; empty for file-level errors.
        message: What is wrong, with the allowed range where one applies.
    """

    def __init__(self, path: object, key: str, message: str) -> None:
        self.path = str(path)
        self.key = key
        self.message = message
        where = f"{self.path}: {key}" if key else self.path
        super().__init__(f"{where}: {message}")


class LimitError(UserError):
    """A value given by a user lies outside the range the arm or the model allows.

    Args:
        name: The quantity, with its unit in the name (``theta_deg``).
        value: The value asked for.
        low: The smallest allowed value (``None`` when unbounded below).
        high: The largest allowed value (``None`` when unbounded above).
    """

    def __init__(self, name: str, value: float, low: float | None, high: float | None) -> None:
        self.name = name
        self.value = value
        self.low = low
        self.high = high
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        super().__init__(f"{name} = {value:g} is outside the allowed range [{lo}, {hi}]")


class UnreachableError(UserError):
    """A tip target that no configuration of the arm reaches.

    Args:
        target_m: The target (x, y) in the arm plane, metres.
        limit: Which limit is violated: ``hinge_angle``, ``l1_min``, ``l2_min`` or ``tape_length``.
        excess: By how much the best configuration still violates it, in ``unit``.
        unit: Unit of ``excess`` (``deg`` or ``m``).
        detail: Optional further explanation.
    """

    def __init__(self, target_m: tuple[float, float], limit: str, excess: float, unit: str, detail: str = "") -> None:
        self.target_m = target_m
        self.limit = limit
        self.excess = excess
        self.unit = unit
        x, y = target_m
        msg = f"target (x={x:.4g} m, y={y:.4g} m) is unreachable: violates {limit} by {excess:.4g} {unit}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)
