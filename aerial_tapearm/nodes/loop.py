"""The one tick loop: participants that wait for their inputs and step, over an in-memory or a Zenoh transport.

A :class:`Participant` is one side of the aircraft's seam: the vehicle side (``nodes/sim.py``: physics,
sensors, autopilot), the arm driver (``nodes/arm.py``), the mission (``scenario/mission_node.py``).
All of the tick logic (what each waits for, what it does with it, what it publishes, how it starts,
holds and ends) lives in them; the two drivers here only decide when to call them:

- :func:`run_in_process`: every participant in one thread over a
  :class:`~aerial_tapearm.bus.transport.MemoryTransport`, stepping whichever is ready, in a fixed order
  (``tapearm run``; deterministic);
- :func:`run_alone`: one participant in its own process over a
  :class:`~aerial_tapearm.bus.zenoh_transport.ZenohTransport`, waiting on the transport's condition
  (``tapearm node ...``, and the mission in ``tapearm up``).

Both call the same ``ready()`` and ``step()`` with the same inputs, so a lockstep run over Zenoh gives
the in-process numbers exactly.
"""

from __future__ import annotations

import abc
import threading
import time
from collections.abc import Callable, Sequence

from aerial_tapearm.bus.transport import Transport
from aerial_tapearm.errors import TapeArmError


class LoopStalled(TapeArmError):
    """No participant of an in-process run could step: one waits for an input nobody sends (a bug, not a user's mistake)."""


class NodeExit(TapeArmError):
    """A participant ends its node: ``code`` is the exit code (0 a clean end, 1 a peer it cannot run without is gone)."""

    def __init__(self, code: int, reason: str = "") -> None:
        super().__init__(reason or f"exit {code}")
        self.code = code


class Participant(abc.ABC):
    """One side of the seam, stepped by the loop.

    Attributes:
        node_id: Its id on the bus (its liveliness token, its per-node keys).
        finished: Set when it has nothing more to do (the mission's end; a bounded run's last tick).
    """

    node_id: str = "node"
    finished: bool = False

    @abc.abstractmethod
    def attach(self, transport: Transport) -> None:
        """Declare its publishers and subscriptions (before its liveliness token is declared)."""

    def start(self) -> None:  # noqa: B027 - optional
        """Begin, once every participant of the run is attached (the vehicle side publishes tick 1 here)."""

    @abc.abstractmethod
    def ready(self) -> bool:
        """Whether it can step now (called with the transport's condition held; must not block)."""

    @abc.abstractmethod
    def step(self) -> None:
        """Do one step with the inputs that made it ready, and publish what it has."""

    def idle(self) -> None:  # noqa: B027 - optional
        """Called when a wait for :meth:`ready` timed out (a node alone): peers lost, deadlines; may raise :class:`NodeExit`."""

    def wait_s(self) -> float:
        """Longest wait for :meth:`ready` before :meth:`idle` is called, wall s."""
        return 0.05

    def waiting_for(self) -> str:
        """What it waits for, in words (for :class:`LoopStalled`)."""
        return "its inputs"

    def close(self) -> None:  # noqa: B027 - optional
        """Release what it holds (logs, files); called once at the end."""


def _begin(participants: Sequence[Participant], transport: Transport) -> None:
    """Attach every participant, then declare each one alive, then start each: a participant's subscriptions are all
    there before any liveliness token says it is (the vehicle side publishes tick 1 once the tokens are there)."""
    for p in participants:
        p.attach(transport)
    for p in participants:
        transport.declare_alive(p.node_id)
    for p in participants:
        p.start()


def run_in_process(participants: Sequence[Participant], transport: Transport, *, after_round: Callable[[], None] | None = None) -> None:
    """Run participants together in this thread until one of them has finished.

    Each round steps, in the order given, every participant that is ready; a round in which none is
    ready stops the run with :class:`LoopStalled`.

    Args:
        participants: In the order they step within a round (the vehicle side, the mission, the arm).
        transport: Their transport (a :class:`~aerial_tapearm.bus.transport.MemoryTransport`).
        after_round: Called after every round that stepped (a video capture).
    """
    _begin(participants, transport)
    while not any(p.finished for p in participants):
        stepped = False
        for p in participants:
            if p.ready():
                p.step()
                stepped = True
        if not stepped:
            raise LoopStalled("the tick loop stalled: " + "; ".join(f"{p.node_id} waits for {p.waiting_for()}" for p in participants))
        if after_round is not None:
            after_round()


def run_alone(participant: Participant | Sequence[Participant], transport: Transport, stop: threading.Event, *,
              on_idle: Callable[[], None] | None = None, after_step: Callable[[], None] | None = None) -> None:
    """Run one participant (or several: a process's participants) until one has finished or ``stop`` is set.

    Wait until one of them is ready and step every one that is, in the order given; when the wait times
    out, call :meth:`Participant.idle` of each. Several participants in one process are the companion
    computer's nodes composed in one process, as a ROS 2 component container does: they share the
    transport, so what one publishes reaches the other in memory (``ZenohTransport``) and crosses the
    network only for subscribers in other processes.

    Args:
        participant: The participant, or the participants in their order within a round.
        transport: Their transport (a Zenoh one; deliveries notify its condition).
        stop: Set by SIGINT/SIGTERM.
        on_idle: Called after the participants' own :meth:`Participant.idle` (a launcher checks its nodes).
        after_step: Called after every round that stepped (a node's 1 Hz status).
    """
    parts = [participant] if isinstance(participant, Participant) else list(participant)
    _begin(parts, transport)
    cond = transport.cond

    def any_ready() -> bool:
        return any(p.ready() for p in parts)

    while not stop.is_set() and not any(p.finished for p in parts):
        # ready, step and idle run with the condition held: the transport's deliveries (other threads) wait, so a
        # participant sees one consistent set of inputs for the whole of a step
        with cond:
            ok = cond.wait_for(any_ready, timeout=min(p.wait_s() for p in parts))
            if ok:
                for p in parts:
                    if p.ready():
                        p.step()
                        if p.finished:
                            break
            else:
                for p in parts:
                    p.idle()
        hook = after_step if ok else on_idle
        if hook is not None:
            hook()


def monotonic_s() -> float:
    """The wall clock every participant measures waits and deadlines with, s."""
    return time.monotonic()
