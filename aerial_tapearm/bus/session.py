"""Zenoh sessions from the project's JSON5 files (``bridges/zenoh/``), publishers with the key table's QoS, liveliness tokens.

Defaults: peer mode, multicast scouting off, explicit endpoints. ``loopback-peer`` (the default file)
connects to ``tcp/127.0.0.1:7447`` and listens on a free loopback port; the one node that hosts the bus
(the simulator, or the launcher) overrides ``listen=["tcp/127.0.0.1:7447"]``, and gossip scouting
(through that first link) lets the other peers find each other. Nothing here depends on the LAN.
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh

from aerial_tapearm.bus import BusConfigError, keys
from aerial_tapearm.bus.messages import encoding_schema
from aerial_tapearm.resources import data_path

_log = logging.getLogger(__name__)

DEFAULT_CONFIG = "loopback-peer"
MODES = ("peer", "client", "router")
_ENDPOINT_RE = re.compile(r"(tcp|udp|tls|quic|ws|unixsock-stream|unixpipe|serial|vsock)/\S+")
_RUST_LOCATION_RE = re.compile(r" at /\S+?\.rs:\d+\.?")
_PRIORITIES = {
    1: zenoh.Priority.REAL_TIME,
    2: zenoh.Priority.INTERACTIVE_HIGH,
    3: zenoh.Priority.INTERACTIVE_LOW,
    4: zenoh.Priority.DATA_HIGH,
    5: zenoh.Priority.DATA,
    6: zenoh.Priority.DATA_LOW,
    7: zenoh.Priority.BACKGROUND,
}


def config_path(config: str | Path) -> Path:
    """The JSON5 file a config name or path stands for.

    Args:
        config: A name of a file in ``bridges/zenoh/`` without ``.json5`` (``loopback-peer``, ``router``,
            ``client-userpass``, ``client-tls``), or a path to a JSON5 file.

    Raises:
        BusConfigError: No such file.
    """
    candidate = Path(config)
    if candidate.suffix == ".json5" or candidate.is_file() or len(candidate.parts) > 1:
        if not candidate.is_file():
            raise BusConfigError(f"{candidate}: no such zenoh configuration file")
        return candidate.resolve()
    by_name = data_path("bridges", "zenoh", f"{config}.json5")
    if not by_name.is_file():
        known = sorted(p.stem for p in data_path("bridges", "zenoh").glob("*.json5"))
        raise BusConfigError(f"no zenoh configuration named {config!r}; known: {', '.join(known)} (or give a path)")
    return by_name


def _reason(exc: BaseException) -> str:
    """Zenoh's error text on one line, without the Rust source locations it appends."""
    text = " ".join(str(exc).split())
    return _RUST_LOCATION_RE.sub("", text).strip() or type(exc).__name__


def _check_endpoints(what: str, endpoints: Sequence[str]) -> list[str]:
    if isinstance(endpoints, str):
        raise BusConfigError(f"{what} must be a list of endpoints, got the string {endpoints!r}")
    out = []
    for ep in endpoints:
        if not isinstance(ep, str) or _ENDPOINT_RE.fullmatch(ep) is None:
            raise BusConfigError(f"{what} endpoint {ep!r} is not of the form <protocol>/<address>, e.g. tcp/127.0.0.1:7447")
        out.append(ep)
    return out


def load_config(config: str | Path = DEFAULT_CONFIG, *, mode: str | None = None, connect: Sequence[str] | None = None,
                listen: Sequence[str] | None = None, multicast_scouting: bool = False) -> tuple[zenoh.Config, Path]:
    """Read a JSON5 configuration and apply the overrides.

    Args:
        config: A name in ``bridges/zenoh/`` or a path (see :func:`config_path`).
        mode: ``peer``, ``client`` or ``router``; None keeps the file's.
        connect: Endpoints to connect to (replace the file's); None keeps the file's.
        listen: Endpoints to listen on (replace the file's); None keeps the file's.
        multicast_scouting: Turn UDP multicast scouting on (off unless asked for, whatever the file says).

    Returns:
        The zenoh configuration and the file it came from.

    Raises:
        BusConfigError: A missing or malformed file (named), an unknown mode, a malformed endpoint.
    """
    path = config_path(config)
    try:
        cfg = zenoh.Config.from_file(str(path))
    except Exception as exc:
        raise BusConfigError(f"{path}: not a valid zenoh configuration: {_reason(exc)}") from None
    if mode is not None:
        if mode not in MODES:
            raise BusConfigError(f"zenoh mode {mode!r} is not one of {', '.join(MODES)}")
        cfg.insert_json5("mode", json.dumps(mode))
    if connect is not None:
        cfg.insert_json5("connect/endpoints", json.dumps(_check_endpoints("connect", connect)))
    if listen is not None:
        cfg.insert_json5("listen/endpoints", json.dumps(_check_endpoints("listen", listen)))
    cfg.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    return cfg, path


def open_session(config: str | Path = DEFAULT_CONFIG, *, mode: str | None = None, connect: Sequence[str] | None = None,
                 listen: Sequence[str] | None = None, multicast_scouting: bool = False) -> zenoh.Session:
    """Open a zenoh session (arguments as :func:`load_config`).

    Raises:
        BusConfigError: A bad configuration, or a session that cannot start (an endpoint that cannot be
            bound, a certificate file that is missing): one line naming the file and the endpoints.
    """
    cfg, path = load_config(config, mode=mode, connect=connect, listen=listen, multicast_scouting=multicast_scouting)
    try:
        session = zenoh.open(cfg)
    except Exception as exc:
        eps = f"listen {cfg.get_json('listen/endpoints')}, connect {cfg.get_json('connect/endpoints')}"
        raise BusConfigError(f"{path}: cannot open a zenoh session ({eps}): {_reason(exc)}") from None
    with _open_lock:
        _open_sessions[:] = [s for s in _open_sessions if not s.is_closed()]
        _open_sessions.append(session)
    return session


# Every session open_session opened, for close_open_sessions (zenoh sessions take no weak references).
_open_sessions: list[zenoh.Session] = []
_open_lock = threading.Lock()


def close_open_sessions() -> int:
    """Close every session :func:`open_session` opened in this process that is still open; returns how many.

    zenoh-python runs each subscriber's callbacks on a non-daemon Python thread that lives until its
    subscriber or session is closed, and the interpreter waits for those threads before it exits. A
    program that leaves a session open on an error path therefore never exits; calling this on the way
    out (the command line's ``main`` and the test session's end do) lets it.
    """
    with _open_lock:
        sessions, _open_sessions[:] = list(_open_sessions), []
    closed = 0
    for s in sessions:
        if not s.is_closed():
            with contextlib.suppress(Exception):  # a session whose runtime already failed: nothing left to close
                s.close()
            closed += 1
    return closed


def declare_publisher(session: zenoh.Session, key_expr: str, *, block: bool | None = None, remote_only: bool = False) -> zenoh.Publisher:
    """A publisher on a concrete key, with the QoS and the encoding (``application/cdr;<type>``) of its topic.

    Args:
        session: The session.
        key_expr: A key from :func:`keys.key` (never a wildcard).
        block: Override the congestion control (real-time mode publishes sensor streams with ``block=False``).
        remote_only: Send only to other sessions (a transport that delivers to its own process in memory).

    Raises:
        BusConfigError: A wildcard or a key that is not one of ours.
    """
    keys.check_publishable(key_expr)
    topic = keys.parse(key_expr).topic
    if not topic.msgtype:
        raise BusConfigError(f"{key_expr!r} is a liveliness key: declare a token, not a publisher")
    q = topic.qos
    blocking = q.block if block is None else block
    return session.declare_publisher(
        key_expr,
        encoding=zenoh.Encoding(encoding_schema(topic.msgtype)),
        congestion_control=zenoh.CongestionControl.BLOCK if blocking else zenoh.CongestionControl.DROP,
        priority=_PRIORITIES[q.priority],
        express=q.express,
        reliability=zenoh.Reliability.RELIABLE if q.reliable else zenoh.Reliability.BEST_EFFORT,
        allowed_destination=zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY,
    )


# ----------------------------------------------------------------------------- liveliness
def declare_alive(session: zenoh.Session, vehicle_id: str, node_id: str) -> zenoh.LivelinessToken:
    """Declare a node's liveliness token at ``tapearm/v1/<vehicle_id>/alive/<node_id>``.

    It disappears from every other session's view when this one closes or the link dies (within the
    lease, 10 s by default, for a link that dies without closing). Keep the token object alive.
    """
    return session.liveliness().declare_token(keys.key(keys.NODE_ALIVE, vehicle_id, node_id))


def alive_nodes(session: zenoh.Session, vehicle_id: str, timeout_s: float = 1.0) -> set[str]:
    """The node ids whose token is declared for a vehicle, asked of the network now.

    Args:
        session: The session asking.
        vehicle_id: The vehicle.
        timeout_s: How long to wait for the replies, s.
    """
    found: set[str] = set()
    for reply in session.liveliness().get(keys.pattern(keys.NODE_ALIVE, vehicle_id), timeout=timeout_s):
        if reply.ok is not None:
            node = keys.parse(str(reply.ok.key_expr)).node_id
            if node:
                found.add(node)
    return found


def watch_alive(session: zenoh.Session, vehicle_id: str, on_change: Callable[[str, bool], None]) -> Any:
    """Call ``on_change(node_id, alive)`` when a node's token appears or disappears (the ones already there are reported first).

    Returns:
        The liveliness subscriber; keep it, ``undeclare()`` it to stop.
    """
    lock = threading.Lock()

    def callback(sample: zenoh.Sample) -> None:
        try:
            node = keys.parse(str(sample.key_expr)).node_id
        except BusConfigError:
            return
        if node:
            with lock:
                try:
                    on_change(node, sample.kind == zenoh.SampleKind.PUT)
                except Exception:
                    _log.exception("liveliness handler for %s raised", sample.key_expr)

    return session.liveliness().declare_subscriber(keys.pattern(keys.NODE_ALIVE, vehicle_id), callback, history=True)
