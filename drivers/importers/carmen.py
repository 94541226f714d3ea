"""CARMEN logs (FLASER, RLASER, ROBOTLASER1; text, optionally gzip) as `ScanBlock`s."""

from __future__ import annotations

import contextlib
import gzip
import itertools
import logging
import math
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from drivers.importers.errors import CarmenError
from workbench.geometry import Mount
from workbench.scan import ScanBlock

__all__ = [
    "CARMEN_MAX_BEAMS",
    "CARMEN_MAX_BYTES",
    "CARMEN_MAX_LINE",
    "CARMEN_MESSAGES",
    "CARMEN_MOUNT",
    "SICK_CM_CODE_MIN_M",
    "carmen_angles",
    "load_carmen_log",
]

log = logging.getLogger(__name__)

#: A CARMEN FLASER pose is already the laser's pose (CARMEN adds the front-laser offset when it
#: logs), so the scan centre is the pose itself.
CARMEN_MOUNT = Mount(d0=0.0, d1=0.0, d2=0.0)
#: In cm mode the LMS's values >= 8183 (81.83 m) are error/dazzle codes, never distances.
SICK_CM_CODE_MIN_M = 81.83


#: the PARAM that states the logger's range limit, per laser message
_LIMIT_PARAMS = {"FLASER": "robot_front_laser_max", "RLASER": "robot_rear_laser_max"}
#: the no-return cluster: readings within this of its lowest are no return too (jitter)
_CLUSTER_MARGIN_M = 0.06
#: … bins of this width, gaps of at most this many empty bins inside the cluster
_CLUSTER_BIN_M = 0.01
_CLUSTER_GAP_BINS = 5


def no_return_cluster(readings: np.ndarray, n_total: int) -> float | None:
    """The logger's "no return" value as a threshold (m), or None: the cluster of readings at
    the top of the range (a spike far above the readings just below it).

    readings : (k,) float — metres, the readings that are not LMS codes. In 1 cm bins over the
    top metre, the cluster is the fullest bin and its neighbours up and down to the first run of
    more than 5 empty or background bins (the median count of the top metre, at least 1) — so one
    reading at 51.25 m above a cluster at 51.14 … 51.24 m does not hide the cluster (the rule of
    "within 6 cm of the largest" kept 7.9 % of a log's readings as returns). It must hold at
    least 10 readings and 0.1 % of all (`n_total`), and lie at the top: nothing but the
    cluster's own jitter above it. Returns the cluster's lowest reading minus 6 cm.
    """
    if readings.size == 0:
        return None
    top = float(readings.max())
    window = readings[readings >= top - 1.0]
    bins = np.minimum(((top - window) / _CLUSTER_BIN_M).astype(np.int64), 100)  # 0: the top
    counts = np.bincount(bins, minlength=101)
    background = max(1.0, float(np.median(counts)))
    peak = int(np.argmax(counts))
    if counts[peak] < max(10, 0.001 * n_total) or counts[peak] <= 3 * background:
        return None
    edges = []
    for direction in (1, -1):  # down the range from the peak, then up
        edge, gap, b = peak, 0, peak + direction
        while 0 <= b < counts.size:
            if counts[b] > background:
                edge, gap = b, 0
            else:
                gap += 1
                if gap > _CLUSTER_GAP_BINS:
                    break
            b += direction
        edges.append(edge)
    lowest, highest = edges
    in_cluster = window[(bins >= highest) & (bins <= lowest)]
    if int(counts[:highest].sum()) > max(3, 0.01 * in_cluster.size):
        return None  # real returns above the spike: not the logger's limit
    return float(in_cluster.min()) - _CLUSTER_MARGIN_M


def spread_ties(t: np.ndarray, *, rate_hz: float | None = None) -> tuple[np.ndarray, int, float]:
    """Time stamps made strictly increasing: (stamps, how many were moved, the step used, s).

    A stamp not above the previous one (ties and steps back of a log printed with %g: every
    stamp of a 400-scan log can read 1.13486e+09) joins the run of the stamp before it; the k
    scans of a run are spread evenly from the run's stamp at the log's rate — the median
    interval between its increasing stamps divided by the scans they hold, i.e. (last − first)
    / (n − 1) — but never past the next run's stamp (k scans in the gap). A log whose stamps
    are all equal has no rate: `rate_hz` (default 75 Hz, the LMS's sweep).
    """
    t = np.asarray(t, np.float64).copy()
    n = t.size
    if n < 2:
        return t, 0, 0.0
    moved = np.concatenate(([False], t[1:] <= np.maximum.accumulate(t)[:-1]))
    repaired = int(moved.sum())
    span = float(np.max(t) - t[0])
    step = span / (n - 1) if span > 0 else 1.0 / (rate_hz or 75.0)
    if not repaired:
        return t, 0, step
    starts = np.flatnonzero(~moved)
    ends = np.append(starts[1:], n)
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        k = e - s
        if k == 1:
            continue
        room = (t[e] - t[s]) / k if e < n else step
        t[s:e] = t[s] + np.arange(k) * min(step, room)
    return t, repaired, step


# -- CARMEN --------------------------------------------------------------------------------------
def carmen_angles(n_beams: int, resolution_deg: float | None = None) -> np.ndarray:
    """(n_beams,) beam angles λ in radians for a CARMEN laser message.

    The old FLASER/RLASER lines carry no angles, only the count. We assume a 180° SICK LMS with
    its first beam at −90° (right) and a fixed step: 180 beams -> 1° (−90 … +89°), 181 -> 1°
    (−90 … +90°), 360 -> 0.5° (−90 … +89.5°), 361 -> 0.5° (−90 … +90°); any other count needs
    `resolution_deg` (then λ_j = −90° + j·resolution).
    """
    if resolution_deg is None:
        table = {180: 1.0, 181: 1.0, 360: 0.5, 361: 0.5}
        if n_beams not in table:
            msg = (
                f"CARMEN laser with {n_beams} beams: unknown layout (known: 180/181 at 1°, "
                "360/361 at 0.5°); give resolution_deg"
            )
            raise CarmenError(msg)
        resolution_deg = table[n_beams]
    if not (resolution_deg > 0 and (n_beams - 1) * resolution_deg <= 360.0):
        msg = f"CARMEN laser: resolution_deg must be > 0 and span <= 360°, got {resolution_deg} for {n_beams} beams"
        raise CarmenError(msg)
    return np.deg2rad(-90.0 + resolution_deg * np.arange(n_beams))


CARMEN_MESSAGES = ("FLASER", "RLASER", "ROBOTLASER1")
_Parsed = tuple[
    np.ndarray,
    tuple[float, float, float],
    tuple[float, float, float],
    float,
    tuple[float, float, float] | None,
]


def _numbers(words: list[str], where: str) -> list[float]:
    try:
        return [float(w) for w in words]
    except ValueError as err:
        msg = f"{where}: {err}"
        raise CarmenError(msg) from err


#: beams a CARMEN laser line may have (an LMS has at most 721; a count beyond this is garbage)
CARMEN_MAX_BEAMS = 100_000


def _count(word: str, where: str, what: str = "beam count", low: int = 1) -> int:
    """A count field: an integer in low … CARMEN_MAX_BEAMS (never negative, inf or NaN)."""
    try:
        value = float(word)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value == int(value) and low <= value <= CARMEN_MAX_BEAMS):
        msg = f"{where}: {what} must be an integer {low} … {CARMEN_MAX_BEAMS}, got {word[:20]!r}"
        raise CarmenError(msg)
    return int(value)


def _parse_flaser(words: list[str], where: str) -> _Parsed:
    """`FLASER n r_1..r_n x y θ odom_x odom_y odom_θ ipc_timestamp host logger_timestamp`."""
    if len(words) < 2:
        msg = f"{where} must start with the beam count, got {' '.join(words)[:60]!r}"
        raise CarmenError(msg)
    n = _count(words[1], where)
    if len(words) != n + 11:
        msg = (
            f"{where} with {n} beams needs {n + 11} fields (n, ranges, x y θ, odom x y θ, "
            f"ipc_timestamp, host, logger_timestamp), got {len(words)}"
        )
        raise CarmenError(msg)
    ranges = np.array(_numbers(words[2 : 2 + n], where))
    nums = _numbers(words[2 + n : 2 + n + 7], where)
    return ranges, (nums[0], nums[1], nums[2]), (nums[3], nums[4], nums[5]), nums[6], None


def _parse_robotlaser(words: list[str], where: str) -> _Parsed:
    """`ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n r_1..r_n
    m e_1..e_m laser_x laser_y laser_θ robot_x robot_y robot_θ tv rv forward_safety
    side_safety turn_axis ipc_timestamp host logger_timestamp` (angles in radians)."""
    head = _numbers(words[1:9], where) if len(words) >= 9 else None
    if head is None:
        msg = f"{where}: too short ({len(words)} fields)"
        raise CarmenError(msg)
    n = _count(words[8], where)
    if len(words) < 10 + n:
        msg = f"{where} with {n} beams is cut short: {len(words)} fields"
        raise CarmenError(msg)
    m = _count(words[9 + n], where, "remission count", low=0)
    expect = 9 + n + 1 + m + 14
    if len(words) != expect:
        msg = f"{where} with {n} beams and {m} remissions needs {expect} fields, got {len(words)}"
        raise CarmenError(msg)
    ranges = np.array(_numbers(words[9 : 9 + n], where))
    tail = _numbers(words[10 + n + m : 10 + n + m + 12], where)
    layout = (head[1], head[3], head[4])  # start angle, resolution (rad), max range (m)
    return ranges, (tail[0], tail[1], tail[2]), (tail[3], tail[4], tail[5]), tail[11], layout


#: the longest line (bytes) and the most text (bytes, after gzip) a CARMEN log may have: a
#: decompression bomb (2 MB of gzip inflating to GiBs on one line) fails at once, in bounded memory
CARMEN_MAX_LINE = 1 << 20
CARMEN_MAX_BYTES = 8 << 30


@contextlib.contextmanager
def _open_text(
    path: Path, *, max_line: int | None = None, max_bytes: int | None = None
) -> Iterator[Iterator[str]]:
    """The lines of a CARMEN log (plain or gzip) as text, each at most `max_line` bytes and all
    together at most `max_bytes` (default `CARMEN_MAX_LINE`, `CARMEN_MAX_BYTES`)."""
    max_line = CARMEN_MAX_LINE if max_line is None else max_line
    max_bytes = CARMEN_MAX_BYTES if max_bytes is None else max_bytes
    try:
        with path.open("rb") as raw:
            gz = raw.read(2) == b"\x1f\x8b"
    except OSError as err:
        msg = f"{path}: cannot read CARMEN log: {err}"
        raise CarmenError(msg) from err
    what = "decompressed " if gz else ""

    def lines(fh: Any) -> Iterator[str]:
        seen = 0
        for number in itertools.count(1):
            try:
                line = fh.readline(max_line + 1)
            except (OSError, EOFError, zlib.error) as err:  # a cut or corrupt gzip stream
                msg = f"{path}: line {number} (byte offset {seen} of the {what}text): {err}"
                raise CarmenError(msg) from err
            if not line:
                return
            if len(line) > max_line:
                msg = (
                    f"{path}: line {number} (byte offset {seen} of the {what}text) is longer "
                    f"than {max_line} bytes: not a CARMEN log (or a decompression bomb)"
                )
                raise CarmenError(msg)
            seen += len(line)
            if seen > max_bytes:
                msg = f"{path}: more than {max_bytes} bytes of {what}text (line {number}): refused"
                raise CarmenError(msg)
            yield line.decode("utf-8", errors="replace")

    with gzip.open(path, "rb") if gz else path.open("rb") as fh:
        yield lines(fh)


def load_carmen_log(
    path: str | Path,
    max_scans: int | None = None,
    *,
    message: str = "FLASER",
    pose_fields: str = "laser",
    resolution_deg: float | None = None,
    max_range: float | None = None,
    scan_rate: float | None = None,
) -> ScanBlock:
    """The laser scans of a CARMEN log (text, optionally gzip) as a ScanBlock.

    A line `FLASER n r_1 … r_n x y θ odom_x odom_y odom_θ ipc_timestamp host logger_timestamp`
    is one scan: ranges in metres, the laser's pose (x, y, θ) and the odometry pose, time in
    seconds. The newer `ROBOTLASER1` lines carry their own start angle, resolution and maximum
    range, which are then used instead of the assumptions below. `ODOM`, `PARAM`, `NEFF`, `SYNC`
    and comment lines are skipped.

    Parameters
    ----------
    path : the `.log` or `.log.gz` file.
    max_scans : stop after this many scans (None: all).
    message : {'FLASER', 'RLASER', 'ROBOTLASER1'} — the front or the rear laser (old format),
        or the new format's laser message.
    pose_fields : {'laser', 'odom'} — which pose triple becomes `pose` (x, y, 0, θ, 0, 0)
        (ROBOTLASER1: the laser pose or the robot pose).
    resolution_deg : beam step; None infers it from the beam count (see `carmen_angles`) or
        takes it from the ROBOTLASER1 line.
    max_range : metres; readings at or above it are no return (NaN). None: readings >= 81.83 m
        (the LMS's cm-mode codes) and those at or above the logger's range limit: the
        ROBOTLASER1 line's maximum range, else the log's ``PARAM robot_front_laser_max`` (rear:
        ``robot_rear_laser_max``), else the cluster of readings at the top of the range
        (`no_return_cluster`: the logger's "no return" value, e.g. 50.00 m, with its jitter).
    scan_rate : Hz — the rate that spreads scans with equal time stamps when the log's own
        rate is unknown (every stamp equal); None: 75 Hz (the LMS's sweep). See `spread_ties`.

    Returns
    -------
    ScanBlock with `t (n_scans,)` s (the ipc time stamps; ties or steps back from a %g-rounded
    log are spread by `spread_ties` and counted in `meta['timestamps_repaired']`),
    `ranges (n_scans, n_beams)` m, `angles` rad, `pan` = `tilt` = 0, `pose (n_scans, 6)`,
    `codes (n_scans, n_beams)` uint16 — the reading in cm as the LMS reports it.
    """
    path = Path(path)
    if message not in CARMEN_MESSAGES:
        msg = (
            f"load_carmen_log: message must be one of {', '.join(CARMEN_MESSAGES)}, got {message!r}"
        )
        raise CarmenError(msg)
    if pose_fields not in ("laser", "odom"):
        msg = f"load_carmen_log: pose_fields must be 'laser' or 'odom', got {pose_fields!r}"
        raise CarmenError(msg)
    if max_scans is not None and max_scans < 1:
        msg = f"load_carmen_log: max_scans must be >= 1, got {max_scans}"
        raise CarmenError(msg)
    rows: list[np.ndarray] = []
    poses: list[tuple[float, float, float]] = []
    times: list[float] = []
    n_beams: int | None = None
    layout: tuple[float, float, float] | None = None  # ROBOTLASER1: start, step, max range
    parse = _parse_robotlaser if message == "ROBOTLASER1" else _parse_flaser
    limit_param = _LIMIT_PARAMS.get(message)
    logger_limit: float | None = None
    with _open_text(path) as fh:
        for number, line in enumerate(fh, start=1):
            if limit_param and line.startswith("PARAM " + limit_param + " "):
                with contextlib.suppress(IndexError, ValueError):
                    logger_limit = float(line.split()[2])
                continue
            if not line.startswith(message):
                continue
            words = line.split()
            if words[0] != message:
                continue
            where = f"{path}:{number}: {message}"
            ranges, laser, odom, stamp, this_layout = parse(words, where)
            if not all(math.isfinite(v) for v in (*laser, *odom, stamp, *(this_layout or ()))):
                msg = f"{where}: the pose, time and beam layout must be finite numbers"
                raise CarmenError(msg)
            if n_beams is None:
                n_beams, layout = ranges.size, this_layout
            elif ranges.size != n_beams:
                msg = f"{where} has {ranges.size} beams, earlier scans {n_beams}"
                raise CarmenError(msg)
            elif this_layout != layout:
                msg = f"{where}: beam layout {this_layout} differs from the first scan's {layout}"
                raise CarmenError(msg)
            rows.append(ranges)
            poses.append(laser if pose_fields == "laser" else odom)
            times.append(stamp)
            if max_scans is not None and len(rows) >= max_scans:
                break
    if not rows:
        msg = f"{path}: no {message} lines (is this a CARMEN log?)"
        raise CarmenError(msg)
    raw = np.vstack(rows)
    if not np.isfinite(raw).all():
        msg = f"{path}: {message} ranges must be finite numbers"
        raise CarmenError(msg)
    codes = np.clip(np.round(raw * 100.0), 0, 65535).astype(np.uint16)
    no_return = (raw <= 0) | (raw >= SICK_CM_CODE_MIN_M - 1e-9)
    threshold: float | None = max_range
    threshold_from = "max_range" if threshold is not None else None
    if threshold is None and layout is not None and layout[2] > 0:
        threshold, threshold_from = layout[2], "ROBOTLASER1 max range"
    if threshold is None and logger_limit is not None and logger_limit > 0:
        threshold, threshold_from = logger_limit, f"PARAM {limit_param}"
    if threshold is None:
        threshold = no_return_cluster(raw[~no_return], raw.size)
        threshold_from = "the readings' top cluster" if threshold is not None else None
    if threshold is not None:
        no_return |= raw >= threshold
    ranges = np.where(no_return, np.nan, raw)
    t, repaired, step = spread_ties(np.array(times), rate_hz=scan_rate)
    if repaired:
        log.warning(
            "%s: %d time stamps did not increase (a %%g-rounded log?); spread at most %.4g s apart "
            "(%s)",
            path,
            repaired,
            step,
            "the log's rate" if np.ptp(times) > 0 else f"{1 / step:g} Hz, the log has no rate",
        )
    pose = np.zeros((t.size, 6))
    p3 = np.array(poses)
    pose[:, 0], pose[:, 1], pose[:, 3] = p3[:, 0], p3[:, 1], p3[:, 2]
    if layout is not None and resolution_deg is None:
        angles = layout[0] + layout[1] * np.arange(n_beams)
    else:
        angles = carmen_angles(n_beams, resolution_deg)
    meta = {
        "sensor": "SICK LMS (CARMEN log)",
        "source": str(path),
        "format": f"carmen-{message.lower()}",
        "units": "m (codes: cm)",
        "pose_fields": pose_fields,
        "resolution_deg": float(np.degrees(angles[1] - angles[0])),
        "angles_assumed": resolution_deg is None and layout is None,
        "no_return_threshold_m": threshold if threshold is not None else SICK_CM_CODE_MIN_M,
        "no_return_threshold_from": threshold_from or "the LMS's cm-mode codes",
        "timestamp_step_s": step if repaired else None,
        "n_no_return": int(no_return.sum()),
        "timestamps_repaired": repaired,
        "mount": {"d0": 0.0, "d1": 0.0, "d2": 0.0},
    }
    return ScanBlock(
        t=t,
        ranges=ranges,
        angles=angles,
        pan=np.zeros(t.size),
        tilt=np.zeros(t.size),
        pose=pose,
        codes=codes,
        meta=meta,
    )
