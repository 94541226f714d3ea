"""Honest time in a recording: the device clock is anchored on the least-delayed telegram, so a
first telegram that arrived backlogged stamps nothing in the future. Every LaserScan header stamp
is at or before its receive time (the MCAP log time), the stamps never go back, and a replay
from the LaserScans alone (telegrams that do not decode) gives back the device times."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from drivers.recording import Recorder, RosEncoder, read_recording
from tests.conftest import make_block
from workbench.scan import ScanBlock

T0 = 1_700_000_000.0
N_SCANS = 80


def _scans() -> list[tuple[ScanBlock, float]]:
    """One-scan blocks and their receive times: the first telegram 0.6 s late, the backlog
    draining at 5 ms a telegram (the link's rate), then 2-5 ms of jitter."""
    block = make_block(N_SCANS, 61, seed=2)
    jitter = 0.002 + 0.003 * np.abs(np.sin(np.arange(N_SCANS)))
    host = [T0 + block.t[0] + 0.6]
    for k in range(1, N_SCANS):
        host.append(max(T0 + block.t[k] + jitter[k], host[-1] + 0.005))
    return [(block.scans(slice(k, k + 1)), host[k]) for k in range(N_SCANS)]


def test_stamps_are_never_after_the_receive_time() -> None:
    enc = RosEncoder(joint_states=False)
    stamps, received = [], []
    for scan, host in _scans():
        for m in enc.scans(scan, telegram=(b"\x02", host)):
            if m.topic == "/lms/scan":
                msg = DecoderFactory().decoder_for("cdr", _schema(m))(m.data)
                stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
                received.append(m.log_ns)
    stamps, received = np.array(stamps), np.array(received)
    assert (stamps <= received).all(), (received - stamps).min() * 1e-9
    assert (np.diff(stamps) >= 0).all()
    # once the backlog is gone the stamps sit within the least delay of the receive times
    late = (received - stamps) * 1e-9
    assert late[0] == 0.0 and (late[-20:] <= 0.006).all()


def _schema(m: object) -> object:
    from mcap.records import Schema

    return Schema(id=1, name=m.schema_name, encoding=m.schema_encoding, data=m.schema)


def test_recording_log_times_and_replay_follow_the_moving_anchor(tmp_path: Path) -> None:
    path = tmp_path / "late.mcap"
    scans = _scans()
    with Recorder(path, joint_states=False) as rec:
        for scan, host in scans:
            rec.write(scan, telegram=(b"\x02not a telegram\x03", host))
    with open(path, "rb") as fh:
        for _, channel, message, decoded in make_reader(
            fh, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages(topics=["/lms/scan"]):
            stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
            assert stamp <= message.log_time, channel.topic
    back = ScanBlock.concat(list(read_recording(path)))
    want = np.concatenate([s.t for s, _ in scans])
    np.testing.assert_allclose(back.t, want, atol=1e-9)


def test_a_recording_through_the_pty_is_never_stamped_in_the_future(tmp_path: Path) -> None:
    from tests.drivers.recording.test_recording import record_from_device

    path = tmp_path / "pty.mcap"
    record_from_device(path, 60)
    late = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, _, message, decoded in reader.iter_decoded_messages(topics=["/lms/scan"]):
            stamp = decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
            late.append(stamp - message.log_time)
    assert len(late) == 60 and max(late) <= 0
