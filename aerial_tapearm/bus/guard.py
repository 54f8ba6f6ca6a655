"""A subscriber that decodes and checks every sample, counts and drops the bad ones, and never raises into Zenoh's thread.

A node subscribes through :class:`GuardedSubscriber`; its handler only ever sees decoded, checked
messages. A malformed, wrong-type or non-finite payload is counted for the key it arrived on, logged
once (then at most once per ``log_interval_s`` per key, with the count of the ones not logged) and
dropped; so is an exception raised by the handler itself. :func:`node_status_msg` turns the counters
into the node's ``status/<node_id>`` message.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import zenoh

from aerial_tapearm.bus import BusConfigError, BusMessageError, keys
from aerial_tapearm.bus.messages import decode, header, msg_class, msgtype_of

_log = logging.getLogger(__name__)

_CDR = "application/cdr"
_RAW = "zenoh/bytes"  # zenoh's default: what a publisher that sets no encoding sends


@dataclass
class KeyCounters:
    """What arrived on one key and what became of it.

    Attributes:
        received: Samples that arrived.
        accepted: Decoded, checked and handed to the handler.
        malformed: Not decodable (truncated, trailing bytes, bad encapsulation, a value out of its enumeration).
        wrong_type: Decodable, but not the type the key carries (or an unknown key, or another encoding).
        non_finite: Holding a NaN or an infinity.
        callback_errors: The handler raised.
    """

    received: int = 0
    accepted: int = 0
    malformed: int = 0
    wrong_type: int = 0
    non_finite: int = 0
    callback_errors: int = 0

    @property
    def dropped(self) -> int:
        """Samples that did not reach the handler."""
        return self.malformed + self.wrong_type + self.non_finite


def _schema(encoding: str) -> tuple[bool, str | None]:
    """(acceptable, schema) of a sample's encoding string."""
    base, _, schema = encoding.partition(";")
    if base == _RAW:
        return True, None
    if base == _CDR:
        return True, schema or None
    return False, None


class GuardedSubscriber:
    """Subscribe to a key expression (a wildcard is fine) and hand checked messages to ``handler(key, msg)``.

    Args:
        session: The zenoh session.
        key_expr: What to subscribe to, e.g. ``keys.pattern("sim/ack", "x500")``.
        handler: Called in Zenoh's thread with the concrete key and the decoded message; keep it short.
            What it raises is counted and logged, never propagated.
        log_interval_s: At most one log line per key and per this many seconds (wall clock), s.
        logger: Where to log (this module's logger by default).
        raw_handler: If given, called instead of ``handler`` as ``raw_handler(key, msg, payload, received_ns)``
            with the payload's bytes as they arrived and the wall-clock receive time in ns (a recorder).
        decoder: ``decoder(key, payload, schema) -> msg``: how a payload becomes what the handler gets,
            raising ``BusMessageError`` for a bad one (default :func:`aerial_tapearm.bus.messages.decode`,
            a rosbags message object; the hot path's decoders in ``messages`` return the project's values).
        remote_only: Take only samples from other sessions (a transport that delivers its own in memory).
    """

    def __init__(self, session: zenoh.Session, key_expr: str, handler: Callable[[str, Any], None] | None = None, *,
                 log_interval_s: float = 10.0, logger: logging.Logger | None = None,
                 raw_handler: Callable[[str, Any, bytes, int], None] | None = None,
                 decoder: Callable[[str, bytes, str | None], Any] | None = None, remote_only: bool = False) -> None:
        if handler is None and raw_handler is None:
            raise ValueError("GuardedSubscriber needs a handler or a raw_handler")
        self.key_expr = key_expr
        self._handler = handler
        self._raw_handler = raw_handler
        self._decoder = decoder
        self._log_interval_s = float(log_interval_s)
        self._logger = logger or _log
        self._lock = threading.Lock()
        self._counters: dict[str, KeyCounters] = {}
        self._last_log: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        # remote_only: a transport that delivers its own process's samples in memory takes only other sessions' here
        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        self._subscriber = session.declare_subscriber(key_expr, self._on_sample, allowed_origin=origin)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # Zenoh's callback thread: nothing may escape from here.
        received_ns = time.time_ns()
        key = "?"
        try:
            key = str(sample.key_expr)
            with self._lock:
                c = self._counters.setdefault(key, KeyCounters())
                c.received += 1
            try:
                ok, schema = _schema(str(sample.encoding))
                if not ok:
                    raise BusMessageError(key, f"encoding {sample.encoding} is not {_CDR}", "wrong_type")
                payload = sample.payload.to_bytes()
                if self._decoder is None:
                    msg = decode(msgtype_of(key), payload, schema=schema)
                else:
                    msg = self._decoder(key, payload, schema)
            except (BusMessageError, BusConfigError) as exc:
                kind = exc.kind if isinstance(exc, BusMessageError) else "wrong_type"
                reason = exc.reason if isinstance(exc, BusMessageError) else str(exc)
                with self._lock:
                    setattr(c, kind, getattr(c, kind) + 1)
                self._rate_limited(key, logging.WARNING, f"dropped a {kind} sample on %s: %s", key, reason)
                return
            with self._lock:
                c.accepted += 1
            try:
                if self._raw_handler is not None:
                    self._raw_handler(key, msg, payload, received_ns)
                elif self._handler is not None:
                    self._handler(key, msg)
            except Exception as exc:
                with self._lock:
                    c.callback_errors += 1
                self._rate_limited(key, logging.ERROR, "handler for %s raised %s: %s", key, type(exc).__name__, exc)
        except Exception:  # a bug here must not kill the subscriber either
            self._logger.exception("guard on %s failed on a sample of %s", self.key_expr, key)

    def _rate_limited(self, key: str, level: int, fmt: str, *args: Any) -> None:
        now = time.monotonic()
        with self._lock:
            last = self._last_log.get(key)
            if last is not None and now - last < self._log_interval_s:
                self._suppressed[key] = self._suppressed.get(key, 0) + 1
                return
            self._last_log[key] = now
            skipped = self._suppressed.pop(key, 0)
        if skipped:
            fmt += f" ({skipped} more not logged in the last {self._log_interval_s:g} s)"
        self._logger.log(level, fmt, *args)

    def counters(self) -> dict[str, KeyCounters]:
        """A copy of the counters, per concrete key that has received anything."""
        with self._lock:
            return {k: dataclasses.replace(v) for k, v in self._counters.items()}

    def total(self) -> KeyCounters:
        """The counters summed over every key."""
        out = KeyCounters()
        for c in self.counters().values():
            for f in dataclasses.fields(KeyCounters):
                setattr(out, f.name, getattr(out, f.name) + getattr(c, f.name))
        return out

    def close(self) -> None:
        """Stop receiving."""
        self._subscriber.undeclare()


def node_status_msg(node_id: str, t_s: float, guards: Iterable[GuardedSubscriber], tick: int = 0) -> Any:
    """The ``tapearm_msgs/NodeStatus`` of a node from its guards' counters (one entry per key, sorted)."""
    merged: dict[str, KeyCounters] = {}
    for g in guards:
        for key, c in g.counters().items():
            m = merged.setdefault(key, KeyCounters())
            for f in dataclasses.fields(KeyCounters):
                setattr(m, f.name, getattr(m, f.name) + getattr(c, f.name))
    names = sorted(merged)

    def col(field: str) -> Any:
        return np.array([getattr(merged[k], field) for k in names], dtype=np.uint64)

    return msg_class("tapearm_msgs/msg/NodeStatus")(
        header=header(t_s), node_id=keys.check_id(node_id, "node_id"), tick=int(tick), keys=names,
        received=col("received"), accepted=col("accepted"), malformed=col("malformed"),
        wrong_type=col("wrong_type"), non_finite=col("non_finite"), callback_errors=col("callback_errors"),
    )
