"""Numbers as MJCF attribute text, shared by every MJCF generator."""

from __future__ import annotations


def mjcf_number(x: float) -> str:
    """A number as MJCF text, with full precision (``repr`` of the float)."""
    return repr(float(x))


def mjcf_vector(*xs: float) -> str:
    """Numbers as a space-separated MJCF vector."""
    return " ".join(mjcf_number(x) for x in xs)
