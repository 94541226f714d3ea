"""The SICK CRC's blind spots, exactly, and the plausibility screen behind it: what it catches,
and that it rejects nothing on clean simulator data."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import ClientCounters, ScanAssembler
from drivers.lms2xx.screen import PlausibilityScreen, documented_codes
from drivers.lms2xx.screen import flip_masks as screen_flip_masks
from experiments.crc_screen import clean_frames, false_rejections, fuzz, sim_frames


def _surface(n: int = 361, base: int = 400) -> np.ndarray:
    """A wall seen across the scan: smooth values, 1 unit of ripple."""
    k = np.arange(n)
    return (base + 50 * np.sin(k / 40) + (k % 2)).astype(np.uint16)


def _frame(words: np.ndarray, i: int, **kw: object) -> bytes:
    return P.encode_measurement(words, scan_index=i & 0xFF, telegram_index=i & 0xFF, **kw)  # type: ignore[arg-type]


def _primed(frames: list[bytes]) -> PlausibilityScreen:
    screen = PlausibilityScreen()
    for raw in frames:
        tel = P.parse_frame(raw)
        assert screen.check(tel, P.decode_measurement(tel)) is None
    return screen


def _crc_ok(raw: bytes | bytearray) -> bool:
    return P.crc16(bytes(raw[:-2])) == (raw[-2] | raw[-1] << 8)


def test_the_crc_sees_only_diagonals() -> None:
    """Bit j of byte p and bit j + d of byte p + d enter the register at the same place, for
    every d = 1..7 (up to the byte before the status, which enters once); of the 65,535 ways
    to change two adjacent bytes, exactly the 127 that flip e at byte p and e << 1 at byte
    p + 1 (e = 1..127) pass."""
    tel = bytes(_frame(_surface(), 7))
    assert _crc_ok(tel)
    for d in range(1, 8):
        for j in range(8 - d):
            for p in (0, 5, 100, len(tel) - 4 - d):  # up to the byte before the status
                bad = bytearray(tel)
                bad[p] ^= 1 << j
                bad[p + d] ^= 1 << (j + d)
                assert _crc_ok(bad), (d, j, p)
    p = 200
    passing = []
    for e in range(1, 65536):
        bad = bytearray(tel)
        bad[p] ^= e & 0xFF
        bad[p + 1] ^= e >> 8
        if _crc_ok(bad):
            passing.append((e & 0xFF, e >> 8))
    assert len(passing) == 127  # 0.19 %; an ideal 16-bit check passes 1 in 65,536
    assert all(hi == lo << 1 and lo < 128 for lo, hi in passing)
    for j in range(8):  # a single flipped bit is always caught, and a pair into the status byte
        bad = bytearray(tel)
        bad[p] ^= 1 << j
        assert not _crc_ok(bad)
        if j:
            bad = bytearray(tel)
            bad[len(tel) - 4] ^= 1 << (j - 1)
            bad[len(tel) - 3] ^= 1 << j
            assert not _crc_ok(bad)


def _collide(tel: bytes, p: int, j: int, d: int) -> P.Telegram:
    bad = bytearray(tel)
    bad[p] ^= 1 << j
    bad[p + d] ^= 1 << (j + d)
    assert _crc_ok(bad)
    return P.parse_frame(bytes(bad))


def test_the_screen_catches_crc_collisions_of_every_field() -> None:
    words = _surface()
    frames = [_frame(words, i) for i in range(10)]
    screen = _primed(frames[:9])
    tel = frames[9]
    # STX ADR LEN LEN | B0 cw cw | values (2 bytes each) | scan idx, telegram idx | status | CRC
    v0 = 7  # the first value's low byte
    idx = len(tel) - 5
    # a range value: bit 1 of value 100's high byte with bit 2 of value 101's low byte
    t = _collide(tel, v0 + 2 * 100 + 1, 1, 1)
    m = P.decode_measurement(t)
    assert m.values[100] == words[100] ^ 0x200 and m.values[101] == words[101] ^ 0x4
    assert screen.check(t, m) is None  # the scan is sound, its spoilt reading is not
    assert np.flatnonzero(screen.suspect).tolist() == [100]  # 101: 4 cm off, within noise
    cases = {
        # units cm -> mm (count word bit 14) with a bit of the first value
        "header": (6, 6, 1),
        # the scan index +32 with the telegram index +64
        "indices": (idx, 5, 1),
        # the reserved count word bit 10 with a bit of the first value
        "count word": (6, 2, 1),
    }
    for what, (p, j, d) in cases.items():
        screen = _primed(frames[:9])
        t = _collide(tel, p, j, d)
        why = screen.check(t, P.decode_measurement(t))
        assert why is not None and why.startswith(what), (what, why)
    # the reserved and partial-scan bits 10-13 of the count word
    screen = _primed(frames[:9])
    data = bytearray(P.parse_frame(tel).data)
    data[1] |= 0x04  # bit 10
    t = P.parse_frame(P.reply(P.Reply.MEASUREMENT, bytes(data)))
    assert str(screen.check(t, P.decode_measurement(t))).startswith("count word")


def test_a_real_change_of_status_or_units_costs_one_scan() -> None:
    words = _surface()
    frames = [_frame(words, i) for i in range(6)] + [
        _frame(words, i, status=0x90)
        for i in range(6, 10)  # pollution from scan 6 on
    ]
    screen = PlausibilityScreen()
    verdicts = []
    for raw in frames:
        tel = P.parse_frame(raw)
        verdicts.append(screen.check(tel, P.decode_measurement(tel)))
    assert [v is None for v in verdicts] == [True] * 6 + [False] + [True] * 3
    assert "status 0x90 instead of 0x10" in str(verdicts[6])


def test_reserved_codes_and_lonely_flags_are_implausible() -> None:
    assert documented_codes(0x1FFF) == {8183, 8186, 8187, 8189, 8190, 8191}
    words = _surface()
    screen = _primed([_frame(words, i) for i in range(4)])
    odd = words.copy()
    odd[50] = 8188  # reserved, never sent
    t = P.parse_frame(_frame(odd, 4))
    assert str(screen.check(t, P.decode_measurement(t))).startswith("codes")
    flagged = words.copy()
    flagged[80] |= 0x2000  # field A on one beam only (measuring mode 0: bits 13-15 are flags)
    t = P.parse_frame(_frame(flagged, 5))
    assert str(screen.check(t, P.decode_measurement(t))).startswith("flags")
    run = words.copy()
    run[80:90] |= 0x2000  # an object in field A: a run of beams
    t = P.parse_frame(_frame(run, 6))
    assert screen.check(t, P.decode_measurement(t)) is None


def test_the_assembler_refuses_and_drops_what_the_screen_finds() -> None:
    words = _surface()
    c = ClientCounters()
    asm = ScanAssembler(counters=c, scan_index_origin=0, drop_suspect=True)
    for i in range(5):
        assert asm.push(P.parse_frame(_frame(words, i)), 0.0) is not None
    tel = _frame(words, 5)
    block = asm.push(_collide(tel, 7 + 2 * 100 + 1, 1, 1), 0.0)  # value 100: +5.12 m
    assert block is not None and np.isnan(block.ranges[0, 100]) and c.screened == 1
    assert np.isfinite(np.delete(block.ranges[0], 100)).all()
    tel = _frame(words, 6)
    assert asm.push(_collide(tel, len(tel) - 5, 5, 1), 0.0) is None  # the scan index +32
    assert c.implausible == 1
    assert ScanAssembler(screen=False).screen is None
    # by default a suspect reading is counted, not dropped (a false echo can look the same)
    keep = ScanAssembler(scan_index_origin=0)
    for i in range(5):
        keep.push(P.parse_frame(_frame(words, i)), 0.0)
    block = keep.push(_collide(_frame(words, 5), 7 + 2 * 100 + 1, 1, 1), 0.0)
    assert block is not None and block.ranges[0, 100] == (words[100] ^ 0x200) / 100
    assert keep.counters.screened == 1


@pytest.mark.slow
def test_no_false_rejection_on_clean_simulator_data_and_what_the_fuzz_finds() -> None:
    """The room of the virtual LMS291 and a drive through the yard (no impulse noise): no scan
    refused, no reading flagged. With 1 % impulses the screen flags some of them (a false echo
    that happens to sit a bit flip away from its surface), a valid reading never. Over mutated
    telegrams it catches most of the harmful corruptions the CRC lets through (docs/lms291.md
    has the full run)."""
    room, room_labels = clean_frames(120)
    r = false_rejections(room, room_labels)
    assert r["scans rejected"] == 0 and r["readings flagged"] == 0
    drive, labels = sim_frames(3.0, impulse_rate=0.0)
    r = false_rejections(drive, labels)
    assert r["scans rejected"] == 0 and r["readings flagged"] == 0
    noisy, labels = sim_frames(3.0, impulse_rate=0.01, dropout_rate=0.01)
    r = false_rejections(noisy, labels)
    assert r["scans rejected"] == 0 and r["flagged valid"] == 0 and r["flagged mixed"] == 0
    f = fuzz(room, 400, seed=3)
    assert f["uart"]["passed"] == 0  # single flips, drops, stray bytes: the CRC sees them
    diag = f["diagonal"]
    assert diag["passed"] >= 390  # the blind spot: nearly all pass the CRC
    assert diag["harmful caught"] >= 0.7 * diag["harmful"]


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_screen_finds_the_suspects_the_reference_finds(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`_kernels.screen_values` against `_values_reference` (numpy) on surfaces with noise,
    flipped bits (single and CRC-pair), codes, depth edges, random scans, a previous scan
    present, absent or of another length, scans of 0–3 beams and every tolerance setting: the
    same suspects, beam for beam, through `_values` with the kernels loaded and without."""
    from workbench import switches

    monkeypatch.setenv(switches.LMS2XX, "1")  # `_values` takes the compiled screen
    gen = np.random.default_rng(seed)
    mask = P.distance_mask(0)
    masks = screen_flip_masks(mask.bit_length())
    found = 0
    for trial in range(240):
        n = int(gen.choice([0, 1, 2, 3, 181, 361]))
        kind = trial % 6
        lonely, fit_abs = float(gen.choice([1.0, 2.0, 3.5])), float(gen.choice([0.01, 0.03]))
        if kind == 5:  # ties: a flat wall in cm with beams exactly the 3 cm tolerance off
            v = np.full(n, int(gen.integers(20, 140)), np.int64)
            v[gen.random(n) < 0.05] += 3
            lonely, fit_abs = 1.0, 0.03
        elif kind == 0:  # random values: no surface
            v = gen.integers(0, mask + 1, n)
        else:
            v = _surface(n, base=int(gen.integers(20, 4000))).astype(np.int64)
            v += gen.integers(-3, 4, n)
            if kind >= 2 and n:  # flips, codes, a depth edge
                flip = gen.random(n) < 0.03
                v[flip] ^= masks[gen.integers(0, masks.size, flip.sum())]
                v[gen.random(n) < 0.02] = gen.choice(sorted(documented_codes(mask)))
                if kind == 4:
                    v[n // 2 :] += 900
        values = np.clip(v, 0, mask).astype(np.uint16)
        screen = PlausibilityScreen(lonely=lonely, fit_abs_m=fit_abs)
        if trial % 3 == 1:
            near = values.astype(np.int64) + gen.integers(-2, 3, n)
            screen._prev_values = np.clip(near, 0, mask).astype(np.uint16)
        elif trial % 3 == 2:
            screen._prev_values = np.zeros(max(n - 1, 0), np.uint16)
        units = "cm" if trial % 2 or kind == 5 else "mm"
        want = screen._values_reference(values, units)
        got = screen._values(values, units)
        np.testing.assert_array_equal(got, want, err_msg=f"trial {trial}")
        found += int(want.sum())
    assert found > 0  # the flip stage was reached and agreed, not only the quick exits
