"""`workbench record` under a stall, through the real pty virtual LMS291 (paced, 500 kbaud): the
scans lost it prints are the scans the device sent that the recording lacks, counted by the
device's own index (each scan carries it in its ranges), and every recorded scan keeps its
device time (t = index · scan period) across a wrap of the 8-bit index."""

from __future__ import annotations

import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.lms2xx import assembler as assembler_mod
from drivers.lms2xx.timing import beam_layout
from drivers.lms2xx.virtual import VirtualLMS291
from drivers.rangesource import Measurement
from drivers.recording import read_recording
from drivers.recording import writer as writer_mod
from workbench.app.cli import main
from workbench.app.commands import record as record_cmd

LAYOUT = beam_layout(180, 0.5)
PERIOD = LAYOUT.scan_period  # 2 turns: 37.5 scans/s
BASE_M, STEP_M, SPAN = 2.0, 0.01, 6000  # scan i measures 2 m + (i mod 6000) cm on every beam


class IndexSource:
    """Every beam of device scan i measures BASE_M + (i mod SPAN) · STEP_M: the recording says
    which device scan each of its scans is."""

    many_turns = True

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        i = np.floor(times / PERIOD + 1e-9)
        ranges = BASE_M + (i % SPAN) * STEP_M
        return Measurement(ranges=ranges, codes=np.zeros(times.size, np.uint16))


def doctor(path: Path) -> int:
    """What `mcap doctor` checks of the times, with the `mcap` library: log times in order on
    every channel, and every header stamp (LaserScan, JointState, PoseStamped) at or before its
    message's log time (its receive time). Returns the scans checked."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    last: dict[str, int] = {}
    scans = 0
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
            topics=["/lms/scan"]
        ):
            stamp = decoded.header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec <= message.log_time, channel.topic
            scans += 1
        fh.seek(0)
        for _schema, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            assert message.log_time >= last.get(channel.topic, 0), channel.topic
            last[channel.topic] = message.log_time
    return scans


def device_indices(blocks: list) -> np.ndarray:
    ranges = np.concatenate([b.ranges for b in blocks])
    per_scan = np.nanmedian(ranges, axis=1)
    return np.rint((per_scan - BASE_M) / STEP_M).astype(int)


@pytest.fixture
def port() -> Iterator[str]:
    with VirtualLMS291(IndexSource(), paced=True) as dev:
        yield dev.serve_pty()


def _record(port: str, out: Path, count: int, capsys: pytest.CaptureFixture[str]) -> tuple:
    args = ["record", "--port", port, "--baud", "500000", "--out", str(out), "--count", str(count)]
    assert main(args) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    recorded, lost = re.search(r": (\d+) scans; (\d+) lost", line).groups()
    blocks = list(read_recording(out))
    return int(recorded), int(lost), blocks, line


def test_a_stalled_recorder_drops_behind_its_queue_and_says_how_many(
    port: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    monkeypatch.setattr(record_cmd, "WRITE_QUEUE", 8)
    real_write = writer_mod.Recorder.write
    calls = []

    def slow_write(self, block, **kwargs):  # the disk stalls for 1.5 s at the 10th scan
        calls.append(1)
        if len(calls) == 10:
            time.sleep(1.5)
        return real_write(self, block, **kwargs)

    monkeypatch.setattr(writer_mod.Recorder, "write", slow_write)
    recorded, lost, blocks, line = _record(port, tmp_path / "run.mcap", 150, capsys)
    idx = device_indices(blocks)
    assert recorded == len(blocks) == len(idx)
    truth = int(idx[-1] - idx[0] + 1 - len(idx))  # the device's scans the recording lacks
    assert truth > 0 and "dropped behind the recorder" in line
    assert lost == truth
    assert doctor(tmp_path / "run.mcap") == recorded
    t = np.concatenate([b.t for b in blocks])
    np.testing.assert_allclose(t - t[0], (idx - idx[0]) * PERIOD, atol=1e-6)


def test_a_stalled_reader_loses_more_than_a_turn_of_the_index_and_counts_it(
    port: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """The reader itself stalls 8 s (300 scans > 256) after its 20th scan: the pty keeps the
    first ~23 telegrams of the stall (a backlog, no wrap) and drops the rest (a wrap)."""
    real_push = assembler_mod.ScanAssembler.push
    seen = []

    def stalled_push(self, tel, host_time, **kwargs):
        out = real_push(self, tel, host_time, **kwargs)
        if out is not None and threading.current_thread() is threading.main_thread():
            seen.append(1)
            if len(seen) == 20:
                time.sleep(8.0)
        return out

    monkeypatch.setattr(assembler_mod.ScanAssembler, "push", stalled_push)
    recorded, lost, blocks, _ = _record(port, tmp_path / "run.mcap", 80, capsys)
    idx = device_indices(blocks)
    assert recorded == len(idx) == 80
    gaps = np.diff(idx)
    assert gaps.max() > 256  # the stall hid a whole turn of the 8-bit index
    assert lost == int(idx[-1] - idx[0] + 1 - len(idx))
    assert doctor(tmp_path / "run.mcap") == recorded
    t = np.concatenate([b.t for b in blocks])
    np.testing.assert_allclose(t - t[0], (idx - idx[0]) * PERIOD, atol=1e-6)


def test_record_map_with_a_slow_map_loses_no_telegram(
    port: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """A mapping step that takes 0.2 s per scan (10× the LMS's period, a cold cache or a loaded
    machine) starves neither the reader nor the recorder: the recording has every scan the
    device sent from its first to its last (counted by the device's own index), the map what
    its queue held, its drops printed."""
    from workbench.app.commands import _acquisition

    monkeypatch.setattr(record_cmd, "MAP_QUEUE", 4)
    real_push = _acquisition.LiveMap.push

    def slow_push(self, block):
        time.sleep(0.2)
        return real_push(self, block)

    monkeypatch.setattr(_acquisition.LiveMap, "push", slow_push)
    out = tmp_path / "run.mcap"
    args = ["record", "--port", port, "--baud", "500000", "--out", str(out), "--count", "60"]
    assert main([*args, "--map", "--filter", "none"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    recorded, lost = (int(v) for v in re.search(r": (\d+) scans; (\d+) lost", line).groups())
    mapped, dropped = (
        int(v) for v in re.search(r"map: (\d+) scans mapped, (\d+) dropped", line).groups()
    )
    idx = device_indices(list(read_recording(out)))
    assert recorded == len(idx) == 60
    assert lost == int(idx[-1] - idx[0] + 1 - len(idx))
    assert mapped + dropped == 60 and dropped > 0
    assert doctor(out) == 60


def test_a_late_first_telegram_does_not_stamp_the_recording_in_the_future(
    port: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """The reader stalls 0.6 s before its first scan (what a compile on the first telegram did):
    the first scans arrive as a backlog, the rest on time. The clock is anchored on the
    least-delayed telegram, so no LaserScan is stamped after its receipt, and the stamps keep
    the device's spacing (t = index · period)."""
    real_push = assembler_mod.ScanAssembler.push
    seen = []

    def late_first(self, tel, host_time, **kwargs):
        if not seen and threading.current_thread() is threading.main_thread():
            seen.append(1)
            time.sleep(0.6)
            host_time = time.time()  # read after the stall
        return real_push(self, tel, host_time, **kwargs)

    monkeypatch.setattr(assembler_mod.ScanAssembler, "push", late_first)
    recorded, lost, blocks, _ = _record(port, tmp_path / "run.mcap", 60, capsys)
    assert recorded == 60 == doctor(tmp_path / "run.mcap")
    idx = device_indices(blocks)
    assert lost == int(idx[-1] - idx[0] + 1 - len(idx))
    t = np.concatenate([b.t for b in blocks])
    np.testing.assert_allclose(t - t[0], (idx - idx[0]) * PERIOD, atol=1e-3)
