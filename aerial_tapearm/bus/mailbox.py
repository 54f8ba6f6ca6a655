"""What a participant's subscriptions deliver, kept by tick or stamp behind one condition."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any


class Mailbox:
    """A few of each kind of message, by stamp (ns) or tick, behind one condition.

    Args:
        keep: How many entries each box keeps (the newest).
        cond: The condition to guard them with (a transport's, so one wait covers every delivery).
    """

    def __init__(self, keep: int = 64, cond: threading.Condition | None = None) -> None:
        self.cond = cond if cond is not None else threading.Condition(threading.RLock())
        self._keep = int(keep)

    def keep(self, box: dict[int, Any], k: int, value: Any, first: bool = False) -> None:
        """Store ``value`` under ``k`` (call with :attr:`cond` held); with ``first``, an entry already there stays."""
        if first and k in box:
            return
        box[k] = value
        if len(box) > self._keep:
            for old in sorted(box)[: len(box) - self._keep]:
                del box[old]

    def stamped(self, box: dict[int, Any]) -> Callable[[str, tuple[int, Any]], None]:
        """A subscriber handler for decoders that return ``(stamp_ns, value)``: keeps it in ``box`` and wakes the waiters."""

        def handler(_key: str, stamped: tuple[int, Any]) -> None:
            with self.cond:
                self.keep(box, stamped[0], stamped[1])
                self.cond.notify_all()

        return handler


class TickQueue:
    """The ticks a companion participant (the arm driver, the mission) has still to answer.

    The vehicle side steps tick N once the answers to tick N - 1 are in (docs/bus.md, "the handshake"), so
    it may publish tick N + 1 before a companion has answered N. In lockstep a companion answers every tick,
    in order: :meth:`next` is the oldest one not answered. In real time (the tick says so) it answers the
    newest and skips the rest, as a computer that fell behind does. Call it with the mailbox's condition held.

    Args:
        keep: How many unanswered ticks it keeps (the newest).
    """

    def __init__(self, keep: int = 8) -> None:
        self._ticks: dict[int, Any] = {}
        self._keep = int(keep)
        self.answered = 0  # the tick answered last
        self.newest: Any = None  # the tick received last

    def put(self, t: Any) -> bool:
        """Keep tick ``t`` (anything with ``tick`` and ``realtime``); True when that tick was seen before (published again)."""
        again = t.tick in self._ticks or 0 < t.tick <= self.answered
        self.newest = t
        if t.tick > self.answered:
            self._ticks[t.tick] = t
            if len(self._ticks) > self._keep:
                for old in sorted(self._ticks)[: len(self._ticks) - self._keep]:
                    del self._ticks[old]
        return again

    def next(self) -> Any:
        """The tick to answer now (None: none): the oldest not answered in lockstep, the newest in real time."""
        if not self._ticks:
            return None
        newest = self._ticks[max(self._ticks)]
        return newest if newest.realtime else self._ticks[min(self._ticks)]

    def done(self, k: int) -> None:
        """Tick ``k`` is answered: it and every tick before it are dropped."""
        self.answered = k
        for old in [t for t in self._ticks if t <= k]:
            del self._ticks[old]

    def clear(self) -> None:
        """Forget every tick (the vehicle side restarted: its ticks start at 1 again)."""
        self._ticks.clear()
        self.answered = 0
        self.newest = None
