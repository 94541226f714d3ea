"""The fast virtual device: unpaced, many scans per source call, the same bytes as one call per
mirror turn (batch sizes, the link-skip rule, partial mode, a variant change, the pty)."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.lms2xx import protocol as P
from drivers.lms2xx.client import LMS2xx
from drivers.lms2xx.device import DEFAULT_CONFIG, LMS291Device
from drivers.lms2xx.feeds import LogRangeSource, RoomSource
from drivers.lms2xx.virtual import VirtualLMS291
from drivers.rangesource import Measurement
from tests.conftest import make_block

INDICES = P.ConfigBlock(DEFAULT_CONFIG).with_(realtime_indices=True, units="mm").raw


class Counting:
    """Counts the calls and beams a source gets; `many_turns` as given (False: one call per
    turn, as the device asked before it batched)."""

    def __init__(self, source, *, many_turns: bool) -> None:
        self.source = source
        self.many_turns = many_turns
        self.calls = 0
        self.beams = 0

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        self.calls += 1
        self.beams += times.size
        return self.source.measure(times, angles)


def _device(source, batch: int, *, baud: int = 500000, **kwargs) -> LMS291Device:
    dev = LMS291Device(
        source, paced=False, batch_scans=batch, seed=7, config=INDICES, **kwargs
    )  # fmt: skip
    dev.handle(P.request_baud(baud))
    return dev


FAULTS = {"garble_rate": 0.05, "truncate_rate": 0.02, "noise_rate": 0.05}


@pytest.mark.parametrize("batch", [2, 7, 32])
def test_batches_send_the_bytes_of_one_call_per_turn(batch: int) -> None:
    """N scans of the room (σ noise, mixed pixels, impulses: every reading seeded per turn),
    with faults: byte for byte the telegrams of the per-turn device, in fewer source calls."""
    n = 70
    per_turn = Counting(RoomSource(seed=3), many_turns=False)
    batched = Counting(RoomSource(seed=3), many_turns=True)
    a, b = _device(per_turn, 1, **FAULTS), _device(batched, batch, **FAULTS)
    sent_a, sent_b = list(a.stream_bytes(n)), list(b.stream_bytes(n))
    assert sent_a == sent_b
    assert a.counters == b.counters and a.garbled_scans == b.garbled_scans != []
    for i in (0, n // 2, n - 1):
        np.testing.assert_array_equal(a.sent_words(i), b.sent_words(i))
        np.testing.assert_array_equal(a.labels(i), b.labels(i))
    assert per_turn.calls == 2 * n  # two interlaced turns per 0.5° scan
    assert batched.calls == -(-n // batch)
    assert batched.beams == batched.calls * batch * 361  # whole batches, nothing measured twice


def test_batch_size_one_is_one_call_per_turn() -> None:
    src = Counting(RoomSource(), many_turns=True)
    list(_device(src, 1).stream_bytes(5))
    assert src.calls == 10


def test_a_slow_link_skips_the_same_scans_and_measures_only_those_sent() -> None:
    """At 38400 baud a 734-byte telegram outlasts 7 scan periods: every 8th scan is sent; the
    batch asks for exactly those scans."""
    per_turn = Counting(RoomSource(seed=1), many_turns=False)
    batched = Counting(RoomSource(seed=1), many_turns=True)
    a, b = _device(per_turn, 1, baud=38400), _device(batched, 16, baud=38400)
    assert list(a.stream_bytes(20)) == list(b.stream_bytes(20))
    assert a.counters == b.counters and b.counters.scans_skipped == 19 * 7
    tels = P.TelegramParser().feed(b"".join(b.stream_bytes(4)))
    assert [P.decode_measurement(t).scan_index for t in tels] == [160, 168, 176, 184]
    assert batched.calls == 2 and batched.beams == 32 * 361


def test_partial_mode_and_a_variant_change_keep_the_bytes() -> None:
    """Partial scans (every turn its own telegram), then a variant change midstream (the
    device stops; scans measured ahead for the old variant are dropped), then 1° scans."""

    def session(dev: LMS291Device) -> list[bytes]:
        dev.handle(P.request_mode(P.Mode.PARTIAL))
        out = list(dev.stream_bytes(5))
        dev.handle(P.request_variant(180, 1.0))  # the stream stops
        assert not dev.streaming
        out += list(dev.stream_bytes(6))  # continuous again, 181 values per scan
        return out

    per_turn = Counting(RoomSource(seed=2), many_turns=False)
    batched = Counting(RoomSource(seed=2), many_turns=True)
    a, b = session(_device(per_turn, 1)), session(_device(batched, 8))
    assert a == b
    ms = [P.decode_measurement(t) for t in P.TelegramParser().feed(b"".join(b))]
    assert [m.n_values for m in ms[:4]] == [181, 180, 181, 180] and ms[-1].n_values == 181
    assert batched.calls == 2 and per_turn.calls == 2 * 5 + 6


def test_a_range_log_batches_too() -> None:
    block = make_block(9, 361, seed=5)
    block = block.replace(ranges=np.rint(block.ranges * 1000) / 1000)
    a = _device(LogRangeSource(block), 1)
    b = _device(LogRangeSource(block), 5)
    assert b.source.many_turns
    assert list(a.stream_bytes(23)) == list(b.stream_bytes(23))


def test_batch_scans_is_validated() -> None:
    with pytest.raises(ValueError, match="batch_scans must be an integer >= 1, got 0"):
        LMS291Device(batch_scans=0)


def test_through_the_pty_batched_scans_are_the_per_turn_scans() -> None:
    """Served (batches measured on worker threads ahead of the client, a bounded queue, no
    lock-step): the client decodes the scans of the per-turn device, in order, none lost."""
    n = 150

    def read(source, batch: int) -> tuple[np.ndarray, list[int]]:
        with VirtualLMS291(source, paced=False, batch_scans=batch) as dev:
            path = dev.serve_pty()
            with LMS2xx(path, baud=500000, scan_index_origin=0) as lms:
                blocks = list(lms.stream(n))
                assert lms.counters.lost == 0
        first = round(blocks[0].t[0] / blocks[0].meta.get("scan_period", 2 / 75))
        codes = np.concatenate([b.codes for b in blocks])
        t = np.concatenate([b.t for b in blocks])
        return codes, [first, *np.rint(np.diff(t) * 37.5).astype(int).tolist()]

    codes_a, steps_a = read(Counting(RoomSource(seed=4), many_turns=False), 1)
    codes_b, steps_b = read(Counting(RoomSource(seed=4), many_turns=True), 32)
    assert steps_b == steps_a and set(steps_b[1:]) == {1}
    np.testing.assert_array_equal(codes_a, codes_b)
