"""The door of the live view: a TCP front on the public port that admits a WebSocket client to
the Foxglove SDK's server (bound to a private loopback port) only when it may come in, and
drops a client that cannot keep up.

The foxglove-sdk (0.30) lets a program bound each client's queue (``message_backlog_size``:
the oldest data message is dropped when it fills, a client whose control queue fills is
disconnected), but not check the ``Origin`` of a connection, limit the clients, or disconnect
one. `Guard` does those, one thread, no WebSocket parsing beyond the opening HTTP request:

- ``Origin``: a browser sends the page's origin; a web page the user happens to open must not
  connect to a server on 127.0.0.1 (cross-site WebSocket hijacking). Admitted: no ``Origin``
  (native clients: the Foxglove desktop app, ros tools, scripts) and `FOXGLOVE_ORIGINS` unless
  told otherwise; anything else gets ``403`` and is counted.
- at most `max_clients` at once; one more gets ``503`` and is counted.
- each client's bytes not yet taken by its socket are bounded (`max_pending` bytes): a client
  over it is disconnected and counted, so a slow or hostile viewer costs bounded memory and
  never holds up the server, let alone the recording.
"""

from __future__ import annotations

import contextlib
import selectors
import socket
import threading
from dataclasses import dataclass, field

__all__ = ["FOXGLOVE_ORIGINS", "Guard", "GuardCounters"]

#: the origins of the Foxglove web app (the desktop app sends none, or file://)
FOXGLOVE_ORIGINS = frozenset(
    (
        "https://app.foxglove.dev",
        "https://studio.foxglove.dev",
        "https://embed.foxglove.dev",
        "file://",
    )
)
#: the most bytes of an opening request (a WebSocket upgrade is a few hundred)
_MAX_REQUEST = 16384
_CHUNK = 65536


@dataclass
class GuardCounters:
    """What the door did since the server started."""

    admitted: int = 0
    refused_origin: int = 0
    refused_full: int = 0
    refused_bad_request: int = 0
    dropped_slow: int = 0  # admitted clients disconnected for not taking their bytes
    origins_refused: list[str] = field(default_factory=list)  # the first few, for the message

    def as_dict(self) -> dict[str, int]:
        return {k: v for k, v in self.__dict__.items() if isinstance(v, int)}


class _Conn:
    """One admitted client and its connection to the server."""

    def __init__(self, client: socket.socket) -> None:
        self.client = client
        self.upstream: socket.socket | None = None
        self.request = b""
        self.to_client = bytearray()
        self.to_upstream = bytearray()
        self.admitted = False


def _header(request: bytes, name: bytes) -> str | None:
    for line in request.split(b"\r\n")[1:]:
        key, sep, value = line.partition(b":")
        if sep and key.strip().lower() == name:
            return value.strip().decode("latin-1")
    return None


def _reply(status: str) -> bytes:
    return f"HTTP/1.1 {status}\r\nContent-Length: 0\r\nConnection: close\r\n\r\n".encode()


class Guard:
    """Listen on (host, port), admit clients to the server at `upstream` (host, port).

    Parameters
    ----------
    allowed_origins : the ``Origin`` values admitted besides none (default `FOXGLOVE_ORIGINS`);
        ``"*"`` in it admits every origin.
    max_clients : clients connected at once.
    max_pending : bytes waiting for one client before it is dropped.
    """

    def __init__(
        self,
        host: str,
        port: int,
        upstream: tuple[str, int],
        *,
        allowed_origins: frozenset[str] | set[str] = FOXGLOVE_ORIGINS,
        max_clients: int = 8,
        max_pending: int = 16 << 20,
    ) -> None:
        self.upstream = upstream
        self.allowed_origins = frozenset(allowed_origins)
        self.max_clients = max_clients
        self.max_pending = max_pending
        self.counters = GuardCounters()
        self._listener = socket.create_server((host, port), reuse_port=False)
        self._listener.setblocking(False)
        self._sel = selectors.DefaultSelector()
        self._sel.register(self._listener, selectors.EVENT_READ, None)
        self._conns: set[_Conn] = set()
        self._stop = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        self._thread = threading.Thread(target=self._run, name="live-guard", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self._listener.getsockname()[1])

    @property
    def clients(self) -> int:
        """Clients admitted and connected now."""
        return sum(1 for c in list(self._conns) if c.admitted)

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")
        self._thread.join(timeout=5.0)
        for conn in list(self._conns):
            self._drop(conn)
        for sock in (self._listener, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                sock.close()
        self._sel.close()

    # -- the loop --------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            for key, events in self._sel.select(timeout=0.5):
                if key.data is None:
                    self._accept()
                elif key.data == "wake":
                    with contextlib.suppress(OSError):
                        self._wake_r.recv(64)
                else:
                    conn, side = key.data
                    if conn in self._conns:
                        self._service(conn, side, events)

    def _accept(self) -> None:
        try:
            client, _ = self._listener.accept()
        except OSError:
            return
        client.setblocking(False)
        conn = _Conn(client)
        self._conns.add(conn)
        self._sel.register(client, selectors.EVENT_READ, (conn, "client"))

    def _service(self, conn: _Conn, side: str, events: int) -> None:
        try:
            if events & selectors.EVENT_READ:
                if side == "client":
                    self._from_client(conn)
                else:
                    self._from_upstream(conn)
            if conn in self._conns and events & selectors.EVENT_WRITE:
                self._flush(conn, side)
        except OSError:
            self._drop(conn)

    def _from_client(self, conn: _Conn) -> None:
        data = conn.client.recv(_CHUNK)
        if not data:
            self._drop(conn)
            return
        if conn.admitted:
            conn.to_upstream += data
            self._flush(conn, "upstream")
            return
        conn.request += data
        if b"\r\n\r\n" not in conn.request:
            if len(conn.request) > _MAX_REQUEST:
                self.counters.refused_bad_request += 1
                self._refuse(conn, "400 Bad Request")
            return
        self._admit(conn)

    def _admit(self, conn: _Conn) -> None:
        origin = _header(conn.request, b"origin")
        c = self.counters
        if (
            origin is not None
            and origin not in self.allowed_origins
            and "*" not in self.allowed_origins
        ):
            c.refused_origin += 1
            if len(c.origins_refused) < 8:
                c.origins_refused.append(origin)
            self._refuse(conn, "403 Forbidden")
            return
        if self.clients >= self.max_clients:
            c.refused_full += 1
            self._refuse(conn, "503 Service Unavailable")
            return
        upstream = socket.create_connection(self.upstream, timeout=5.0)
        upstream.setblocking(False)
        conn.upstream = upstream
        conn.admitted = True
        c.admitted += 1
        self._sel.register(upstream, selectors.EVENT_READ, (conn, "upstream"))
        conn.to_upstream += conn.request
        conn.request = b""
        self._flush(conn, "upstream")

    def _from_upstream(self, conn: _Conn) -> None:
        assert conn.upstream is not None
        data = conn.upstream.recv(_CHUNK)
        if not data:
            self._drop(conn)
            return
        conn.to_client += data
        if len(conn.to_client) > self.max_pending:
            self.counters.dropped_slow += 1
            self._drop(conn)
            return
        self._flush(conn, "client")

    def _flush(self, conn: _Conn, side: str) -> None:
        sock = conn.client if side == "client" else conn.upstream
        buf = conn.to_client if side == "client" else conn.to_upstream
        if sock is None:
            return
        while buf:
            try:
                n = sock.send(buf)
            except BlockingIOError:
                break
            del buf[:n]
        mask = selectors.EVENT_READ | (selectors.EVENT_WRITE if buf else 0)
        self._sel.modify(sock, mask, (conn, side))

    def _refuse(self, conn: _Conn, status: str) -> None:
        with contextlib.suppress(OSError):
            conn.client.send(_reply(status))
        self._drop(conn)

    def _drop(self, conn: _Conn) -> None:
        self._conns.discard(conn)
        for sock in (conn.client, conn.upstream):
            if sock is None:
                continue
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._sel.unregister(sock)
            with contextlib.suppress(OSError):
                sock.close()
