"""The live view cannot be turned against the run: Origin checked, a client limit, latched
messages resent once per burst of subscribes, a client that does not read dropped and counted
while publishing goes on. Real WebSocket clients (the `websockets` package) against a real
`LiveServer`."""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time

import pytest
import websockets

from drivers.recording import Encoded
from workbench.app.live import LiveServer

SUB = ["foxglove.sdk.v1"]


def _latched(data: bytes = b"x" * 64) -> Encoded:
    return Encoded("/map/height", "std_msgs/String", "ros2msg", b"string data", "cdr", data, 1)


async def _subscribe(ws) -> None:
    async for raw in ws:
        msg = json.loads(raw)
        if msg["op"] == "advertise":
            subs = [{"id": k + 1, "channelId": ch["id"]} for k, ch in enumerate(msg["channels"])]
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            return


async def _first_message(url: str, **kwargs) -> bytes:
    async with websockets.connect(url, subprotocols=SUB, max_size=None, **kwargs) as ws:
        await _subscribe(ws)
        async with asyncio.timeout(30):
            async for raw in ws:
                if isinstance(raw, bytes) and struct.unpack_from("<B", raw)[0] == 1:
                    return raw[13:]
    raise AssertionError("no message")


@pytest.fixture
def server():
    srv = LiveServer(port=0, max_clients=3)
    srv.advertise([_latched()])
    srv.publish(_latched())
    yield srv
    srv.close(linger=0)


def test_origin_native_and_foxglove_admitted_a_web_page_refused(server: LiveServer) -> None:
    assert asyncio.run(_first_message(server.url)) == b"x" * 64  # native: no Origin
    got = asyncio.run(_first_message(server.url, origin="https://app.foxglove.dev"))
    assert got == b"x" * 64
    with pytest.raises(websockets.InvalidStatus) as err:
        asyncio.run(_first_message(server.url, origin="https://evil.example"))
    assert err.value.response.status_code == 403
    assert server.guard.counters.refused_origin == 1
    assert server.guard.counters.origins_refused == ["https://evil.example"]


def test_one_client_over_the_limit_is_refused(server: LiveServer) -> None:
    async def main() -> int:
        opened = [await websockets.connect(server.url, subprotocols=SUB) for _ in range(3)]
        try:
            with pytest.raises(websockets.InvalidStatus) as err:
                await websockets.connect(server.url, subprotocols=SUB)
            return err.value.response.status_code
        finally:
            for ws in opened:
                await ws.close()

    assert asyncio.run(main()) == 503
    assert server.guard.counters.refused_full == 1 and server.guard.counters.admitted == 3


def test_a_burst_of_subscribes_resends_a_latched_message_once_not_once_each() -> None:
    srv = LiveServer(port=0, max_clients=40)
    try:
        srv.advertise([_latched()])
        srv.publish(_latched())

        async def main() -> list[bytes]:
            return await asyncio.gather(*(_first_message(srv.url) for _ in range(30)))

        got = asyncio.run(main())
        assert got == [b"x" * 64] * 30  # every subscriber has the latched message
        assert 1 <= srv.relatched < 30  # before: one resend to everyone per subscribe
    finally:
        srv.close(linger=0)


def test_a_client_that_does_not_read_is_dropped_and_publishing_goes_on(
    server: LiveServer,
) -> None:
    server.guard.max_pending = 1 << 20
    ready, done = threading.Event(), threading.Event()

    async def stalled() -> None:
        async with websockets.connect(server.url, subprotocols=SUB, max_size=None) as ws:
            await _subscribe(ws)
            ready.set()
            while not done.is_set():  # never reads again
                await asyncio.sleep(0.05)

    thread = threading.Thread(target=asyncio.run, args=(stalled(),), daemon=True)
    thread.start()
    assert ready.wait(30)
    assert server.wait_for_client(30)
    big = _latched(b"y" * 200_000)
    for _ in range(400):  # 80 MB to a client that takes none of it: never blocks
        server.publish(big)
        if server.guard.counters.dropped_slow:
            break
        time.sleep(0.005)
    deadline = time.monotonic() + 30
    while not server.guard.counters.dropped_slow and time.monotonic() < deadline:
        server.publish(big)
        time.sleep(0.05)
    done.set()
    assert server.guard.counters.dropped_slow == 1
    assert server.guard.clients == 0
