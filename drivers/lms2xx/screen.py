"""A plausibility screen for decoded B0 scans: the corruptions the SICK CRC lets through.

The SICK CRC (`protocol.crc16`) shifts its register by one bit per byte, not eight, and adds
each byte through a two-byte window: bit j of byte p lands where bit j + 1 of byte p + 1 does.
So it only ever sees the XOR along each such diagonal, and any change that flips an even number
of bits on every diagonal passes: two flips at (byte p, bit j) and (byte p + d, bit j + d) for
every d = 1…7, and 127 of the 65,535 ways to garble two adjacent bytes (0.19 %; an ideal 16-bit
check misses 0.0015 %). Such a corruption touches at most 8 consecutive bytes: one or two range
values, or the count word, the real-time indices or the status byte.

`PlausibilityScreen.check(telegram, m)` returns None for a plausible scan, else the reason:

- **count word**: the reserved bit 10 and the partial-scan bits 11–13 are 0 in continuous
  mode; the number of values and the units are those of the session;
- **status byte**: as the session's; a changed status (a real pollution warning, say) is
  accepted once the next telegram confirms it (the same for a changed count or units: a
  variant or units change costs one scan);
- **real-time indices**: the telegram index advances, the scan index advances at least as
  much (each lost telegram hides a scan) and not much more than the session's usual ratio;
- **special codes**: only the documented ones (mask − 8, − 5, − 4, − 2, − 1, mask) — the
  other reserved values are never sent;
- **flag bits** (field modes): a flag on one beam that neither neighbour nor the previous
  scan has;
- **range values vs their neighbours**: a value that fits none of its references (the beams
  1 and 2 to either side and the same beam in the previous scan) but would fit two of them
  with one bit flipped (or the bit pair j, j + 9 of one word): the mark of a flip, not of a
  real echo.

It is a screen, not a proof: flips of the low bits (changes smaller than the tolerance,
max(`abs_tol_m`, `rel_tol` · range)) pass, as do flips at a depth edge where the references
disagree. The measured rates are in docs/lms291.md.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from drivers.lms2xx import protocol as P
from workbench import switches

__all__ = ["PlausibilityScreen", "documented_codes", "flip_masks"]

#: complete scans: their period (s) by number of values (1, 2 or 4 mirror turns at 75 Hz)
SCAN_PERIODS = {101: 1 / 75, 181: 1 / 75, 201: 2 / 75, 361: 2 / 75, 401: 4 / 75}
_FIELD_MODES = {0x00, 0x02, 0x04, 0x06}  # the bits above the mask are field/dazzle flags
_SCALE = {"cm": 100.0, "mm": 1000.0}


def documented_codes(mask: int) -> frozenset[int]:
    """The special values the LMS sends (TL §10.8), below the distance mask of the mode."""
    return frozenset(mask - k for k in (8, 5, 4, 2, 1, 0))


def flip_masks(nbits: int) -> np.ndarray:
    """XOR masks of the value changes a CRC-passing corruption makes in one word: one bit, or
    the bit pair j, j + 9 (bit j of the low byte with bit j + 1 of the high byte)."""
    single = [1 << b for b in range(nbits)]
    pairs = [(1 << j) | (1 << (j + 9)) for j in range(7) if j + 9 < nbits]
    return np.array(single + pairs, dtype=np.int64)


class PlausibilityScreen:
    """Per-session state for `check` (one per stream; `reset` after a restart of the device).

    Parameters
    ----------
    measuring_mode : int
        Config byte D: the distance mask and what the bits above it mean.
    abs_tol_m, rel_tol, lonely : float
        A value fits a reference within `lonely` times the larger of `abs_tol_m` and `rel_tol`
        times it (a code only when equal); one that fits none of its references is examined.
    fit_abs_m, fit_rel : float
        How well it must fit with one flip undone: within the larger of `fit_abs_m` and
        `fit_rel` times the reference.
    """

    def __init__(
        self,
        *,
        measuring_mode: int = 0,
        abs_tol_m: float = 0.03,
        rel_tol: float = 0.02,
        lonely: float = 2.0,
        fit_abs_m: float = 0.03,
        fit_rel: float = 0.02,
    ) -> None:
        self.measuring_mode = measuring_mode
        self.abs_tol_m = abs_tol_m
        self.rel_tol = rel_tol
        self.lonely = lonely
        self.fit_abs_m = fit_abs_m
        self.fit_rel = fit_rel
        self.reasons: dict[str, int] = {}
        self.reset()

    def reset_indices(self) -> None:
        """The stream was stopped and started again: the indices jump by the time it took."""
        self._last_idx = None
        self._last_host = None

    def reset(self) -> None:
        """Forget the session (after the LMS restarted, or its settings changed)."""
        self._header: tuple[int, str, int] | None = None  # (n, units, status) in force
        self._pending: tuple[int, str, int] | None = None  # a change waiting for confirmation
        self._prev_values: np.ndarray | None = None
        self._prev_flags: np.ndarray | None = None
        self._last_idx: tuple[int, int] | None = None  # (scan, telegram) raw indices
        self._last_host: float | None = None
        self._ratios: deque[float] = deque(maxlen=16)
        #: (n,) bool, after `check`: readings that are a bit flip away from their surface
        self.suspect = np.zeros(0, bool)

    def check(
        self, tel: P.Telegram, m: P.MeasurementTelegram, host_time: float | None = None
    ) -> str | None:
        """None if the decoded scan `m` (of telegram `tel`) is plausible, else why not; a
        plausible scan becomes the reference for the next one. After a None, `suspect` marks
        the readings that look like flipped values (to drop, the rest of the scan is sound)."""
        why = (
            self._count_word(tel)
            or self._header_fields(m)
            or self._indices(m, host_time)
            or self._codes(m)
            or self._flags(m)
        )
        if why is not None:
            key = why.split(":")[0]
            self.reasons[key] = self.reasons.get(key, 0) + 1
            self.suspect = np.zeros(m.n_values, bool)
            return why
        self.suspect = self._values(m.values, m.units)
        if self.suspect.any():
            self.reasons["values"] = self.reasons.get("values", 0) + int(self.suspect.sum())
        self._accept(m, host_time)
        return None

    # -- the checks --------------------------------------------------------------------
    @staticmethod
    def _count_word(tel: P.Telegram) -> str | None:
        cw = tel.data[0] | tel.data[1] << 8
        if cw & 0x3C00:
            return f"count word: bits 10-13 set (0x{cw:04X}) in a complete scan"
        return None

    def _header_fields(self, m: P.MeasurementTelegram) -> str | None:
        now = (m.n_values, m.units, m.status)
        if self._header is None or now == self._header:
            self._pending = None
            return None
        if now == self._pending:  # two telegrams in a row: a real change
            return None
        self._pending = now
        n0, u0, s0 = self._header
        what = []
        if m.n_values != n0:
            what.append(f"{m.n_values} values instead of {n0}")
        if m.units != u0:
            what.append(f"units {m.units} instead of {u0}")
        if m.status != s0:
            what.append(f"status 0x{m.status:02X} instead of 0x{s0:02X}")
        return "header: " + ", ".join(what) + " (held until the next telegram confirms it)"

    def _indices(self, m: P.MeasurementTelegram, host_time: float | None) -> str | None:
        if m.scan_index is None or m.telegram_index is None or self._last_idx is None:
            return None
        ds = (m.scan_index - self._last_idx[0]) % 256
        dt = (m.telegram_index - self._last_idx[1]) % 256
        if ds == 0:
            return None  # the same scan again: the assembler drops it as a duplicate
        if dt == 0:
            return "indices: the telegram index did not advance"
        if ds < dt:
            return f"indices: scan index +{ds} behind telegram index +{dt}"
        if len(self._ratios) >= 4:
            typical = float(np.median(self._ratios))
            if ds > (typical + 1.0) * dt + 1:
                # unless the host clock saw that many scan periods go by (a stream that
                # paused: the device kept turning, and its 8-bit index with it)
                if host_time is not None and self._last_host is not None:
                    period = SCAN_PERIODS.get(m.n_values, 0.0)
                    gone = (host_time - self._last_host) / period if period else 0.0
                    if gone >= 256 or ds <= 1.5 * gone + 2:
                        return None
                return f"indices: scan index +{ds} for telegram index +{dt} (usually x{typical:g})"
        return None

    def _codes(self, m: P.MeasurementTelegram) -> str | None:
        mask = P.distance_mask(self.measuring_mode)
        v = m.values
        special = v[v >= mask - 8]
        if special.size:
            odd = set(special.tolist()) - documented_codes(mask)
            if odd:
                return f"codes: reserved value(s) {sorted(odd)} (never sent)"
        return None

    def _flags(self, m: P.MeasurementTelegram) -> str | None:
        if self.measuring_mode not in _FIELD_MODES:
            return None
        f = m.flags
        if not f.any():
            return None
        on = f != 0
        left = np.concatenate(([False], on[:-1]))
        right = np.concatenate((on[1:], [False]))
        alone = on & ~left & ~right
        prev = self._prev_flags
        if prev is not None and prev.shape == f.shape:
            alone &= prev == 0
        if alone.any():
            return f"flags: a flag bit on beam {int(np.flatnonzero(alone)[0])} alone"
        return None

    def _values(self, values: np.ndarray, units: str) -> np.ndarray:
        """(n,) bool: the readings a bit flip away from their surface (`_values_reference`;
        the compiled `_kernels.screen_values` unless ``WORKBENCH_LMS2XX_KERNELS=0``)."""
        if not switches.enabled(switches.LMS2XX):
            return self._values_reference(values, units)
        from drivers.lms2xx import _kernels

        mask = P.distance_mask(self.measuring_mode)
        scale = _SCALE[units]
        prev = self._prev_values
        prev = prev.astype(np.int64) if prev is not None else np.empty(0, np.int64)
        out = np.zeros(values.size, np.bool_)
        _kernels.screen_values(
            values.astype(np.int64),
            prev,
            mask - 8,
            flip_masks(mask.bit_length()),
            np.array(
                [
                    self.abs_tol_m * scale,
                    self.rel_tol,
                    self.lonely,
                    self.fit_abs_m * scale,
                    self.fit_rel,
                ]
            ),
            out,
        )
        return out

    def _values_reference(self, values: np.ndarray, units: str) -> np.ndarray:
        """`_values` in numpy: the definition the kernel is held to."""
        mask = P.distance_mask(self.measuring_mode)
        v = values.astype(np.int64)
        scale = _SCALE[units]
        none = np.full(2, -1)
        pad = np.concatenate((none, v, none))  # -1: no beam there
        left = [pad[1:-3], pad[:-4]]  # beams i-1, i-2
        right = [pad[3:-1], pad[4:]]  # beams i+1, i+2
        left.append(np.where((left[0] >= 0) & (left[1] >= 0), 2 * left[0] - left[1], -1))
        right.append(np.where((right[0] >= 0) & (right[1] >= 0), 2 * right[0] - right[1], -1))
        refs = left + right  # the surface to either side: neighbours and their line
        prev = self._prev_values
        if prev is not None and prev.shape == v.shape:
            refs.append(prev.astype(np.int64))
        r = np.stack(refs)  # (k, n)
        code = mask - 8
        # a code is matched exactly; a range within max(abs_tol, rel_tol · range)
        tol = np.where(
            (r >= 0) & (r < code), np.maximum(self.abs_tol_m * scale, self.rel_tol * r), 0
        )
        for line, a, b in ((2, 0, 1), (5, 3, 4)):  # a line only through a smooth side
            rough = np.abs(r[a] - r[b]) > np.maximum(tol[a], tol[b])
            r[line, rough] = -1
            tol[line, rough] = 0
        present = r >= 0
        valued = present & (r < code)
        fits = present & (np.abs(v[None, :] - r) <= self.lonely * tol)
        out = np.zeros(v.size, bool)
        # a scan of surfaces: most neighbours agree (random values have no surface to fit)
        if v.size > 1 and np.mean(fits[3, :-1]) < 0.5:  # (one beam: no neighbour to agree)
            return out
        lonely = present[[0, 3]].all(axis=0) & ~fits.any(axis=0)
        lonely &= (v < code) | valued.all(axis=0)  # a code amid codes is no range either way
        if not lonely.any():
            return out
        idx = np.flatnonzero(lonely)
        masks = flip_masks(mask.bit_length())
        x = v[idx, None] ^ masks[None, :]  # (m, f): the value with one flip undone
        rr = r[:, idx]  # (k, m)
        # undone, it must fit closely: the noise of a smooth surface (its slope is in the
        # line references), not the tolerance (a random false echo would fit that too often)
        fit_tol = np.where(valued[:, idx], np.maximum(self.fit_abs_m * scale, self.fit_rel * rr), 0)
        ok = present[:, idx, None] & (np.abs(x[None, :, :] - rr[:, :, None]) <= fit_tol[:, :, None])
        # on both sides (at a depth edge a mixed pixel between the two surfaces would too often
        # fit one side by chance)
        hit = ok[:3].any(axis=0) & ok[3:6].any(axis=0)  # (m, f)
        out[idx[hit.any(axis=1)]] = True
        return out

    # -- state -------------------------------------------------------------------------
    def _accept(self, m: P.MeasurementTelegram, host_time: float | None) -> None:
        self._last_host = host_time
        self._header = (m.n_values, m.units, m.status)
        self._pending = None
        self._prev_values = m.values
        self._prev_flags = m.flags
        if m.scan_index is not None and m.telegram_index is not None:
            if self._last_idx is not None:
                ds = (m.scan_index - self._last_idx[0]) % 256
                dt = (m.telegram_index - self._last_idx[1]) % 256
                if dt:
                    self._ratios.append(ds / dt)
            self._last_idx = (m.scan_index, m.telegram_index)
