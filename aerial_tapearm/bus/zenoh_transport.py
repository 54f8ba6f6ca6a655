"""The one tick loop's transport over Zenoh: each seam object as its ROS 2 CDR payload on its key (docs/bus.md).

Publishers get the QoS of their topic (:data:`aerial_tapearm.bus.keys.TOPICS`); subscriptions are
:class:`~aerial_tapearm.bus.guard.GuardedSubscriber` objects, so a malformed payload is counted and
dropped, never delivered; liveliness tokens say which nodes are there.

Participants that share a transport (a process's composed nodes, :func:`aerial_tapearm.nodes.loop.run_alone`)
get each other's objects in memory, at once and in order, as :class:`~aerial_tapearm.bus.transport.MemoryTransport`
delivers them; Zenoh carries a sample only to other sessions (publishers and subscribers are declared
remote-only), so nothing arrives twice.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from aerial_tapearm.bus import keys
from aerial_tapearm.bus.codecs import codec_of
from aerial_tapearm.bus.guard import GuardedSubscriber
from aerial_tapearm.bus.session import declare_alive, declare_publisher, watch_alive
from aerial_tapearm.bus.transport import AliveHandler, Handler, Transport


class ZenohTransport(Transport):
    """Seam objects over an open Zenoh session.

    Args:
        session: The session (see :func:`aerial_tapearm.bus.session.open_session`).
        vehicle_id: The vehicle every key is under.
        close_session: Close the session in :meth:`close`.
    """

    def __init__(self, session: Any, vehicle_id: str, *, close_session: bool = False) -> None:
        super().__init__(keys.check_id(vehicle_id, "vehicle_id"))
        self.session = session
        self._close_session = close_session
        self._keys = keys.VehicleKeys(vehicle_id)
        self._guards: list[GuardedSubscriber] = []
        self._pubs: list[Any] = []
        self._tokens: list[Any] = []
        self._watchers: list[Any] = []
        self._local: dict[tuple[str, str | None], list[Handler]] = {}

    def publisher(self, topic: str, node_id: str | None = None, *, drop_when_congested: bool = False) -> Callable[[Any], None]:
        encode = codec_of(topic).encode
        pub = declare_publisher(self.session, keys.key(topic, self.vehicle_id, node_id), block=False if drop_when_congested else None, remote_only=True)
        self._pubs.append(pub)
        put = pub.put
        deliver = self._local_handlers(self._local, topic, node_id)  # this process's own subscribers: in memory

        def publish(obj: Any) -> None:
            deliver(obj)
            put(encode(obj))

        return publish

    def subscribe(self, topic: str, handler: Handler, node_id: str | None = None) -> None:
        self._local.setdefault((topic, node_id), []).append(handler)
        decode = codec_of(topic).decode
        per_node = keys.TOPICS[topic].per_node
        expr = keys.key(topic, self.vehicle_id, node_id) if (node_id is not None or not per_node) else keys.pattern(topic, self.vehicle_id)
        cond = self.cond

        def deliver(_key: str, obj: Any) -> None:
            with cond:
                handler(obj)
                cond.notify_all()

        self._guards.append(GuardedSubscriber(self.session, expr, deliver, decoder=lambda _k, p, s: decode(p, s), remote_only=True))

    def declare_alive(self, node_id: str) -> None:
        self._tokens.append(declare_alive(self.session, self.vehicle_id, node_id))

    def watch_alive(self, handler: AliveHandler) -> None:
        cond = self.cond

        def on_change(node: str, alive: bool) -> None:
            with cond:
                handler(node, alive)
                cond.notify_all()

        self._watchers.append(watch_alive(self.session, self.vehicle_id, on_change))

    def guards(self) -> list[Any]:
        return list(self._guards)

    def close(self) -> None:
        for t in self._tokens:
            t.undeclare()
        for w in self._watchers:
            w.undeclare()
        for g in self._guards:
            g.close()
        for p in self._pubs:
            p.undeclare()
        self._tokens, self._watchers, self._guards, self._pubs = [], [], [], []
        if self._close_session:
            self.session.close()
