"""The virtual LMS291 in process: its state machine, its mirror clock, its range sources."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from drivers.lms2xx import protocol as P
from drivers.lms2xx.device import LMS291Device
from drivers.lms2xx.timing import beam_layout
from drivers.lms2xx.virtual import DEFAULT_CONFIG, LogRangeSource, RoomSource, VirtualLMS291
from drivers.rangesource import Measurement
from drivers.sim.beam import BeamModel
from tests.conftest import make_block


def ask(dev: VirtualLMS291, request: bytes) -> list[P.Telegram | P.Control]:
    return P.TelegramParser().feed(dev.handle(request))


def one(dev: VirtualLMS291, request: bytes) -> P.Telegram:
    items = ask(dev, request)
    assert items[0] is P.Control.ACK, items
    assert isinstance(items[1], P.Telegram) and len(items) == 2
    return items[1]


class Recording:
    """A RangeSource that remembers every call."""

    def __init__(self) -> None:
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        self.calls.append((times.copy(), angles.copy()))
        return Measurement(ranges=np.full(times.shape, 5.0), codes=np.zeros(times.shape, np.uint16))


def test_power_on_state() -> None:
    dev = VirtualLMS291(paced=False)
    assert (dev.baud, dev.mode, dev.variant, dev.units) == (9600, 0x25, (180, 0.5), "cm")
    st = P.decode_status(one(dev, P.request_status()))
    assert (st.baud, st.operating_mode, st.fov_deg, st.resolution_deg, st.units) == (
        9600,
        0x25,
        180,
        0.5,
        "cm",
    )
    assert P.decode_type(one(dev, P.request_type())) == "LMS291;S05;V03.10    "
    assert P.decode_config(one(dev, P.request_read_config())).raw == DEFAULT_CONFIG
    assert P.decode_errors(one(dev, P.request_errors())) == []


def test_the_state_machine_alone_answers_byte_for_byte_without_threads() -> None:
    """device.LMS291Device is the whole protocol: bytes in, bytes out, no transport, no thread."""
    session = [
        P.request_status(),
        P.request_baud(38400),
        P.request_type(),
        b"\x02\x00\x01\x00\x31\x00\x00",  # a bad CRC: NAK
        P.request_mode(P.Mode.CONTINUOUS),
    ]
    threads = threading.active_count()
    alone = LMS291Device(paced=False, seed=2, garble_rate=0.3, nak_rate=0.2)
    served = VirtualLMS291(paced=False, seed=2, garble_rate=0.3, nak_rate=0.2)
    for request in session:
        assert alone.handle(request) == served.handle(request)
    assert list(alone.stream_bytes(12)) == list(served.stream_bytes(12))
    assert alone.counters == served.counters and alone.counters.naks_sent >= 1
    assert alone.garbled_scans == served.garbled_scans != []
    assert alone.baud == 38400 and not hasattr(alone, "serve_pty")
    assert threading.active_count() == threads


def test_baud_change_answers_at_the_old_rate_then_switches() -> None:
    dev = VirtualLMS291(paced=False)
    assert dev.handle(P.request_baud(500000)) == bytes.fromhex("06 02 80 03 00 A0 00 10 16 0A")
    assert dev.baud == 500000
    assert P.decode_status(one(dev, P.request_status())).baud == 500000


def test_installation_mode_needs_the_password_and_gates_config_writes() -> None:
    dev = VirtualLMS291(paced=False)
    cfg = P.ConfigBlock(DEFAULT_CONFIG).with_(units="mm", realtime_indices=True)
    ok, echo = P.decode_config_written(one(dev, P.request_write_config(cfg)))
    assert not ok and echo == DEFAULT_CONFIG  # not in installation mode
    assert P.decode_mode_reply(one(dev, P.request_installation_mode("SICK_PLS"))) == 1
    assert P.decode_mode_reply(one(dev, P.request_installation_mode("SICK_LMS"))) == 0
    ok, echo = P.decode_config_written(one(dev, P.request_write_config(cfg)))
    assert ok and echo == cfg.raw and dev.counters.config_writes == 1
    # 32-byte blocks of older firmware are accepted too
    ok, _ = P.decode_config_written(one(dev, P.request_write_config(cfg.raw[:32])))
    assert ok and dev.config.raw == cfg.raw[:32]
    bad = bytearray(cfg.raw)
    bad[6] = 7  # unknown units
    ok, _ = P.decode_config_written(one(dev, P.request_write_config(bytes(bad))))
    assert not ok
    assert P.decode_mode_reply(one(dev, P.request_stop_continuous())) == 0 and dev.mode == 0x25


def test_variants_and_the_refused_180_quarter_degree() -> None:
    dev = VirtualLMS291(paced=False)
    assert P.decode_variant_reply(one(dev, P.request_variant(180, 0.25))) == (False, 180, 0.5)
    assert P.decode_variant_reply(one(dev, P.request_variant(100, 0.25))) == (True, 100, 0.25)
    assert dev.layout.n_beams == 401
    assert P.decode_variant_reply(one(dev, P.request_variant(180, 1.0))) == (True, 180, 1.0)
    words = P.decode_measurement(one(dev, P.request_scan())).values
    assert words.size == 181


def test_bad_crc_gets_a_nak_and_unknown_commands_a_92() -> None:
    dev = VirtualLMS291(paced=False)
    bad = bytearray(P.request_status())
    bad[-1] ^= 0xFF
    assert dev.handle(bytes(bad)) == b"\x15"
    tel = one(dev, P.frame(0x55))
    assert tel.command == P.Reply.NOT_ACKNOWLEDGED and dev.counters.unknown_commands == 1


def test_reset_goes_back_to_9600_and_announces_itself() -> None:
    dev = VirtualLMS291(paced=False)
    dev.handle(P.request_baud(38400))
    items = ask(dev, P.request_reset())
    assert items[0] is P.Control.ACK and items[1].command == P.Reply.RESET
    assert items[2].command == P.Reply.POWER_ON and P.decode_type(items[2]) == dev.type_string
    assert dev.baud == 9600 and dev.mode == 0x25


def test_mirror_clock_contract() -> None:
    """Scan i of two turns: the source is asked for turn 0 then turn 1 at i·period + beam_time."""
    src = Recording()
    dev = VirtualLMS291(src, paced=False)
    dev.handle(P.request_baud(500000))
    list(dev.stream_bytes(3))
    lay = beam_layout(180, 0.5)
    assert len(src.calls) == 6
    for k, (times, angles) in enumerate(src.calls):
        i, turn = divmod(k, 2)
        sel = lay.turn == turn
        np.testing.assert_array_equal(times, i * lay.scan_period + lay.beam_time[sel])
        np.testing.assert_array_equal(angles, lay.angles[sel])
    # turn k starts at k/75 s; its first beam is at device angle 0 (turn 0) or 0.5° (turn 1)
    first = np.arange(6) / 75.0 + np.tile([0.0, 0.5], 3) / 360 / 75.0
    np.testing.assert_allclose([c[0][0] for c in src.calls], first, rtol=0, atol=1e-15)


def test_a_slow_link_makes_the_device_skip_scans() -> None:
    """732 bytes take 190.6 ms at 38400 baud: every 8th scan (4.7 scans/s, as [MJ] measured)."""
    dev = VirtualLMS291(
        paced=False, config=P.ConfigBlock(DEFAULT_CONFIG).with_(realtime_indices=True).raw
    )
    dev.handle(P.request_baud(38400))
    tels = P.TelegramParser().feed(b"".join(dev.stream_bytes(4)))
    assert [P.decode_measurement(t).scan_index for t in tels] == [0, 8, 16, 24]
    assert [P.decode_measurement(t).telegram_index for t in tels] == [0, 1, 2, 3]
    assert dev.counters.scans_skipped == 21 and dev.counters.scans_measured == 4


def test_partial_mode_sends_every_turn() -> None:
    dev = VirtualLMS291(paced=False)
    dev.handle(P.request_baud(500000))
    one(dev, P.request_mode(P.Mode.PARTIAL))  # the A0; streaming starts after it
    assert dev.streaming
    tels = P.TelegramParser().feed(b"".join(dev.stream_bytes(2)))
    ms = [P.decode_measurement(t) for t in tels]
    assert [(m.partial, m.partial_index, m.n_values) for m in ms] == [
        (True, 0, 181),
        (True, 2, 180),
    ] * 2


def test_room_source_is_deterministic_and_has_a_doorway() -> None:
    room = RoomSource()
    lay = beam_layout(180, 0.5)
    a = room.measure(np.zeros(lay.n_beams), lay.angles)
    b = room.measure(np.zeros(lay.n_beams), lay.angles)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    ahead = np.abs(lay.angles) < np.deg2rad(1.0)
    assert np.isnan(a.ranges[ahead]).all() and (a.codes[ahead] == 8191).all()
    sigma = room.model.sigma(3.0)
    assert abs(a.ranges[0] - 3.0) < 4 * sigma and abs(a.ranges[-1] - 3.0) < 4 * sigma  # side walls
    assert not np.array_equal(
        a.ranges, RoomSource(seed=1).measure(np.zeros(lay.n_beams), lay.angles).ranges
    )
    # the person moves between the two interlaced turns
    later = room.measure(np.full(lay.n_beams, 1.0), lay.angles)
    assert not np.array_equal(np.nan_to_num(a.ranges), np.nan_to_num(later.ranges))


def test_room_geometry_through_a_noise_free_beam_model() -> None:
    """With σ = 0, no impulses and the centre ray only, the readings are the room's distances."""
    exact = BeamModel(
        units="mm", sigma0_m=0.0, sigma_per_m=0.0, impulse_rate=0.0, footprint_rings=0
    )
    lay = beam_layout(180, 1.0)
    m = RoomSource(model=exact).measure(np.full(lay.n_beams, 2.0), lay.angles)  # person at y = 0
    deg = np.rint(np.degrees(lay.angles)).astype(int)
    r = dict(zip(deg.tolist(), m.ranges.tolist(), strict=True))
    assert r[90] == 3.0 and r[-90] == 3.0  # the side walls
    assert r[45] == pytest.approx(3.0 * np.sqrt(2), abs=5e-4)  # the left wall at 45°
    assert r[0] == 1.75  # the person (r = 0.25 m at x = 2, y = 0) in front of the doorway
    assert r[-20] == pytest.approx(6.0 / np.cos(np.radians(20)), abs=5e-4)  # the far wall
    pillar = np.hypot(3.0, 1.5) - 0.3  # the pillar's near side, on its centre line
    assert r[round(np.degrees(np.arctan2(1.5, 3.0)))] == pytest.approx(pillar, abs=0.01)
    assert (m.labels == 0).all()


def test_log_source_replays_a_range_log_scan_for_scan() -> None:
    block = make_block(6, 361, seed=4)
    block = block.replace(ranges=np.rint(block.ranges * 100) / 100)
    src = LogRangeSource(block)
    lay = beam_layout(180, 0.5)
    for i in range(6):
        got = np.empty(lay.n_beams)
        for turn in range(2):
            sel = lay.turn == turn
            got[sel] = src.measure(i * lay.scan_period + lay.beam_time[sel], lay.angles[sel]).ranges
        np.testing.assert_array_equal(got, block.ranges[i])
    # looping: scan 6 is scan 0 again
    m = src.measure(6 * lay.scan_period + lay.beam_time[::2], lay.angles[::2])
    np.testing.assert_array_equal(m.ranges, block.ranges[0, ::2])
    assert (m.codes[np.isnan(m.ranges)] == 8191).all()


def test_faults_are_counted() -> None:
    dev = VirtualLMS291(paced=False, seed=3, garble_rate=0.2, truncate_rate=0.1, noise_rate=0.1)
    dev.handle(P.request_baud(500000))
    list(dev.stream_bytes(200))
    c = dev.counters
    assert c.telegrams_sent == 200 and c.garbled > 0 and c.truncated > 0 and c.noise_bursts > 0
    assert len(dev.garbled_scans) == c.garbled + c.truncated


def test_option_validation() -> None:
    with pytest.raises(ValueError, match=r"garble_rate must be within 0 … 1, got 1.5"):
        VirtualLMS291(garble_rate=1.5)
    with pytest.raises(ValueError, match=r"mismatch must be 'garbage' or 'silent', got 'loud'"):
        VirtualLMS291(mismatch="loud")
    with pytest.raises(ValueError, match=r"power_on_baud must be one of .* got 115200"):
        VirtualLMS291(power_on_baud=115200)
