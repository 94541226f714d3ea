"""The parser's fast path against its references: the compiled frame CRCs and the numpy
`crc16_frames` against `crc16_reference`, the parser with and without them, the decoder's
tables against the arithmetic they replace."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.lms2xx import _kernels
from drivers.lms2xx import protocol as P
from drivers.lms2xx.device import DEFAULT_CONFIG, LMS291Device
from drivers.lms2xx.feeds import RoomSource


def _stream(n: int, seed: int) -> list[bytes]:
    gen = np.random.default_rng(seed)
    out = []
    for i in range(n):
        k = int(gen.integers(1, 402))
        words = gen.integers(0, 0x10000, k).astype(np.uint16)
        out.append(P.encode_measurement(words, units="mm", scan_index=i, telegram_index=i))
    out.append(P.reply(P.Reply.MODE, b"\x00"))
    return out


def test_crc16_frames_and_the_kernel_are_the_reference() -> None:
    tels = _stream(30, 1)
    buf = b"".join(tels)
    starts = np.cumsum([0] + [len(t) for t in tels[:-1]])
    lengths = np.array([len(t) - 2 for t in tels])
    want = [P.crc16_reference(t[:-2]) for t in tels]
    assert P.crc16_frames(buf, starts, lengths).tolist() == want
    assert P.crc16_frames(buf, starts[:1], lengths[:1]).tolist() == want[:1]
    assert P.crc16_frames(buf, starts[:0], lengths[:0]).tolist() == []
    got_starts, got = _kernels.frame_crcs(np.frombuffer(buf, np.uint8), P.STX, P.MAX_LEN)
    assert got_starts.tolist() == starts.tolist() and got.tolist() == want
    # the golden check values
    for data, crc in ((b"123456789", 0xA656), (b"Lammert Bies", 0x0811)):
        assert P.crc16_frames(data, [0], [len(data)]).tolist() == [crc]
        assert _kernels._crc(np.frombuffer(data, np.uint8), 0, len(data)) == crc
    with pytest.raises(ValueError, match="frame lengths must be 1"):
        P.crc16_frames(buf, [0], [0])


@given(st.binary(min_size=1, max_size=900))
@settings(max_examples=200, deadline=None)
def test_the_kernel_crc_of_any_bytes(data: bytes) -> None:
    want = P.crc16_reference(data)
    assert _kernels._crc(np.frombuffer(data, np.uint8), 0, len(data)) == want
    assert P.crc16_frames(data, [0], [len(data)]).tolist() == [want]


def _parse(stream: bytes, chunk: int) -> tuple[list, dict]:
    parser = P.TelegramParser()
    items = []
    for k in range(0, len(stream), chunk):
        items += parser.feed(stream[k : k + chunk])
    items += parser.flush()
    return [(type(x).__name__, getattr(x, "raw", x)) for x in items], parser.counters.as_dict()


@pytest.mark.parametrize("chunk", [1, 97, 4096, 1 << 20])
def test_the_parser_finds_the_same_with_and_without_the_kernel(
    chunk: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A garbled stream (bit flips, lost and stray bytes, bursts, cut telegrams, line noise):
    the same telegrams, events and counters whichever CRC path runs."""
    cfg = P.ConfigBlock(DEFAULT_CONFIG).with_(realtime_indices=True).raw
    dev = LMS291Device(
        RoomSource(), paced=False, seed=9, config=cfg,
        garble_rate=0.2, truncate_rate=0.05, noise_rate=0.1,
    )  # fmt: skip
    dev.handle(P.request_baud(500000))
    stream = b"\x06" + b"".join(dev.stream_bytes(60)) + b"\x15" + b"".join(_stream(5, 2))
    fast = _parse(stream, chunk)
    monkeypatch.setenv(_kernels.ENV, "0")
    assert not _kernels.enabled()
    assert _parse(stream, chunk) == fast
    assert fast[1]["good"] > 40 and fast[1]["crc_failures"] > 0


@pytest.mark.parametrize("mode", [0x00, 0x03, 0x05, 0x0F])
@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("compiled", [True, False])
def test_decoding_is_the_arithmetic(
    mode: int, units: str, compiled: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every 16-bit word (in telegrams of 400 values) decodes as the masked value / scale,
    through the compiled decoder and through the tables."""
    # the switch `decode_measurement` reads on every call
    monkeypatch.setenv(_kernels.ENV, "1" if compiled else "0")
    mask = P.distance_mask(mode)
    scale = {"cm": 100.0, "mm": 1000.0}[units]
    for words in np.array_split(np.arange(0x10000, dtype=np.uint16), 164):
        m = P.decode_measurement(
            P.parse_frame(P.encode_measurement(words, units=units)), measuring_mode=mode
        )
        np.testing.assert_array_equal(m.flags, words >> mask.bit_length() if mask < 0xFFFF else 0)
        for got, want in zip(
            _kernels.decode_words(
                np.frombuffer(m_data(words, units), np.uint8), words.size, mask, scale
            ),
            P.decode_words(m_data(words, units), words.size, mask, units),
            strict=True,
        ):
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got.view(np.uint8), want.view(np.uint8))
        values = (words & mask).astype(np.uint16)
        special = values >= mask - 8
        ranges = values / scale
        ranges[special] = np.nan
        np.testing.assert_array_equal(m.values, values)
        np.testing.assert_array_equal(m.ranges.view(np.uint64), ranges.view(np.uint64))
        np.testing.assert_array_equal(m.codes, np.where(special, values, 0))
    assert m.ranges.flags.writeable and m.codes.flags.writeable


def m_data(words: np.ndarray, units: str) -> bytes:
    """The data bytes (count word and values) of a B0 telegram of `words`."""
    return P.parse_frame(P.encode_measurement(words, units=units)).data


def test_the_decoder_is_chosen_per_call_by_the_switch(monkeypatch: pytest.MonkeyPatch) -> None:
    """No hidden state: after a reply parser loaded the kernels, ``WORKBENCH_LMS2XX_KERNELS=0``
    still selects the tables on the next call, and ``=1`` the compiled decoder."""
    from drivers.lms2xx import measurement

    P.TelegramParser()  # loads the kernels
    tel = P.parse_frame(P.encode_measurement(np.arange(1, 362, dtype=np.uint16), units="cm"))
    want = P.decode_measurement(tel).ranges

    def refused(*args, **kwargs):
        raise AssertionError("the other decoder ran")

    monkeypatch.setenv(_kernels.ENV, "0")
    monkeypatch.setattr(_kernels, "decode_words", refused)
    np.testing.assert_array_equal(P.decode_measurement(tel).ranges, want)
    monkeypatch.undo()
    monkeypatch.setenv(_kernels.ENV, "1")
    monkeypatch.setattr(measurement, "decode_words", refused)
    np.testing.assert_array_equal(P.decode_measurement(tel).ranges, want)
