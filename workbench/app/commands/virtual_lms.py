"""`workbench virtual-lms`: a virtual LMS291 on a pseudo-terminal or TCP, until interrupted."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "virtual-lms",
        help="serve a virtual LMS291 (real binary protocol) on a pty or TCP",
        description="Serve a virtual SICK LMS291 speaking the real LMS2xx binary protocol: power-on "
        "at 9600 baud, baud switching (on a pty the device follows the line speed the client "
        "sets and answers garbage at a wrong one), variants, units, continuous mode paced by the "
        "75 Hz mirror and the link. The first line on stdout is the device path (pty) or "
        "socket://HOST:PORT (TCP); open it with `workbench lms info --port ...`. Runs until "
        "interrupted (Ctrl-C). --live shows the scans it sends in Foxglove.",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--pty", action="store_true", help="serve on a pseudo-terminal (default)")
    where.add_argument(
        "--tcp",
        type=int,
        metavar="PORT",
        default=None,
        help="serve on TCP port PORT (0: any free port)",
    )
    p.add_argument(
        "--host", default="127.0.0.1", help="address to bind with --tcp (default 127.0.0.1)"
    )
    p.add_argument(
        "--input",
        type=Path,
        default=None,
        metavar="LOG",
        help="replay this range log (.npz) as the scene, looping (default: a built-in room with a walking person)",
    )
    p.add_argument(
        "--garble",
        type=float,
        default=0.0,
        metavar="RATE",
        help="fraction of streamed telegrams to corrupt (the paper saw 0.009)",
    )
    p.add_argument(
        "--link",
        type=Path,
        default=None,
        help="with --pty: also make a symlink at this path to the device",
    )
    p.add_argument(
        "--unpaced",
        action="store_true",
        help="send scans as fast as the client reads, not at the mirror's 37.5 Hz",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    from workbench.app.commands._foxglove import add_live_argument

    add_live_argument(p, wait=False)
    p.set_defaults(run=run)


class _LiveTee:
    """A range source that passes every measurement through and publishes each complete scan
    (all the mirror turns of one scan index) to the live view: the scans the device sends."""

    def __init__(self, source: object, publish: object) -> None:
        self.source = source
        self.publish = publish
        self.device: object = None
        self._scan: int | None = None
        self._ranges: object = None
        self._filled: object = None

    def measure(self, times: object, angles: object) -> object:
        import numpy as np

        from workbench.scan import ScanBlock

        m = self.source.measure(times, angles)
        if self.device is None or len(angles) == 0:
            return m
        lay = self.device.layout
        beams = np.searchsorted(lay.angles, np.asarray(angles) - 1e-9)
        scan = round((float(times[0]) - float(lay.beam_time[beams[0]])) / lay.scan_period)
        if scan != self._scan or self._ranges is None or self._ranges.size != lay.n_beams:
            self._scan = scan
            self._ranges = np.full(lay.n_beams, np.nan)
            self._filled = np.zeros(lay.n_beams, bool)
        self._ranges[beams] = m.ranges
        self._filled[beams] = True
        if self._filled.all():
            block = ScanBlock(
                t=np.array([scan * lay.scan_period]),
                ranges=self._ranges[None, :].copy(),
                angles=lay.angles,
                pan=np.zeros(1),
                tilt=np.zeros(1),
                beam_time=lay.beam_time,
                meta={"units": self.device.units},
            )
            self._ranges = None
            self.publish(block)
        return m


def run(args: argparse.Namespace) -> int:
    import signal
    import sys
    import threading

    from drivers.lms2xx.virtual import LogRangeSource, VirtualLMS291
    from workbench.app.commands import CommandError

    source = None
    if args.input is not None:
        from workbench.rangelog import load_range_log

        source = LogRangeSource(load_range_log(args.input))
    if not 0.0 <= args.garble <= 1.0:
        msg = f"--garble {args.garble}: a rate within 0 … 1 (e.g. 0.009)"
        raise CommandError(msg)
    if args.link is not None and args.tcp is not None:
        msg = "--link goes with --pty, not --tcp"
        raise CommandError(msg)
    live = None
    if args.live is not None:
        from drivers.lms2xx.virtual import RoomSource
        from drivers.recording import RosEncoder
        from workbench.app.commands._foxglove import open_live

        encoder = RosEncoder(joint_states=False)
        live = open_live(args.live, encoder=encoder)

        def publish(block: object) -> None:
            live.publish_all(encoder.scans(block))

        source = _LiveTee(source if source is not None else RoomSource(), publish)
    device = VirtualLMS291(source, paced=not args.unpaced, seed=args.seed, garble_rate=args.garble)
    if live is not None:
        source.device = device
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):  # also when started in the background
        signal.signal(sig, lambda *_: stop.set())
    with device:
        if args.tcp is not None:
            host, port = device.serve_tcp(args.host, args.tcp)
            where = f"socket://{host}:{port}"
        else:
            where = device.serve_pty(link=args.link)
        print(where, flush=True)
        scene = args.input or "built-in room"
        print(f"virtual LMS291 on {where} ({scene}); Ctrl-C to stop", file=sys.stderr, flush=True)
        try:
            while not stop.wait(0.5):
                pass
        except KeyboardInterrupt:
            pass
    if live is not None:
        live.close()
    c = device.counters
    print(
        f"virtual LMS291 stopped: {c.requests} requests, {c.telegrams_sent} scans sent, "
        f"{c.garbled} garbled, {c.scans_skipped} skipped by the link",
        file=sys.stderr,
    )
    return 0
