"""The live view: a Foxglove WebSocket client (the `websockets` package) connects to
`workbench map --live` and `workbench virtual-lms --live`, subscribes and decodes what comes."""

from __future__ import annotations

import asyncio
import json
import os
import struct
import subprocess
import sys
import threading
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import websockets as websockets

from tests.conftest import REPO
from workbench.app.live import LiveServerError, parse_live


def _decoder(channel: dict[str, Any]) -> Any:
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

    # every channel is ROS 2 (CDR, ros2msg schemas), what a ROS 2 profile viewer expects
    assert (channel["encoding"], channel["schemaEncoding"]) == ("cdr", "ros2msg"), channel
    data = channel["schema"].encode()
    schema = Schema(id=1, name=channel["schemaName"], encoding=channel["schemaEncoding"], data=data)
    return Ros2Decoders().decoder_for(channel["encoding"], schema)


async def _collect(url: str, until: Any, *, seconds: float = 120.0) -> dict[str, list[Any]]:
    """Subscribe to every advertised channel; take messages until `until(got)` or the server
    closes; {topic: [decoded]}. Messages are decoded after the connection ends (unless `until`
    needs them), so a slow test machine reads as fast as a viewer would and the server's
    per-client backlog does not overflow."""
    raw_got: list[tuple[int, bytes]] = []
    got: dict[str, list[Any]] = defaultdict(list)
    channels: dict[int, dict[str, Any]] = {}
    subscriptions: dict[int, int] = {}
    decode_now = until is not None

    def decode(sub: int, data: bytes) -> None:
        ch = channels[subscriptions[sub]]
        got[ch["topic"]].append(ch["decode"](data))

    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        try:
            async with asyncio.timeout(seconds):
                async for raw in ws:
                    if isinstance(raw, str):
                        msg = json.loads(raw)
                        if msg["op"] == "advertise":
                            subs = []
                            for ch in msg["channels"]:
                                sub = len(subscriptions) + 1
                                subscriptions[sub] = ch["id"]
                                channels[ch["id"]] = {**ch, "decode": _decoder(ch)}
                                subs.append({"id": sub, "channelId": ch["id"]})
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        continue
                    opcode, sub = struct.unpack_from("<BI", raw)
                    if opcode != 1:  # message data
                        continue
                    if not decode_now:
                        raw_got.append((sub, raw[13:]))
                        continue
                    decode(sub, raw[13:])
                    if until(got):
                        break
        except websockets.ConnectionClosed:
            pass
    for sub, data in raw_got:
        decode(sub, data)
    return dict(got)


def _start(args: list[str]) -> tuple[subprocess.Popen[str], str]:
    """Run a workbench command; return it and the live view's URL from its stderr."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.app.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=REPO,
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        if line.startswith("live view: ws://"):
            url = line.split()[2]
            break
    else:
        proc.wait()
        pytest.fail(f"no live view URL; exit {proc.returncode}")
    threading.Thread(target=proc.stderr.read, daemon=True).start()  # keep the pipe drained
    return proc, url


def test_parse_live() -> None:
    assert parse_live("8765") == ("127.0.0.1", 8765)
    assert parse_live("0.0.0.0:0") == ("0.0.0.0", 0)
    with pytest.raises(LiveServerError, match=r"--live 'x:y': expected \[HOST:\]PORT"):
        parse_live("x:y")
    with pytest.raises(LiveServerError, match=r"--live '70000'"):
        parse_live("70000")


@pytest.mark.parametrize(
    "command",
    [
        ["map", "--input", "sim://configs/scenes/yard.toml?seconds=3&seed=2"],
        ["drive", "--seconds", "2", "--via", "inprocess", "--seed", "2"],
    ],
    ids=["map", "drive"],
)
def test_live_view_sends_scans_and_map_updates(tmp_path: Path, command: list[str]) -> None:
    out = tmp_path / "run"
    proc, url = _start([*command, "--out", str(out), "--live", "127.0.0.1:0", "--live-wait"])
    try:
        got = asyncio.run(_collect(url, None))
    finally:
        stdout, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, stdout
    scans = got["/lms/scan"]
    assert len(scans) >= 50  # 2-3 s at 37.5 Hz, as they were mapped
    assert len(scans[0].ranges) == 361
    assert scans[0].time_increment == pytest.approx(1 / 54000, rel=1e-6)
    assert {len(m.transforms) for m in got["/tf"]} == {3}
    assert "turret_tilt_joint" in got["/robot_description"][0].data
    joints = got["/turret/joint_states"]
    assert joints[0].position[1] == pytest.approx(np.deg2rad(45))  # REP 103: looks down
    heights = got["/map/height"]
    assert len(heights) >= 2  # while mapping, and the final map
    final = heights[-1]
    from workbench.io.mapfile import load_map

    layers = load_map(out / "map.npz")
    from tests.workbench.io.test_foxglove_mcap import height_grid

    want = layers.layers["height"].astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(height_grid(final, layers), want)
    assert got["/map/obstacles"] and got["/map/cloud"]


def test_virtual_lms_live_view_shows_what_the_device_sends() -> None:
    from drivers.lms2xx.client import LMS2xx

    proc, url = _start(["virtual-lms", "--tcp", "0", "--live", "127.0.0.1:0", "--unpaced"])
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().strip()
        assert port.startswith("socket://")
        received: dict[str, list[Any]] = {}
        sent = []

        def client() -> None:
            received.update(asyncio.run(_collect(url, lambda got: len(got["/lms/scan"]) >= 5)))

        listener = threading.Thread(target=client)
        listener.start()
        with LMS2xx(port, baud=500000) as lms:
            while listener.is_alive():
                sent.extend(lms.stream(5))
        listener.join()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    scans = received["/lms/scan"]
    assert len(scans) >= 5
    ranges = np.array(scans[-1].ranges, np.float64)
    # the virtual device sends cm: the live view shows the source's ranges before rounding
    finite = np.isfinite(ranges)
    assert finite.mean() > 0.5
    nearest = min(sent, key=lambda b: np.nanmean(np.abs(b.ranges[0][finite] - ranges[finite])))
    np.testing.assert_allclose(nearest.ranges[0][finite], ranges[finite], atol=0.011)


def test_close_waits_for_a_subscribed_client_and_ends_when_it_leaves() -> None:
    """The last messages get time to reach a subscribed viewer; a viewer that leaves ends the
    wait (60 s of linger, the client leaves after 0.3 s)."""
    import time

    from drivers.recording import Encoded
    from workbench.app.live import LiveServer

    server = LiveServer(port=0)
    server.advertise([Encoded("/a", "std_msgs/String", "ros2msg", b"string data", "cdr", b"", 0)])
    left = threading.Event()

    async def viewer() -> None:
        async with websockets.connect(server.url, subprotocols=["foxglove.sdk.v1"]) as ws:
            async for raw in ws:
                msg = json.loads(raw)
                if msg["op"] == "advertise":
                    sub = {"id": 1, "channelId": msg["channels"][0]["id"]}
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                    break
            assert server.wait_for_client(30)
            assert server.clients_subscribed == 1
            await asyncio.sleep(0.3)
        left.set()

    thread = threading.Thread(target=asyncio.run, args=(viewer(),))
    thread.start()
    assert server._subscribed.wait(30)
    started = time.monotonic()
    server.close(linger=60.0)
    waited = time.monotonic() - started
    thread.join()
    assert left.is_set() and server.clients_subscribed == 0
    assert waited < 30.0  # ended by the client leaving, not by the 60 s linger


def test_a_burst_of_subscribers_gets_the_latched_map_with_one_resend() -> None:
    """Issue 26: every subscription resent the latched maps (~333 kB) to every client, on its own
    timer thread: 200 clients cost 5.8 GB. A burst of subscriptions now shares one resend, and
    every subscriber still gets the latched message."""
    from drivers.recording import Encoded
    from workbench.app.live import LiveServer

    server = LiveServer(port=0)
    server.publish(
        Encoded("/map/height", "std_msgs/String", "ros2msg", b"string data", "cdr", b"", 7)
    )
    n = 8
    got = [0] * n

    async def viewer(k: int) -> None:
        async with websockets.connect(server.url, subprotocols=["foxglove.sdk.v1"]) as ws:
            async for raw in ws:
                if isinstance(raw, str):
                    msg = json.loads(raw)
                    if msg["op"] == "advertise":
                        sub = {"id": 1, "channelId": msg["channels"][0]["id"]}
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
                    continue
                if raw[0] == 1:  # message data: the latched message reached this client
                    got[k] += 1
                    break

    async def viewers() -> None:
        await asyncio.wait_for(asyncio.gather(*(viewer(k) for k in range(n))), 60)

    try:
        asyncio.run(viewers())
        assert all(g == 1 for g in got), got
        before = server.relatched
        for _ in range(200):  # 200 subscriptions at once: one resend on the one relatch thread
            server._want_relatch("/map/height")
        deadline = threading.Event()
        while server._relatch_due and not deadline.wait(0.05):
            pass
        assert server.relatched == before + 1
    finally:
        server.close(linger=0)
