"""The transport the one tick loop runs over: topics of seam objects, in memory (``tapearm run``) or over Zenoh (``tapearm up``).

A participant of the loop (:mod:`aerial_tapearm.nodes.loop`) publishes and subscribes by topic name
(:data:`aerial_tapearm.bus.keys.TOPICS`) with the objects of :mod:`aerial_tapearm.bus.seam`; it never
sees a key, a payload or a session. Deliveries run their handlers with :attr:`Transport.cond` held and
notify it, so a participant waits for its inputs with one ``cond.wait_for``.

:class:`MemoryTransport` delivers synchronously, in the order of publication, to the handlers of every
participant in the process: the in-process run. :class:`~aerial_tapearm.bus.zenoh_transport.ZenohTransport`
encodes each object as its ROS 2 CDR payload and decodes it on the other side (the same values, exactly).
No Zenoh here.
"""

from __future__ import annotations

import abc
import threading
from collections.abc import Callable
from typing import Any

Handler = Callable[[Any], None]
AliveHandler = Callable[[str, bool], None]


class Transport(abc.ABC):
    """Publish and subscribe seam objects by topic, and know which nodes are there.

    Args:
        vehicle_id: The vehicle every topic is under.
    """

    def __init__(self, vehicle_id: str) -> None:
        self.vehicle_id = vehicle_id
        self.cond = threading.Condition(threading.RLock())

    @abc.abstractmethod
    def publisher(self, topic: str, node_id: str | None = None, *, drop_when_congested: bool = False) -> Callable[[Any], None]:
        """A function that publishes one object on ``topic`` (per-node topics: under ``node_id``).

        Args:
            topic: A topic name, e.g. ``arm/actuators``.
            node_id: For a per-node topic (``sim/ack``), the node.
            drop_when_congested: Real-time sensor streams: drop a sample rather than block (Zenoh only).
        """

    @abc.abstractmethod
    def subscribe(self, topic: str, handler: Handler, node_id: str | None = None) -> None:
        """Call ``handler(obj)`` (with :attr:`cond` held) for every object published on ``topic``
        (per-node topics: from ``node_id``, or from every node when None)."""

    @abc.abstractmethod
    def declare_alive(self, node_id: str) -> None:
        """Say that ``node_id`` is here (a liveliness token over Zenoh), until :meth:`close`."""

    @abc.abstractmethod
    def watch_alive(self, handler: AliveHandler) -> None:
        """Call ``handler(node_id, alive)`` (with :attr:`cond` held) for every node of the vehicle that comes or goes,
        and at once for those already there."""

    def _local_handlers(self, handlers: dict[tuple[str, str | None], list[Handler]], topic: str, node_id: str | None) -> Callable[[Any], None] | None:
        """A function handing an object published on ``topic`` (from ``node_id``) to this process's handlers in ``handlers``,
        in order, with :attr:`cond` held, then notifying it; None when no handler is there nor can come (no per-node key)."""
        exact = handlers.setdefault((topic, node_id), [])
        wild = handlers.setdefault((topic, None), []) if node_id is not None else []
        cond = self.cond

        def deliver(obj: Any) -> None:
            if not (exact or wild):
                return
            with cond:
                for h in exact:
                    h(obj)
                for h in wild:
                    h(obj)
                cond.notify_all()

        return deliver

    def guards(self) -> list[Any]:
        """The subscriptions' counters of malformed payloads (for ``status/<node>``); none in memory."""
        return []

    def close(self) -> None:  # noqa: B027 - optional
        """Undeclare everything this transport declared."""


class MemoryTransport(Transport):
    """All the participants in one process: publishing calls every subscriber's handler at once, in order.

    Args:
        vehicle_id: The vehicle.
    """

    def __init__(self, vehicle_id: str = "sim0") -> None:
        super().__init__(vehicle_id)
        self._handlers: dict[tuple[str, str | None], list[Handler]] = {}
        self._alive: set[str] = set()
        self._watchers: list[AliveHandler] = []
        self.published: dict[str, int] = {}

    def publisher(self, topic: str, node_id: str | None = None, *, drop_when_congested: bool = False) -> Callable[[Any], None]:
        deliver = self._local_handlers(self._handlers, topic, node_id)
        count = self.published

        def put(obj: Any) -> None:
            count[topic] = count.get(topic, 0) + 1
            deliver(obj)

        return put

    def subscribe(self, topic: str, handler: Handler, node_id: str | None = None) -> None:
        self._handlers.setdefault((topic, node_id), []).append(handler)

    def declare_alive(self, node_id: str) -> None:
        with self.cond:
            self._alive.add(node_id)
            for w in self._watchers:
                w(node_id, True)
            self.cond.notify_all()

    def watch_alive(self, handler: AliveHandler) -> None:
        with self.cond:
            self._watchers.append(handler)
            for n in sorted(self._alive):
                handler(n, True)
