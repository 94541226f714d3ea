"""The LMS2xx client against the virtual LMS291 on a real pseudo-terminal (and TCP): connect at
9600, switch to 500 k, stream, stop; garbling; disconnect and reconnect; errors."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.lms2xx import protocol as P
from drivers.lms2xx.client import ClientCounters, LMS2xx, ScanAssembler
from drivers.lms2xx.errors import DriverError, DriverTimeout, RefusedError, SettingError
from drivers.lms2xx.timing import beam_layout
from drivers.lms2xx.virtual import LogRangeSource, RoomSource, VirtualLMS291
from drivers.url import open_source
from tests.conftest import make_block
from workbench.errors import WorkbenchError
from workbench.scan import ScanBlock

LAYOUT = beam_layout(180, 0.5)


@pytest.fixture
def device() -> Iterator[VirtualLMS291]:
    dev = VirtualLMS291(paced=False, seed=1)
    yield dev
    dev.close()


def truth(i: int, lay=LAYOUT, source=None, scale: float = 100.0) -> np.ndarray:
    """What scan i of the room must read after the cm quantisation."""
    source = source or RoomSource()
    out = np.empty(lay.n_beams)
    for turn in range(lay.n_turns):
        sel = lay.turn == turn
        out[sel] = source.measure(i * lay.scan_period + lay.beam_time[sel], lay.angles[sel]).ranges
    return np.rint(out * scale) / scale


def test_connect_at_9600_switch_to_500k_stream_and_stop(device: VirtualLMS291) -> None:
    path = device.serve_pty()
    with LMS2xx(path, baud=500000) as lms:
        info = lms.info()
        assert (info.baud, info.fov_deg, info.resolution_deg, info.units) == (
            500000,
            180,
            0.5,
            "cm",
        )
        assert (
            info.realtime_indices and device.config.realtime_indices
        )  # written once by the client
        assert device.baud == 500000
        blocks = list(lms.stream(40))
        assert device.mode == P.Mode.REQUEST  # stream() stopped what it started
        c = lms.counters
    assert device.counters.rx_mismatched > 0  # the 500 k probe really went out at the wrong speed
    assert c.scans == 40 and c.lost == 0 and c.crc_failures == 0
    block = ScanBlock.concat(blocks)
    np.testing.assert_array_equal(block.t, np.arange(40) * LAYOUT.scan_period)
    np.testing.assert_array_equal(block.angles, LAYOUT.angles)
    np.testing.assert_array_equal(block.beam_time, LAYOUT.beam_time)
    for i in range(40):
        np.testing.assert_array_equal(block.ranges[i], truth(i))
    nan = np.isnan(block.ranges)
    assert nan.any() and (block.codes[nan] == 8191).all()  # the doorway: no echo, code kept


def test_paced_device_and_second_session_continue_the_clock() -> None:
    with VirtualLMS291(paced=True) as dev:
        path = dev.serve_pty()
        with LMS2xx(path, baud=500000) as lms:
            first = ScanBlock.concat(list(lms.stream(6)))
            second = ScanBlock.concat(list(lms.stream(4)))
        assert dev.counters.scans_skipped == 0
    np.testing.assert_array_equal(first.t, np.arange(6) * LAYOUT.scan_period)
    # the mirror kept turning between the two streams: later scans, later times, right content
    assert second.t[0] > first.t[-1]
    for blk in (first, second):
        for t, ranges in zip(blk.t, blk.ranges, strict=True):
            np.testing.assert_array_equal(ranges, truth(round(t / LAYOUT.scan_period)))


def test_garbled_telegrams_are_counted_and_never_delivered() -> None:
    dev = VirtualLMS291(
        paced=False,
        seed=7,
        garble_rate=0.08,
        truncate_rate=0.03,
        noise_rate=0.05,
        split_writes=True,
    )
    with dev:
        path = dev.serve_pty()
        with LMS2xx(path, baud=500000, scan_index_origin=0) as lms:
            blocks = list(lms.stream(250))
            c = lms.counters
    idx = [b.meta["scan_index"] for b in blocks]
    last = idx[-1]
    bad = {i for i in dev.garbled_scans if i <= last}
    assert len(bad) >= 10
    assert not bad & set(idx)  # none reached the output
    assert sorted(bad | set(idx)) == list(range(last + 1))  # and nothing else went missing
    assert c.lost == len(bad) and c.crc_failures + c.bad_headers + c.incomplete > 0
    for b in blocks:
        np.testing.assert_array_equal(b.codes[0], dev.sent_words(b.meta["scan_index"]))
        assert b.t[0] == b.meta["scan_index"] * LAYOUT.scan_period


def test_disconnect_mid_stream_and_reconnect(tmp_path: Path) -> None:
    link = tmp_path / "ttyLMS"
    with VirtualLMS291(paced=True) as dev:
        path = dev.serve_pty(link=link)
        with LMS2xx(path, baud=500000) as lms:
            blocks = []
            for block in lms.stream(30):
                blocks.append(block)
                if len(blocks) == 12:
                    dev.disconnect(0.4)
            c = lms.counters
    assert c.reconnects == 1 and dev.counters.disconnects == 1
    idx = np.array([b.meta["scan_index"] for b in blocks])
    assert (np.diff(idx) > 0).all()  # no duplicate, no reordering
    assert idx[12] - idx[11] > 5  # the gap of the pulled cable
    t = np.array([b.t[0] for b in blocks])
    np.testing.assert_array_equal(t, idx * LAYOUT.scan_period)
    for b in blocks:  # every time stamp belongs to its content
        np.testing.assert_array_equal(b.codes[0], dev.sent_words(b.meta["scan_index"]))


def test_probe_finds_a_device_left_streaming_at_500k(device: VirtualLMS291) -> None:
    path = device.serve_pty()
    crashed = LMS2xx(path, baud=500000)
    crashed.connect()
    crashed.start_continuous()
    # the device starts its stream right after the A0 it sent; under load its thread may not
    # have got there yet when the client has read the A0
    deadline = time.monotonic() + 5.0
    while not device.streaming and time.monotonic() < deadline:
        time.sleep(0.005)
    crashed._close_port()  # the program died without stopping the stream
    assert device.streaming and device.baud == 500000
    with LMS2xx(path, probe=(9600, 38400, 500000)) as lms:  # no baud given: probe
        assert lms.baud == 500000 and not lms.streaming and not device.streaming
        assert lms.info().baud == 500000


def test_variant_units_and_the_refusal(device: VirtualLMS291) -> None:
    path = device.serve_pty()
    with LMS2xx(path, baud=500000, fov_deg=180, res_deg=1.0) as lms:
        block = ScanBlock.concat(list(lms.stream(5)))
        lay = beam_layout(180, 1.0)
        assert block.n_beams == 181
        np.testing.assert_array_equal(block.t, np.arange(5) / 75.0)
        for i in range(5):
            np.testing.assert_array_equal(block.ranges[i], truth(i, lay))
        with pytest.raises(
            RefusedError,
            match=r"refused the variant 180 deg / 0.25 deg \(BB 00; it keeps 180 deg / 1 deg\)",
        ):
            lms.set_variant(180, 0.25)
        writes = device.counters.config_writes
        lms.set_units("mm")
        lms.set_units("mm")  # compared first: no second EEPROM write
        assert device.counters.config_writes == writes + 1 and lms.info().units == "mm"
        mm = ScanBlock.concat(list(lms.stream(3)))
    # the room is larger than 8.18 m only through the doorway; mm readings are 1 mm steps
    near = mm.ranges[0] < 8.0
    np.testing.assert_array_equal(mm.ranges[0][near], np.rint(mm.ranges[0][near] * 1000) / 1000)
    assert mm.meta["units"] == "mm"


def test_nak_on_requests_is_retried(device: VirtualLMS291) -> None:
    device.nak_rate = 0.4
    path = device.serve_pty()
    with LMS2xx(path, baud=500000) as lms:
        assert lms.info().baud == 500000
        assert len(list(lms.stream(5))) == 5
        assert lms.counters.naks == device.counters.injected_naks > 0


def test_a_device_that_naks_everything_is_reported() -> None:
    with VirtualLMS291(paced=False, nak_rate=1.0) as dev:
        path = dev.serve_pty()
        with pytest.raises(
            RefusedError, match=r"answered NAK \(0x15\) 3 times to the status request at 9600 baud"
        ):
            LMS2xx(path, probe=(9600,)).connect()


def test_silent_line_timeout_says_what_was_sent_and_what_to_check() -> None:
    # loop:// echoes our own request: bytes arrive, but no reply from an LMS
    lms = LMS2xx("loop://", probe=(9600, 500000))
    with pytest.raises(
        DriverTimeout,
        match=r"no LMS answered on loop:// at 9600, 500000 baud to the status request 02 00 01 00 31 15 12 \(9600: 7 bytes, no valid reply; 500000: 7 bytes, no valid reply\); check .* RS-422 adapter",
    ):
        lms.connect()


def test_open_errors_name_the_port(tmp_path: Path) -> None:
    with pytest.raises(DriverError, match=r"cannot open .*ttyNONE.*check the port name"):
        LMS2xx(str(tmp_path / "ttyNONE")).connect()
    with pytest.raises(
        ValueError, match=r"baud must be one of 9600, 19200, 38400, 500000, got 115200"
    ):
        LMS2xx("loop://", baud=115200)
    with pytest.raises(DriverError, match=r"not connected"):
        next(LMS2xx("loop://").stream(1))


@pytest.mark.parametrize("retries", [0, -2, 1.5, True])
def test_retries_below_one_are_refused_not_clamped(retries: object) -> None:
    """A query is tried at least once: 0 tries is a mistake to report, not to correct."""
    with pytest.raises(
        SettingError,
        match=rf"retries must be an integer >= 1 \(the tries of a query\), got {retries!r}",
    ) as err:
        LMS2xx("loop://", retries=retries)
    assert isinstance(err.value, WorkbenchError) and not isinstance(err.value, DriverError)
    assert LMS2xx("loop://", retries=1).retries == 1


def test_reset_reboots_to_9600_and_the_client_follows(device: VirtualLMS291) -> None:
    path = device.serve_pty()
    with LMS2xx(path, baud=500000) as lms:
        lms.reset()
        assert device.baud == 500000 and lms.baud == 500000  # back at the wanted speed
        assert len(list(lms.stream(3))) == 3


def test_range_log_through_the_device_comes_back_exactly(device: VirtualLMS291) -> None:
    block = make_block(8, 361, seed=2)
    block = block.replace(
        ranges=np.rint(block.ranges * 100) / 100, t=np.arange(8) * LAYOUT.scan_period
    )
    device.source = LogRangeSource(block)
    path = device.serve_pty()
    with LMS2xx(path, baud=500000) as lms:
        got = ScanBlock.concat(list(lms.stream(8)))
    np.testing.assert_array_equal(got.ranges, block.ranges)
    np.testing.assert_array_equal(got.t, block.t)


def test_tcp_and_the_lms_socket_scheme(device: VirtualLMS291) -> None:
    host, port = device.serve_tcp()
    with LMS2xx(f"socket://{host}:{port}", baud=500000) as lms:
        blocks = list(lms.stream(5))
    for i, b in enumerate(blocks):
        np.testing.assert_array_equal(b.ranges[0], truth(i))
    with open_source(f"lms+socket://{host}:{port}?count=4&baud=500000") as scans:
        more = list(scans)
    assert len(more) == 4 and more[0].t[0] == 0.0


def test_lms_scheme_rejects_unknown_options() -> None:
    with (
        pytest.raises(ValueError, match=r"unknown option 'speed'"),
        open_source("lms:///dev/ttyS99?speed=1"),
    ):
        pass


# -- the assembler's clock -----------------------------------------------------------------


def b0(scan_index: int, telegram_index: int, n: int = 361) -> P.Telegram:
    words = np.full(n, 500, np.uint16)
    return P.parse_frame(
        P.encode_measurement(words, scan_index=scan_index, telegram_index=telegram_index)
    )


def test_assembler_unwraps_the_8_bit_scan_index_with_host_time() -> None:
    c = ClientCounters()
    asm = ScanAssembler(counters=c)
    period = LAYOUT.scan_period
    # 45 scans at the mirror's pace (a real LMS), starting at raw index 250
    got = [asm.push(b0((250 + i) % 256, i % 256), 1000.0 + i * period) for i in range(45)]
    assert [g.meta["scan_index"] for g in got] == list(range(45))
    # a pulled cable for 300 scans: the raw index moved 300 % 256 = 44; host time tells the rest
    late = asm.push(b0((250 + 344) % 256, 45), 1000.0 + 344 * period)
    assert late.meta["scan_index"] == 344 and late.t[0] == 344 * period
    assert asm.push(b0((250 + 344) % 256, 46), 1000.0 + 344.2 * period) is None  # a repeat
    assert c.duplicates == 1 and c.skipped_by_device == 299 and c.lost == 0


def test_assembler_does_not_trust_host_time_for_an_unpaced_device() -> None:
    """An unpaced virtual device only scans while read: a consumer's pause is no gap."""
    asm = ScanAssembler()
    for i in range(200):  # 200 scans in 0.2 s of host time: 27x faster than the mirror
        asm.push(b0(i % 256, i % 256), 50.0 + i * 0.001)
    later = asm.push(b0(200, 200), 60.0)  # the consumer was busy for 10 s
    assert later.meta["scan_index"] == 200


def test_assembler_counts_lost_telegrams_and_rejects_bad_ones() -> None:
    c = ClientCounters()
    asm = ScanAssembler(counters=c, scan_index_origin=0)
    assert asm.push(b0(0, 10), 0.0).t[0] == 0.0
    assert asm.push(b0(3, 13), 0.0).t[0] == 3 * LAYOUT.scan_period  # two lost on the link
    assert c.lost == 2 and c.skipped_by_device == 0
    assert asm.push(P.parse_frame(P.reply(0xB0, bytes.fromhex("05 00 64 00"))), 0.0) is None
    assert asm.push(b0(4, 14, n=100), 0.0) is None  # no complete-scan variant has 100 values
    assert c.rejected == 2
    asm.resume()  # a restarted stream: the scans discarded while stopping are no loss
    assert asm.push(b0(9, 20), 0.0).t[0] == 9 * LAYOUT.scan_period
    assert c.lost == 2 and c.skipped_by_device == 0
    host = ScanAssembler(clock="host")
    a, b = host.push(b0(0, 0), 100.0), host.push(b0(1, 1), 100.0)
    assert a.t[0] == 100.0 and b.t[0] > a.t[0]  # host clock, strictly increasing
    with pytest.raises(ValueError, match=r"clock must be 'device' or 'host', got 'wall'"):
        ScanAssembler(clock="wall")


def test_a_silent_device_is_queried_and_the_stream_goes_on() -> None:
    with VirtualLMS291(paced=True) as dev:  # paced: only one telegram is ever in flight
        path = dev.serve_pty()
        with LMS2xx(path, baud=500000) as lms:
            blocks = []
            for block in lms.stream(12):
                blocks.append(block)
                if len(blocks) == 4:
                    dev.silence(1.3)
            c = lms.counters
        assert c.silences == 1 and dev.counters.silenced > 0
        idx = [b.meta["scan_index"] for b in blocks]
        assert idx == sorted(set(idx)) and idx[4] - idx[3] > 30  # the silent second is a gap
        for b in blocks:
            np.testing.assert_array_equal(b.codes[0], dev.sent_words(b.meta["scan_index"]))


def test_one_scan_on_request_and_the_lms_scheme(device: VirtualLMS291) -> None:
    path = device.serve_pty()
    with LMS2xx(path, baud=500000) as lms:
        block = lms.scan()
        np.testing.assert_array_equal(block.ranges[0], truth(0))
        lms.start_continuous()
        with pytest.raises(DriverError, match=r"scan\(\): the LMS is streaming"):
            lms.scan()
    with open_source(f"lms://{path}?baud=500000&count=3") as scans:
        got = list(scans)
    assert [b.t[0] for b in got] == [0.0, LAYOUT.scan_period, 2 * LAYOUT.scan_period]
