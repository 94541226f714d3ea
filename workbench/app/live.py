"""A live view: a Foxglove WebSocket server (foxglove-sdk) publishing the channels of a recording
as the scans arrive — LaserScan, JointState, pose, /tf, /tf_static, the URDF, and the map
channels of `workbench.io.foxglove` — so the Foxglove app shows a run while it runs.

Open it in Foxglove: *Open connection* → *Foxglove WebSocket* → ``ws://127.0.0.1:8765``.
The server speaks the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``).
Messages published once (/tf_static, /robot_description) and the newest map are latched: a
client that subscribes later gets them again — once per topic however many subscribe at once
(one resend at most every `RELATCH_S` s per topic, on one thread; the SDK cannot address one
client, so the clients already subscribed get the copy too).

A viewer cannot be turned against the run: the SDK's server listens on a private loopback port
behind `workbench.app.liveguard.Guard` (``Origin`` checked, at most `MAX_CLIENTS` clients, a
client that does not take its bytes dropped and counted), every client has a queue of
`BACKLOG` messages in the SDK (the oldest dropped when full), and publishing never waits for a
client.
"""

from __future__ import annotations

import logging
import threading
from typing import Any

from workbench.errors import WorkbenchError

__all__ = [
    "BACKLOG",
    "DEFAULT_PORT",
    "LATCHED",
    "LINGER_S",
    "MAX_CLIENTS",
    "RELATCH_S",
    "LiveServer",
    "LiveServerError",
    "parse_live",
]

log = logging.getLogger(__name__)

DEFAULT_PORT = 8765
#: clients connected at once (one more is refused with 503)
MAX_CLIENTS = 8
#: messages queued per client in the SDK (the oldest is dropped when a client lags)
BACKLOG = 256
#: seconds between two resends of one latched topic, however many clients subscribe
RELATCH_S = 0.5
#: how long `LiveServer.close` waits at most for queued messages to reach a subscribed client
LINGER_S = 3.0
#: topics whose last message a late subscriber gets again
LATCHED = frozenset(
    (
        "/tf_static",
        "/robot_description",
        "/map/height",
        "/map/obstacle_memory",
        "/map/obstacles",
    )
)


class LiveServerError(WorkbenchError, ValueError):
    """A bad --live address, or a server that cannot start; the message names it."""


def parse_live(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` → (host, port); the host defaults to 127.0.0.1 (this machine only).

    >>> parse_live("8765")
    ('127.0.0.1', 8765)
    >>> parse_live("0.0.0.0:9000")
    ('0.0.0.0', 9000)
    """
    host, sep, port = str(text).rpartition(":")
    if not sep:
        host = "127.0.0.1"
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535 or (sep and not host):
        msg = (
            f"--live {text!r}: expected [HOST:]PORT, e.g. 8765 or 127.0.0.1:8765 (0: any free port)"
        )
        raise LiveServerError(msg)
    return host, number


class _Listener:
    def __init__(self, server: LiveServer) -> None:
        self.server = server

    def on_subscribe(self, client: Any, channel: Any) -> None:
        # after the subscription is in place: resend the latched message of the channel
        self.server._want_relatch(str(channel.topic))
        with self.server._lock:
            self.server._subscribed_topics.add(str(channel.topic))
            self.server._subscriptions.add((_client_id(client), str(channel.topic)))
        self.server._subscribed.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        # the sdk calls this for every subscription of a client that disconnects, too
        with self.server._lock:
            self.server._subscriptions.discard((_client_id(client), str(channel.topic)))


def _client_id(client: Any) -> Any:
    return getattr(client, "id", id(client))


class LiveServer:
    """Publish encoded messages (`workbench.messages.Encoded`, as `drivers.recording` and
    `workbench.io.foxglove` make them: anything with topic, schema_name, schema_encoding, schema,
    message_encoding, data, log_ns) to Foxglove clients over WebSocket.

    Parameters
    ----------
    host : str
        Address to bind (default 127.0.0.1: this machine only; 0.0.0.0 for the network).
    port : int
        TCP port (8765, Foxglove's default; 0 picks a free one, see `port`).
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = DEFAULT_PORT,
        *,
        name: str = "turret-workbench",
        allowed_origins: Any = None,
        max_clients: int = MAX_CLIENTS,
    ) -> None:
        import foxglove

        from workbench.app.liveguard import FOXGLOVE_ORIGINS, Guard

        self._foxglove = foxglove
        self.context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._lock = threading.Lock()
        self._subscribed = threading.Event()
        self._subscribed_topics: set[str] = set()
        #: (client, topic) of every subscription in place now
        self._subscriptions: set[tuple[Any, str]] = set()
        self._relatch_due: dict[str, float] = {}  # topic → monotonic time of its next resend
        self._relatch_sent: dict[str, float] = {}
        self._relatch_wake = threading.Event()
        self._closing = threading.Event()
        #: latched resends sent (each to every subscriber of its topic)
        self.relatched = 0
        try:
            self.server = foxglove.start_server(
                name=name,
                host="127.0.0.1",
                port=0,  # private: clients come in through the guard
                context=self.context,
                server_listener=_Listener(self),
                message_backlog_size=BACKLOG,
            )
        except Exception as err:  # the sdk raises its own error types
            msg = f"--live {host}:{port}: the Foxglove WebSocket server does not start: {err}"
            raise LiveServerError(msg) from err
        try:
            self.guard = Guard(
                host,
                port,
                ("127.0.0.1", self._sdk_port()),
                allowed_origins=FOXGLOVE_ORIGINS if allowed_origins is None else allowed_origins,
                max_clients=max_clients,
            )
        except OSError as err:
            self.server.stop()
            msg = f"--live {host}:{port}: the live view cannot listen there: {err}"
            raise LiveServerError(msg) from err
        self._relatcher = threading.Thread(
            target=self._relatch_loop, name="live-relatch", daemon=True
        )
        self._relatcher.start()
        self.host = host
        self.published = 0

    def _sdk_port(self) -> int:
        port = self.server.port  # a property in foxglove-sdk 0.30 (a method before)
        return int(port() if callable(port) else port)

    @property
    def port(self) -> int:
        """The port clients connect to (the guard's)."""
        return self.guard.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _channel(self, m: Any) -> Any:
        channel = self._channels.get(m.topic)
        if channel is None:
            schema = self._foxglove.Schema(
                name=m.schema_name, encoding=m.schema_encoding, data=bytes(m.schema)
            )
            channel = self._foxglove.Channel(
                m.topic, message_encoding=m.message_encoding, schema=schema, context=self.context
            )
            self._channels[m.topic] = channel
        return channel

    def advertise(self, specs: Any) -> None:
        """Announce channels before their first message (`specs`: messages whose data is
        ignored), so a client can subscribe to everything before a run starts."""
        with self._lock:
            for m in specs:
                self._channel(m)

    def wait_for_client(self, timeout: float | None = None, *, settle: float = 0.5) -> bool:
        """Block until a client has subscribed to every advertised channel (a client that takes
        only some: until `settle` s after its first subscription passed with no new one); False
        on timeout. Messages sent before a subscription is in place are lost to that client."""
        import time

        if not self._subscribed.wait(timeout):
            return False
        last, count = time.monotonic(), -1
        while True:
            with self._lock:
                wanted, have = set(self._channels), set(self._subscribed_topics)
            if wanted <= have:
                return True
            if len(have) != count:
                last, count = time.monotonic(), len(have)
            elif time.monotonic() - last >= settle:
                return True
            threading.Event().wait(0.02)

    def publish(self, m: Any) -> None:
        """Send one message to every client subscribed to its topic."""
        with self._lock:
            channel = self._channel(m)
            if m.topic in LATCHED:
                self._latched[m.topic] = (bytes(m.data), int(m.log_ns))
        channel.log(bytes(m.data), log_time=int(m.log_ns))
        self.published += 1

    def publish_all(self, messages: Any) -> None:
        for m in messages:
            self.publish(m)

    def _want_relatch(self, topic: str) -> None:
        """A client subscribed to `topic`: resend its latched message soon (after the
        subscription is in place), once for every subscription that comes meanwhile."""
        import time

        with self._lock:
            if topic not in self._relatch_due:
                soonest = self._relatch_sent.get(topic, -RELATCH_S) + RELATCH_S
                self._relatch_due[topic] = max(time.monotonic() + 0.05, soonest)
        self._relatch_wake.set()

    def _relatch_loop(self) -> None:
        import time

        while not self._closing.is_set():
            with self._lock:
                due = min(self._relatch_due.values(), default=None)
            timeout = None if due is None else max(0.0, due - time.monotonic())
            if timeout is None or timeout > 0:
                self._relatch_wake.wait(timeout)
                self._relatch_wake.clear()
                continue
            now = time.monotonic()
            with self._lock:
                topics = [t for t, d in self._relatch_due.items() if d <= now]
                for topic in topics:
                    del self._relatch_due[topic]
                    self._relatch_sent[topic] = now
            for topic in topics:
                self._relatch(topic)

    def _relatch(self, topic: str) -> None:
        with self._lock:
            latched = self._latched.get(topic)
            channel = self._channels.get(topic)
        if latched is not None and channel is not None:
            channel.log(latched[0], log_time=latched[1])
            self.relatched += 1

    @property
    def clients_subscribed(self) -> int:
        """How many clients hold a subscription now."""
        with self._lock:
            return len({c for c, _ in self._subscriptions})

    def close(self, *, linger: float = LINGER_S) -> None:
        """Stop the server (clients are disconnected). While a client is still subscribed, first
        give the messages still queued up to `linger` seconds to reach it (the sdk drops them on
        stop): the wait ends early when every client has disconnected."""
        server, self.server = getattr(self, "server", None), None
        self._closing.set()
        self._relatch_wake.set()
        if server is not None:
            if self._subscribed.is_set() and linger > 0:
                import time

                end = time.monotonic() + linger
                while self.clients_subscribed and time.monotonic() < end:
                    threading.Event().wait(0.05)
            server.stop()
            self.guard.close()
