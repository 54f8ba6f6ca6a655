"""The Zenoh bus: key expressions (keys), ROS 2 CDR messages (messages), sessions (session), guarded subscribers (guard).

Importing this package imports neither Zenoh nor rosbags: ``keys`` needs neither, ``messages`` needs
rosbags, ``session`` and ``guard`` need Zenoh. The errors every bus module raises live here.
"""

from __future__ import annotations

from aerial_tapearm.errors import TapeArmError, UserError

__all__ = ["BusConfigError", "BusError", "BusMessageError"]


class BusError(TapeArmError):
    """Base of the bus's errors."""


class BusConfigError(BusError, UserError):
    """A bad id, key, endpoint or session configuration file: one line that names the culprit and what is allowed."""


class BusMessageError(BusError):
    """A payload that cannot be encoded or decoded as the message its key carries.

    Args:
        key: The key expression (or the message type when no key is known).
        reason: What is wrong, in one line.
        kind: ``"malformed"`` (not decodable: truncated, trailing bytes, bad encapsulation, a value out
            of its enumeration), ``"wrong_type"`` (decodes, but is not the type the key carries) or
            ``"non_finite"`` (a NaN or infinite float). Guards count each kind apart.
    """

    KINDS = ("malformed", "wrong_type", "non_finite")

    def __init__(self, key: str, reason: str, kind: str = "malformed") -> None:
        if kind not in self.KINDS:
            raise ValueError(f"kind must be one of {self.KINDS}, got {kind!r}")
        self.key = key
        self.reason = reason
        self.kind = kind
        super().__init__(f"{key}: {reason}")
