"""Property tests of the incremental telegram parser: random bytes, truncation, bit flips and
garbage between valid telegrams, in any chunking. It raises nothing, holds at most one frame, and
finds every valid telegram after the garbage."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.lms2xx import protocol as P
from drivers.lms2xx.errors import ProtocolError

SETTINGS = settings(max_examples=150, derandomize=True, deadline=None)


@st.composite
def reply_telegrams(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["b0", "a0", "bb", "b2", "any"]))
    if kind == "b0":
        n = draw(st.integers(1, 401))
        words = np.asarray(
            draw(st.lists(st.integers(0, 0x1FFF), min_size=n, max_size=n)), np.uint16
        )
        idx = draw(st.none() | st.integers(0, 255))
        return P.encode_measurement(words, scan_index=idx, telegram_index=idx)
    if kind == "a0":
        return P.reply(0xA0, bytes([draw(st.integers(0, 2))]))
    if kind == "bb":
        return P.reply(0xBB, bytes.fromhex("01 B4 00 32 00"))
    if kind == "b2":
        return P.reply(0xB2, draw(st.binary(max_size=20)))
    cmd = draw(st.integers(0x80, 0xFF))
    return P.reply(cmd, draw(st.binary(max_size=60)), status=draw(st.integers(0, 255)))


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    return [data[a:b] for a, b in itertools.pairwise(points)]


def run(parser: P.TelegramParser, chunks: list[bytes]) -> list[P.Telegram | P.Control]:
    out: list[P.Telegram | P.Control] = []
    for c in chunks:
        out += parser.feed(c)
        assert parser.buffered <= P.MAX_FRAME  # bounded memory, whatever arrives
    out += parser.flush()
    assert parser.buffered == 0
    return out


def is_subsequence(needles: list[bytes], hay: list[bytes]) -> bool:
    it = iter(hay)
    return all(any(n == h for h in it) for n in needles)


def telegrams(items: list[P.Telegram | P.Control]) -> list[bytes]:
    return [t.raw for t in items if isinstance(t, P.Telegram)]


@SETTINGS
@given(st.binary(max_size=4000), st.lists(st.integers(0, 5000), max_size=30))
def test_random_bytes_never_raise_and_stay_bounded(data: bytes, cuts: list[int]) -> None:
    parser = P.TelegramParser(replies=None)
    items = run(parser, chunked(data, cuts))
    c = parser.counters
    used = sum(len(t.raw) for t in items if isinstance(t, P.Telegram))
    # every byte is accounted for: in a telegram, an event, or skipped
    assert used + c.acks + c.naks + c.bytes_skipped == len(data)


@SETTINGS
@given(
    st.lists(reply_telegrams(), min_size=1, max_size=6),
    st.binary(max_size=900),
    st.lists(st.integers(0, 10000), max_size=20),
)
def test_every_telegram_after_garbage_is_found(
    tels: list[bytes], garbage: bytes, cuts: list[int]
) -> None:
    stream = garbage + b"".join(tels)
    found = telegrams(run(P.TelegramParser(), chunked(stream, cuts)))
    assert found[-len(tels) :] == tels


@SETTINGS
@given(
    st.lists(reply_telegrams(), min_size=2, max_size=6),
    st.data(),
    st.lists(st.integers(0, 10000), max_size=20),
)
def test_truncated_telegrams_lose_only_themselves(
    tels: list[bytes], data: st.DataObject, cuts: list[int]
) -> None:
    cut = data.draw(st.sets(st.integers(0, len(tels) - 1), max_size=len(tels) - 1))
    parts = []
    for i, t in enumerate(tels):
        parts.append(t[: data.draw(st.integers(0, len(t) - 1))] if i in cut else t)
    found = telegrams(run(P.TelegramParser(), chunked(b"".join(parts), cuts)))
    assert found == [t for i, t in enumerate(tels) if i not in cut]


@SETTINGS
@given(st.lists(reply_telegrams(), min_size=2, max_size=6), st.data())
def test_bit_flips_do_not_hide_neighbours(tels: list[bytes], data: st.DataObject) -> None:
    hit = data.draw(st.sets(st.integers(0, len(tels) - 1), min_size=1, max_size=len(tels) - 1))
    single = data.draw(st.booleans())
    parts = []
    for i, t in enumerate(tels):
        if i in hit:
            b = bytearray(t)
            for _ in range(1 if single else data.draw(st.integers(2, 4))):
                pos = data.draw(st.integers(0, len(b) - 1))
                b[pos] ^= 1 << data.draw(st.integers(0, 7))
            t = bytes(b)
        parts.append(t)
    found = telegrams(run(P.TelegramParser(), [b"".join(parts)]))
    intact = [p for p, t in zip(parts, tels, strict=True) if p == t]
    # every intact telegram comes through, in order
    assert is_subsequence(intact, found)
    if single:  # a single flipped bit is always caught (see the blind-spot test below)
        assert all(t in tels for t in found)


def test_crc_blind_spot_adjacent_bytes_shifted_by_one_bit() -> None:
    """The SICK CRC feeds each byte through a two-byte window shifted one bit per byte, so bit j
    of byte n and bit j + 1 of byte n + 1 enter at the same place: flipping both is invisible.
    (Why the virtual device's garbling is UART-like: flips, drops, inserts, bursts.)"""
    tel = bytearray(P.encode_measurement(np.arange(10, 20, dtype=np.uint16)))
    for n in range(5, len(tel) - 4):
        for j in range(7):
            bad = bytearray(tel)
            bad[n] ^= 1 << j
            bad[n + 1] ^= 1 << (j + 1)
            assert P.crc16(bytes(bad[:-2])) == P.crc16(bytes(tel[:-2]))
    one = bytearray(tel)
    one[7] ^= 0x04
    assert P.crc16(bytes(one[:-2])) != P.crc16(bytes(tel[:-2]))


@SETTINGS
@given(
    st.lists(reply_telegrams(), min_size=1, max_size=5),
    st.lists(st.binary(max_size=80), min_size=1, max_size=5),
)
def test_garbage_between_every_telegram(tels: list[bytes], noise: list[bytes]) -> None:
    stream = b"".join(noise[i % len(noise)] + t for i, t in enumerate(tels))
    found = telegrams(
        run(P.TelegramParser(), [stream[i : i + 7] for i in range(0, len(stream), 7)])
    )
    assert is_subsequence(tels, found)


@SETTINGS
@given(st.binary(min_size=0, max_size=900), st.integers(0x80, 0xFF))
def test_measurement_decoder_raises_only_its_typed_errors(payload: bytes, status: int) -> None:
    tel = P.parse_frame(P.reply(0xB0, payload[: P.MAX_LEN - 2], status=status))
    for mode in (0, 3, 5, 0x0F):
        try:
            m = P.decode_measurement(tel, measuring_mode=mode)
        except ProtocolError:
            continue
        assert m.ranges.shape == m.values.shape == (m.n_values,)
        assert (np.isnan(m.ranges) == (m.codes > 0)).all()


def test_ack_nak_are_events_only_at_frame_boundaries() -> None:
    a0 = P.reply(0xA0, b"\x00")
    parser = P.TelegramParser()
    items = parser.feed(b"\x06" + a0 + b"\x15")
    assert items == [P.Control.ACK, P.parse_frame(a0), P.Control.NAK]
    # inside noise an 0x06 is just a noise byte
    items = parser.feed(b"\x33\x06\x15" + a0)
    assert items == [P.parse_frame(a0)]
    assert parser.counters.bytes_skipped == 3 and (parser.counters.acks, parser.counters.naks) == (
        1,
        1,
    )


def test_a_false_header_swallowing_a_reply_is_resolved_by_flush() -> None:
    a0 = P.reply(0xA0, b"\x00")
    parser = P.TelegramParser()
    assert parser.feed(b"\x02\x80\x00\x01\xb0" + a0) == []  # LEN 256 claims the reply
    assert parser.pending
    assert parser.flush() == [P.parse_frame(a0)]
    assert parser.counters.incomplete == 1 and parser.counters.resyncs == 1
