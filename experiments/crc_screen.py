"""What the SICK CRC lets through, and what the plausibility screen (`drivers.lms2xx.screen`)
catches of it: a fuzz run over mutated valid B0 telegrams, and the screen's false rejections
on clean and noisy simulator data.

Telegrams: 361-value scans (cm, real-time indices) of the virtual LMS291's room and of a
simulated drive through the yard, encoded exactly as the device sends them. Mutations, each
applied to one telegram:

- ``uart``: what the virtual device injects (a bit flip, a dropped or stray byte, a 2–8 byte
  burst), the line faults of `drivers.lms2xx.faults`;
- ``2 flips``: two random bits anywhere in the telegram;
- ``diagonal``: bit j of byte p and bit j + d of byte p + d (d = 1…7), the CRC's blind spot;
- ``2-byte burst``: two adjacent bytes replaced by random ones;
- ``window``: 3–8 random bits within 8 consecutive bytes.

A corrupted telegram "passes" when the parser delivers it (its CRC matches) and it decodes as
a complete scan; it is "harmful" when its decoded scan differs from the sent one in the header,
the indices, a code or a flag, or in a range by more than max(3 cm, 2 %) (changes below that
are noise-sized); "caught" when the screen, primed with the eight telegrams before it, rejects
the scan or flags every reading it spoilt.

Run alone: ``.venv/bin/python -m experiments.crc_screen [--quick]``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable

import numpy as np

from drivers.lms2xx import protocol as P
from drivers.lms2xx.screen import PlausibilityScreen

__all__ = ["MUTATIONS", "clean_frames", "false_rejections", "fuzz", "sim_frames"]


def _frames_of(values: np.ndarray, *, units: str = "cm", status: int = 0x10) -> list[bytes]:
    return [
        P.encode_measurement(
            w.astype(np.uint16), units=units, scan_index=i & 0xFF, telegram_index=i & 0xFF,
            status=status,
        )
        for i, w in enumerate(values)
    ]  # fmt: skip


def clean_frames(n: int = 400, *, seed: int = 0) -> tuple[list[bytes], np.ndarray | None]:
    """`n` telegrams of the virtual LMS291's room (default beam model, cm, indices on), and
    the labels of their readings (0 valid, 1 mixed pixel, 2 impulse, 3 dropout)."""
    from drivers.lms2xx.device import DEFAULT_CONFIG, LMS291Device

    cfg = P.ConfigBlock(DEFAULT_CONFIG).with_(realtime_indices=True)
    dev = LMS291Device(paced=False, seed=seed, config=cfg.raw)
    parser = P.TelegramParser(events=False)
    out = []
    for raw in dev.stream_bytes(n):
        out += [t.raw for t in parser.feed(raw) if isinstance(t, P.Telegram)]
    labels = [dev.labels(i) for i in range(len(out))]
    if any(lab is None for lab in labels):
        return out, None
    return out, np.stack(labels)


def sim_frames(
    seconds: float = 10.0, *, seed: int = 0, **model: float
) -> tuple[list[bytes], np.ndarray]:
    """The telegrams of a simulated drive through the yard (turret at −45°), beam model
    `model` over the defaults (e.g. ``impulse_rate=0.01, dropout_rate=0.01``), and the
    simulator's labels (n_scans, n_beams): 0 valid, 1 mixed pixel, 2 impulse, 3 dropout."""
    from drivers.acquire import Acquisition
    from workbench.resources import resolve_shipped

    scene = resolve_shipped("configs/scenes/yard.toml")
    acq = Acquisition.drive(scene, seconds=seconds, seed=seed, model=model or None)
    block = acq.run()
    assert block.codes is not None and block.labels is not None
    return _frames_of(block.codes), block.labels


def false_rejections(
    frames: list[bytes], labels: np.ndarray | None = None, *, measuring_mode: int = 0
) -> dict[str, int]:
    """The screen over a stream without corruption: the scans it rejects, the readings it
    flags (a bit flip away from their surface), and (with the simulator's `labels`) how many
    of those were valid readings, mixed pixels or impulses."""
    screen = PlausibilityScreen(measuring_mode=measuring_mode)
    out = {"scans": len(frames), "readings": 0, "scans rejected": 0, "readings flagged": 0}
    if labels is not None:
        out |= {"flagged valid": 0, "flagged mixed": 0, "flagged impulses": 0}
    for k, raw in enumerate(frames):
        tel = P.parse_frame(raw)
        m = P.decode_measurement(tel, measuring_mode=measuring_mode)
        out["readings"] += m.n_values
        if screen.check(tel, m):
            out["scans rejected"] += 1
            continue
        out["readings flagged"] += int(screen.suspect.sum())
        if labels is not None:
            lab = labels[k][screen.suspect]
            out["flagged valid"] += int((lab == 0).sum())
            out["flagged mixed"] += int((lab == 1).sum())
            out["flagged impulses"] += int((lab == 2).sum())
    return out


# -- mutations ---------------------------------------------------------------------------


def _uart(b: bytearray, rng: np.random.Generator) -> None:
    kind, pos = int(rng.integers(4)), int(rng.integers(len(b)))
    if kind == 0:
        b[pos] ^= 1 << int(rng.integers(8))
    elif kind == 1:
        del b[pos]
    elif kind == 2:
        b.insert(pos, int(rng.integers(256)))
    else:
        k = int(rng.integers(2, 9))
        b[pos : pos + k] = rng.integers(0, 256, k, dtype=np.uint8).tobytes()


def _two_flips(b: bytearray, rng: np.random.Generator) -> None:
    for pos in rng.choice(len(b) * 8, 2, replace=False):
        b[int(pos) // 8] ^= 1 << (int(pos) % 8)


def _diagonal(b: bytearray, rng: np.random.Generator) -> None:
    d = int(rng.integers(1, 8))
    j = int(rng.integers(0, 8 - d))
    p = int(rng.integers(0, len(b) - 2 - d))  # within STX … status: the CRC's range
    b[p] ^= 1 << j
    b[p + d] ^= 1 << (j + d)


def _burst2(b: bytearray, rng: np.random.Generator) -> None:
    p = int(rng.integers(0, len(b) - 1))
    b[p : p + 2] = rng.integers(0, 256, 2, dtype=np.uint8).tobytes()


def _window(b: bytearray, rng: np.random.Generator) -> None:
    p = int(rng.integers(0, len(b) - 8))
    for pos in rng.choice(64, int(rng.integers(3, 9)), replace=False):
        b[p + int(pos) // 8] ^= 1 << (int(pos) % 8)


MUTATIONS: dict[str, Callable[[bytearray, np.random.Generator], None]] = {
    "uart": _uart,
    "2 flips": _two_flips,
    "diagonal": _diagonal,
    "2-byte burst": _burst2,
    "window": _window,
}


def _harm(a: P.MeasurementTelegram, b: P.MeasurementTelegram) -> np.ndarray | None:
    """None when the header or indices differ (the whole scan is wrong), else the readings
    that differ beyond noise: another code, flag, validity, or a range off by more than
    max(3 cm, 2 %)."""
    head = ("n_values", "units", "partial", "status", "scan_index", "telegram_index")
    if any(getattr(a, k) != getattr(b, k) for k in head):
        return None
    ra, rb = a.ranges, b.ranges
    bad = (a.codes != b.codes) | (a.flags != b.flags) | (np.isfinite(ra) != np.isfinite(rb))
    both = np.isfinite(ra) & np.isfinite(rb)
    off = np.zeros_like(bad)
    off[both] = np.abs(ra[both] - rb[both]) > np.maximum(0.03, 0.02 * ra[both])
    return bad | off


def fuzz(frames: list[bytes], n: int, *, seed: int = 0) -> dict[str, dict[str, int]]:
    """`n` mutations of each kind on random telegrams of `frames` (a clean stream)."""
    rng = np.random.default_rng(seed)
    out: dict[str, dict[str, int]] = {}
    for name, mutate in MUTATIONS.items():
        r = {k: 0 for k in ("mutated", "passed", "harmful", "caught", "harmful caught")}
        for _ in range(n):
            i = int(rng.integers(8, len(frames)))
            good = frames[i]
            bad = bytearray(good)
            mutate(bad, rng)
            if bytes(bad) == good:
                continue
            r["mutated"] += 1
            found = [
                t
                for t in P.TelegramParser(events=False).feed(bytes(bad))
                if isinstance(t, P.Telegram) and t.command == P.Reply.MEASUREMENT
            ]
            found = [t for t in found if t.raw != good]
            if not found:
                continue
            tel = found[0]
            try:
                m = P.decode_measurement(tel)
                if m.partial or m.n_values not in P.VARIANT_BY_COUNT:
                    continue  # the assembler refuses it
            except P.ProtocolError:
                continue
            r["passed"] += 1
            bad_beams = _harm(P.decode_measurement(P.parse_frame(good)), m)
            harm = bad_beams is None or bool(bad_beams.any())
            screen = PlausibilityScreen()
            for raw in frames[i - 8 : i]:
                t0 = P.parse_frame(raw)
                screen.check(t0, P.decode_measurement(t0))
            rejected = screen.check(tel, m) is not None
            # caught: the scan rejected, or every reading it spoilt flagged
            caught = rejected or (
                bad_beams is not None
                and bool(bad_beams.any())
                and not (bad_beams & ~screen.suspect).any()
            )
            r["harmful"] += harm
            r["caught"] += caught
            r["harmful caught"] += harm and caught
        out[name] = r
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    n = 2000 if args.quick else 40000
    seconds = 5.0 if args.quick else 20.0
    room, lab_room = clean_frames(200 if args.quick else 1000)
    drive, lab = sim_frames(seconds, impulse_rate=0.0)
    drive_default, lab_default = sim_frames(seconds)
    noisy, lab_noisy = sim_frames(seconds, impulse_rate=0.01, dropout_rate=0.01)
    result = {
        "uncorrupted telegrams": {
            "room (default beam model)": false_rejections(room, lab_room),
            "yard drive, no impulses": false_rejections(drive, lab),
            "yard drive, default beam model": false_rejections(drive_default, lab_default),
            "yard drive, noisy (1 % impulses, 1 % dropouts)": false_rejections(noisy, lab_noisy),
        },
        "fuzz (room telegrams)": fuzz(room, n, seed=1),
        "fuzz (yard drive telegrams)": fuzz(drive_default, n, seed=2),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    for title, rows in result.items():
        print(f"\n{title}")
        for name, r in rows.items():
            print(f"  {name:<48} " + ", ".join(f"{k} {v}" for k, v in r.items()))


if __name__ == "__main__":
    main()
