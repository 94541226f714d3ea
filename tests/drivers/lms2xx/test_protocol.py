"""LMS2xx telegrams: the CRC, every golden telegram, the captured 361-value scan, the decoders."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.lms2xx import protocol as P
from drivers.lms2xx.errors import ChecksumError, ProtocolError
from tests.drivers.lms2xx.golden import (
    CAPTURED_B0_361_MM,
    GOLDEN_REPLIES,
    GOLDEN_REQUESTS,
    KNOWN_BAD_500K,
)


def h(s: str) -> bytes:
    return bytes.fromhex(s)


# -- CRC ------------------------------------------------------------------------------------


def test_crc_check_values() -> None:
    assert P.crc16(b"123456789") == 0xA656
    assert P.crc16(b"Lammert Bies") == 0x0811
    assert P.crc16_reference(b"123456789") == 0xA656


@settings(max_examples=300, derandomize=True)
@given(st.binary(min_size=0, max_size=P.MAX_FRAME))
def test_table_crc_equals_the_printed_routine(data: bytes) -> None:
    assert P.crc16(data) == P.crc16_reference(data)


def test_crc_of_every_golden_telegram() -> None:
    for name, hexes in {**GOLDEN_REQUESTS, **GOLDEN_REPLIES}.items():
        raw = h(hexes).lstrip(b"\x06")
        assert P.crc16(raw[:-2]) == raw[-2] | raw[-1] << 8, name


def test_known_bad_copy_is_rejected() -> None:
    with pytest.raises(ChecksumError, match=r"CRC 0x0850 received, 0x0858 computed"):
        P.parse_frame(h(KNOWN_BAD_500K))


# -- requests -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "built"),
    [
        ("status", P.request_status()),
        ("errors", P.request_errors()),
        ("type", P.request_type()),
        ("read_config", P.request_read_config()),
        ("reset", P.request_reset()),
        ("one_scan", P.request_scan()),
        ("start_stream", P.request_continuous()),
        ("stop_stream", P.request_stop_continuous()),
        ("baud_38400", P.request_baud(38400)),
        ("baud_19200", P.request_baud(19200)),
        ("baud_9600", P.request_baud(9600)),
        ("baud_500000", P.request_baud(500000)),
        ("install", P.request_installation_mode("SICK_LMS")),
        ("variant_180_1", P.request_variant(180, 1.0)),
        ("variant_180_05", P.request_variant(180, 0.5)),
        ("variant_100_025", P.request_variant(100, 0.25)),
        ("variant_100_1", P.request_variant(100, 1.0)),
        ("variant_100_05", P.request_variant(100, 0.5)),
        ("field_a_45", P.frame(0x45, b"\x01\x00")),
        ("active_field_41", P.frame(0x41, b"\x00")),
    ],
)
def test_request_builders_give_the_golden_bytes(name: str, built: bytes) -> None:
    assert built == h(GOLDEN_REQUESTS[name])


def test_every_golden_request_parses_as_a_request() -> None:
    parser = P.TelegramParser(replies=False)
    stream = b"".join(h(v) for v in GOLDEN_REQUESTS.values())
    got = parser.feed(stream)
    assert [t.raw for t in got] == [h(v) for v in GOLDEN_REQUESTS.values()]
    assert all(t.status is None and not t.is_reply for t in got)
    assert parser.counters.bytes_skipped == 0


def test_request_builders_validate() -> None:
    with pytest.raises(ValueError, match=r"9600, 19200, 38400 or 500000 baud, got 115200"):
        P.request_baud(115200)
    with pytest.raises(ValueError, match=r"variant must be 100 or 180 deg .* got 90 deg / 0.5 deg"):
        P.request_variant(90, 0.5)
    with pytest.raises(ValueError, match=r"8 characters .* got 'SICK'"):
        P.request_installation_mode("SICK")
    with pytest.raises(ValueError, match=r"32 or 34 bytes, got 3"):
        P.request_write_config(b"abc")
    with pytest.raises(ValueError, match=r"telegram too long: LEN 815"):
        P.frame(0x77, bytes(814))


# -- replies --------------------------------------------------------------------------------


def test_ack_then_mode_reply() -> None:
    items = P.TelegramParser().feed(h(GOLDEN_REPLIES["ack_mode_ok"]))
    assert items[0] is P.Control.ACK
    tel = items[1]
    assert (tel.address, tel.command, tel.status) == (0x80, 0xA0, 0x10)
    assert P.decode_mode_reply(tel) == 0
    assert P.reply(0xA0, b"\x00") == h(GOLDEN_REPLIES["ack_mode_ok"])[1:]


def test_reply_from_address_81_and_power_on() -> None:
    tel = P.parse_frame(h(GOLDEN_REPLIES["mode_ok_addr81"]))
    assert tel.address == 0x81 and P.decode_mode_reply(tel) == 0
    on = P.parse_frame(h(GOLDEN_REPLIES["power_on"]))
    assert on.command == P.Reply.POWER_ON
    assert P.decode_type(on) == "LMS200;301063;V02.06 "
    assert on.status == 0x13
    s = P.decode_status_byte(on.status)
    assert (s.code, s.severity, s.device, s.restart) == (3, "error", 2, False)


def test_computed_replies() -> None:
    assert P.decode_mode_reply(P.parse_frame(h(GOLDEN_REPLIES["wrong_password"]))) == 1
    ok, fov, res = P.decode_variant_reply(P.parse_frame(h(GOLDEN_REPLIES["variant_180_05_ok"])))
    assert (ok, fov, res) == (True, 180, 0.5)
    assert P.reply(0xBB, h("01 B4 00 32 00")) == h(GOLDEN_REPLIES["variant_180_05_ok"])
    reset = P.parse_frame(h(GOLDEN_REPLIES["reset_ack"]))
    assert (reset.command, reset.data, reset.status) == (0x91, b"", 0x10)


def test_five_value_cm_telegram_with_special_codes() -> None:
    tel = P.parse_frame(h(GOLDEN_REPLIES["b0_5_values_cm"]))
    m = P.decode_measurement(tel)
    assert m.units == "cm" and m.n_values == 5 and not m.partial
    np.testing.assert_array_equal(m.values, [100, 200, 8191, 8190, 8183])
    np.testing.assert_array_equal(m.ranges[:2], [1.0, 2.0])
    assert np.isnan(m.ranges[2:]).all()
    np.testing.assert_array_equal(m.codes, [0, 0, 8191, 8190, 8183])
    assert m.scan_index is None and m.telegram_index is None and m.status == 0x10
    words = P.encode_ranges(
        np.array([1.0, 2.0, np.nan, np.nan, np.nan]), np.array([0, 0, 8191, 8190, 8183])
    )
    assert P.encode_measurement(words) == tel.raw


def test_captured_361_value_scan() -> None:
    tel = P.parse_frame(CAPTURED_B0_361_MM)
    assert len(tel.raw) == 732 and tel.raw[-2:] == b"\x64\x47"
    assert tel.data[:2] == b"\x69\x41" and tel.status == 0x10
    m = P.decode_measurement(tel, measuring_mode=0x02)
    assert m.units == "mm" and m.n_values == 361 and not m.partial
    assert (m.values.min(), m.values.max()) == (407, 4769)
    assert not np.isnan(m.ranges).any()
    assert m.ranges[0] == 2251 / 1000.0 and m.ranges[360] == 1304 / 1000.0
    flagged = np.flatnonzero(m.flags & 1)  # bit 13: field A in mode 02
    assert (flagged.size, flagged.min(), flagged.max()) == (89, 263, 359)
    # in the 16-bit mode 0x0F the flag bit becomes part of the value
    m16 = P.decode_measurement(tel, measuring_mode=0x0F)
    assert m16.values[263] == m.values[263] + 0x2000


def test_decoded_ranges_are_value_over_scale() -> None:
    gen = np.random.default_rng(3)
    r = np.rint(gen.uniform(0.1, 80.0, 361) * 100) / 100
    m = P.decode_measurement(P.parse_frame(P.encode_measurement(P.encode_ranges(r))))
    np.testing.assert_array_equal(m.ranges, r)  # bit-identical
    r_mm = np.rint(gen.uniform(0.1, 8.0, 181) * 1000) / 1000
    w = P.encode_ranges(r_mm, units="mm")
    m = P.decode_measurement(
        P.parse_frame(P.encode_measurement(w, units="mm", scan_index=300, telegram_index=7))
    )
    np.testing.assert_array_equal(m.ranges, r_mm)
    assert (m.units, m.scan_index, m.telegram_index) == ("mm", 300 % 256, 7)


def test_masks_and_special_codes_follow_the_measuring_mode() -> None:
    assert [P.distance_mask(m) for m in (0, 2, 3, 4, 5, 6, 0x0F)] == [
        0x1FFF, 0x1FFF, 0x3FFF, 0x3FFF, 0x7FFF, 0x7FFF, 0xFFFF,
    ]  # fmt: skip
    words = P.encode_ranges(
        np.array([12.0, np.nan, 40.0]), np.array([0, 8190, 0]), units="mm", measuring_mode=3
    )
    np.testing.assert_array_equal(words, [12000, 0x3FFE, 0x3FF7])  # dazzle, above maximum
    m = P.decode_measurement(
        P.parse_frame(P.encode_measurement(words, units="mm")), measuring_mode=3
    )
    assert m.ranges[0] == 12.0 and np.isnan(m.ranges[1:]).all()
    np.testing.assert_array_equal(m.codes, [0, 0x3FFE, 0x3FF7])
    with pytest.raises(ProtocolError, match=r"0x3F delivers reflectivity"):
        P.distance_mask(0x3F)


def test_partial_scan_count_word() -> None:
    tel = P.parse_frame(P.encode_measurement(np.arange(1, 181, dtype=np.uint16), partial_index=2))
    m = P.decode_measurement(tel)
    assert m.partial and m.partial_index == 2 and m.n_values == 180
    assert tel.data[:2] == (180 | 0x2000 | 2 << 11).to_bytes(2, "little")


def test_measurement_decoder_errors_name_what_was_received() -> None:
    bad_len = P.parse_frame(P.reply(0xB0, h("05 00 64 00")))
    with pytest.raises(
        ProtocolError,
        match=r"count word 0x0005 says 5 values \(12 data bytes or 14 with real-time indices\), the telegram carries 4",
    ):
        P.decode_measurement(bad_len)
    with pytest.raises(ProtocolError, match=r"unit bits 2"):
        P.decode_measurement(P.parse_frame(P.reply(0xB0, h("01 80 64 00"))))
    with pytest.raises(ProtocolError, match=r"expected a B0 measurement, got 0xA0"):
        P.decode_measurement(P.parse_frame(P.reply(0xA0, b"\x00")))
    with pytest.raises(ProtocolError, match=r"byte 0: expected STX 0x02, got 0x06"):
        P.parse_frame(h(GOLDEN_REPLIES["ack_mode_ok"])[:-1])
    with pytest.raises(ProtocolError, match=r"LEN 3 does not match the 8-byte frame"):
        P.parse_frame(h(GOLDEN_REPLIES["wrong_password"])[:-1])


def test_status_telegram_fields() -> None:
    d = bytearray(P.B1_DATA_BYTES)
    body = bytearray(b"\xb1") + d
    body[1:8] = b"V03.10 "
    body[8] = 0x25
    body[102] = 0
    body[107:109] = (180).to_bytes(2, "little")
    body[109:111] = (50).to_bytes(2, "little")
    body[116:118] = P.BAUD_WORDS[500000].to_bytes(2, "little")
    body[122] = 1
    body[123] = 1
    tel = P.parse_frame(P.reply(0xB1, bytes(body[1:])))
    assert len(tel.raw) == 4 + 154 + 2  # LEN 154
    s = P.decode_status(tel)
    assert (s.firmware, s.operating_mode, s.fov_deg, s.resolution_deg, s.baud, s.units, s.laser_on) == (
        "V03.10 ", 0x25, 180, 0.5, 500000, "mm", True,
    )  # fmt: skip
    with pytest.raises(
        ProtocolError, match=r"0xB1 \(status\) reply: 3 data bytes, expected at least 130"
    ):
        P.decode_status(P.parse_frame(P.reply(0xB1, b"abc")))


def test_config_block_read_modify_write_keeps_unknown_bytes() -> None:
    raw = bytes(range(34))
    cfg = P.ConfigBlock(raw)
    assert cfg.measuring_mode == 5 and cfg.availability == 4 and not cfg.realtime_indices
    new = cfg.with_(units="mm", realtime_indices=True)
    assert new.raw[6] == 1 and new.realtime_indices and new.raw[4] == 6
    assert new.raw[:4] == raw[:4] and new.raw[7:] == raw[7:]
    assert P.request_write_config(new)[5:-2] == new.raw
    assert P.ConfigBlock(raw[:32]).raw == raw[:32]
    with pytest.raises(ProtocolError, match=r"expected 32 or 34 bytes, got 33"):
        P.ConfigBlock(raw[:33])
    with pytest.raises(ValueError, match=r"units must be 'cm' or 'mm', got 'dm'"):
        cfg.with_(units="dm")


def test_errors_and_type_replies() -> None:
    assert P.decode_errors(P.parse_frame(P.reply(0xB2, h("01 02 03 04")))) == [(1, 2), (3, 4)]
    assert (
        P.decode_type(P.parse_frame(P.reply(0xBA, b"LMS291;200001;V03.10 ")))
        == "LMS291;200001;V03.10 "
    )
    ok, echo = P.decode_config_written(P.parse_frame(P.reply(0xF7, b"\x01" + bytes(34))))
    assert ok and echo == bytes(34)
    with pytest.raises(ProtocolError, match=r"expected a 0xBA \(type\) reply, got 0xB1"):
        P.decode_type(P.parse_frame(P.reply(0xB1, b"")))
