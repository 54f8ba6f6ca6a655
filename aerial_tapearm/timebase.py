"""Simulation time on the nanosecond grid that ROS 2 time (``builtin_interfaces/Time``) carries.

Every clock reading the co-simulation hands out (to the arm driver, the flight controller, the
scenario) goes through :func:`quantize_s`, so a time that crossed the bus in a message header and one
that stayed in the process are the same float: the in-process run and the run over the bus compute
with bit-identical inputs.
"""

from __future__ import annotations

import math

NS_PER_S = 1_000_000_000


def to_ns(t_s: float) -> int:
    """Seconds to integer nanoseconds (rounded to the nearest); ``t_s`` must be finite."""
    if not math.isfinite(t_s):
        raise ValueError(f"time {t_s} s is not finite")
    return round(t_s * 1e9)


def split_ns(total_ns: int) -> tuple[int, int]:
    """Integer nanoseconds to ``(sec, nanosec)`` as ``builtin_interfaces/Time`` holds them."""
    sec, nanosec = divmod(int(total_ns), NS_PER_S)
    return int(sec), int(nanosec)


def from_sec_nanosec(sec: int, nanosec: int) -> float:
    """``(sec, nanosec)`` to seconds, the one way every part of the project does it."""
    return sec + nanosec * 1e-9


def quantize_s(t_s: float) -> float:
    """``t_s`` rounded to the nanosecond, as a message header would carry it back, s."""
    return from_sec_nanosec(*split_ns(to_ns(t_s)))
