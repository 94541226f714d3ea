"""How a run's scans arrive: computed in-process, or served by the virtual LMS291 on a
pseudo-terminal and read back by the real client; then cut at the run's end and rechunked.

In-process (`inprocess_blocks`) makes the same `SimSource.measure` calls as the device (turn k
at k / rotation_hz, each turn's beams in device order), so both give identical output for the
same seed. Raw blocks carry device values (`codes`) and zero turret angles; `Acquisition`
attaches the poses and labels.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np

from drivers.acquire.errors import AcquisitionError
from drivers.lms2xx.timing import BeamLayout
from drivers.robot_config import LMSConfig
from drivers.sim.simulated import SimSource
from workbench.scan import ScanBlock

__all__ = ["device_values", "inprocess_blocks", "pty_blocks", "rechunk", "until_done"]


def device_values(ranges: np.ndarray, codes: np.ndarray, scale: float) -> np.ndarray:
    """The raw LMS values of a range image: value = rint(r · scale) where valid, else the code."""
    with np.errstate(invalid="ignore"):
        values = np.where(np.isfinite(ranges), np.rint(ranges * scale), codes)
    return values.astype(np.uint16)


def rechunk(blocks: Iterator[ScanBlock], size: int) -> Iterator[ScanBlock]:
    """The scans of `blocks` regrouped into blocks of `size` scans (the last one may be short)."""
    pending: list[ScanBlock] = []
    count = 0
    for blk in blocks:
        pending.append(blk)
        count += blk.n_scans
        while count >= size:
            joined = ScanBlock.concat(pending) if len(pending) > 1 else pending[0]
            yield joined.scans(slice(0, size))
            rest = joined.scans(slice(size, None))
            pending = [rest] if rest.n_scans else []
            count = rest.n_scans
    if count:
        yield ScanBlock.concat(pending) if len(pending) > 1 else pending[0]


def until_done(raw: Iterator[ScanBlock], t_end: float, *, rebase: bool) -> Iterator[ScanBlock]:
    """The device's scans up to `t_end` (device clock t; `rebase`: counted from the first scan
    received, for a real LMS whose counter started long ago)."""
    t_first = None
    for blk in raw:
        if rebase:
            if t_first is None:
                t_first = float(blk.t[0])
            blk = blk.replace(t=blk.t - t_first)
        keep = int(np.searchsorted(blk.t, t_end, side="right"))
        if keep:
            yield blk.scans(slice(0, keep)) if keep < blk.n_scans else blk
        if keep < blk.n_scans:
            break


def inprocess_blocks(
    source: SimSource, layout: BeamLayout, n_scans: int, scale: float, chunk: int = 64
) -> Iterator[ScanBlock]:
    """What the client would decode from the virtual device, computed in-process: the same
    `measure` calls (turn k at k / rotation_hz, each turn's beams in device order)."""
    lay = layout
    order = np.argsort(lay.turn, kind="stable")  # turn 0's beams, then turn 1's, ...
    for i0 in range(0, n_scans, chunk):
        i1 = min(n_scans, i0 + chunk)
        t = np.arange(i0, i1) * lay.scan_period
        times = (t[:, None] + lay.beam_time[order][None, :]).ravel()
        angles = np.tile(lay.angles[order], i1 - i0)
        meas = source.measure(times, angles)
        ranges = np.empty((i1 - i0, lay.n_beams))
        codes = np.empty((i1 - i0, lay.n_beams), np.uint16)
        ranges[:, order] = meas.ranges.reshape(i1 - i0, -1)
        codes[:, order] = meas.codes.reshape(i1 - i0, -1)
        yield ScanBlock(
            t=t,
            ranges=ranges,
            angles=lay.angles,
            pan=np.zeros(i1 - i0),
            tilt=np.zeros(i1 - i0),
            beam_time=lay.beam_time,
            codes=device_values(ranges, codes, scale),
            meta={},
        )


@contextlib.contextmanager
def pty_blocks(
    source: SimSource, lms: LMSConfig, *, units: str, seed: int, t_end: float
) -> Iterator[Iterator[ScanBlock]]:
    """The virtual LMS291 (unpaced) serving `source` on a pseudo-terminal, read by the real
    client up to `t_end`: the bytes a real LMS291 would send, through the real decoder."""
    try:
        from drivers.lms2xx.client import LMS2xx
        from drivers.lms2xx.virtual import VirtualLMS291
    except ImportError as err:
        msg = (
            "via='pty' needs the virtual LMS291 and the LMS2xx client "
            f"(drivers.lms2xx.virtual, drivers.lms2xx.client): {err}; use via='inprocess'"
        )
        raise AcquisitionError(msg) from err
    variant = (lms.field_of_view_deg, lms.resolution_deg)
    with VirtualLMS291(source=source, paced=False, variant=variant, seed=seed) as dev:
        path = dev.serve_pty()
        client = LMS2xx(
            path,
            baud=lms.baud,
            fov_deg=lms.field_of_view_deg,
            res_deg=lms.resolution_deg,
            units=units,
            scan_index_origin=0,  # the virtual device counts from its first continuous scan
        )
        with client:
            yield until_done(client.stream(clock="device"), t_end, rebase=False)
