"""`workbench lms info|stream`: talk to an LMS2xx (real or virtual) on a serial port or socket."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from drivers.lms2xx.client import LMS2xx


def _port_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--port",
        required=True,
        metavar="URL",
        help="/dev/ttyUSB0, socket://host:port, rfc2217://host:port (pyserial URL)",
    )
    p.add_argument(
        "--baud",
        type=int,
        choices=(9600, 19200, 38400, 500000),
        default=None,
        help="link speed to switch to (default: keep the speed found by probing)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "lms",
        help="query or stream an LMS2xx on a serial port",
        description="Talk to a SICK LMS2xx over its binary protocol.",
    )
    lms_sub = p.add_subparsers(dest="lms_command", metavar="ACTION", required=True)
    info = lms_sub.add_parser(
        "info",
        help="type, link speed, variant, units, status",
        description="Find the LMS (probing 9600, 38400, 19200, 500000 baud) and print what it says about itself.",
    )
    _port_options(info)
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(run=run_info)
    stream = lms_sub.add_parser(
        "stream",
        help="record N scans to a range log",
        description="Stream scans in continuous mode and save them as a range log (.npz).",
    )
    _port_options(stream)
    stream.add_argument("--count", type=int, required=True, help="number of scans")
    stream.add_argument("--out", "-o", type=Path, required=True, help="output range log (.npz)")
    stream.add_argument(
        "--clock",
        choices=("device", "host"),
        default="device",
        help="scan times from the LMS's scan index (default) or the host receive time",
    )
    stream.add_argument(
        "--fov-deg",
        type=float,
        choices=(100.0, 180.0),
        default=None,
        help="set the field of view (with --res-deg)",
    )
    stream.add_argument(
        "--res-deg",
        type=float,
        choices=(0.25, 0.5, 1.0),
        default=None,
        help="set the angular resolution (with --fov-deg)",
    )
    stream.add_argument(
        "--units",
        choices=("cm", "mm"),
        default=None,
        help="set the range units (a configuration write, only if different)",
    )
    stream.set_defaults(run=run_stream)


def _open(args: argparse.Namespace, **kw: Any) -> LMS2xx:
    from drivers.lms2xx.client import LMS2xx

    return LMS2xx(args.port, baud=args.baud, **kw)


def run_info(args: argparse.Namespace) -> int:
    import json

    with _open(args, realtime_indices=None) as lms:
        info = lms.info()
        counters = lms.counters
    if args.json:
        print(json.dumps(info.as_dict(), indent=2))
        return 0
    modes = {0x00: "installation", 0x24: "continuous", 0x25: "request", 0x2A: "partial"}
    print(f"port        {info.url}")
    print(f"type        {info.type.strip()}")
    print(f"firmware    {info.firmware.strip()}")
    print(f"baud        {info.baud}")
    print(f"variant     {info.fov_deg} deg / {info.resolution_deg:g} deg")
    print(f"units       {info.units}")
    print(f"measuring   mode 0x{info.measuring_mode:02X}")
    print(
        f"indices     {'on' if info.realtime_indices else 'off'} (real-time scan/telegram indices)"
    )
    print(f"mode        {modes.get(info.operating_mode, hex(info.operating_mode))}")
    print(
        f"status      {info.status.severity}{' restart' if info.status.restart else ''}{' pollution' if info.status.pollution else ''}"
    )
    print(
        f"link        {counters.good} good telegrams, {counters.crc_failures} CRC failures, {counters.naks} NAKs"
    )
    return 0


def run_stream(args: argparse.Namespace) -> int:
    import sys

    from tqdm import tqdm

    from workbench.cli import CommandError
    from workbench.io import save_range_log
    from workbench.scan import ScanBlock

    if args.count < 1:
        msg = f"--count {args.count}: at least 1 scan"
        raise CommandError(msg)
    if args.out.suffix.lower() != ".npz":
        msg = f"--out {args.out}: a range log must end in .npz"
        raise CommandError(msg)
    if (args.fov_deg is None) != (args.res_deg is None):
        msg = "--fov-deg and --res-deg go together"
        raise CommandError(msg)
    blocks = []
    with _open(args, fov_deg=args.fov_deg, res_deg=args.res_deg, units=args.units) as lms:
        with tqdm(total=args.count, unit="scan", file=sys.stderr, disable=None) as bar:
            for block in lms.stream(args.count, clock=args.clock):
                blocks.append(block)
                bar.update(1)
        c = lms.counters
        info = lms.info()
    block = ScanBlock.concat(blocks)
    block = block.replace(
        meta={**block.meta, "device": info.type.strip(), "baud": info.baud, "clock": args.clock}
    )
    for key in ("scan_index", "host_time", "status"):
        block.meta.pop(key, None)
    save_range_log(args.out, block)
    print(
        f"{args.out}: {block.n_scans} scans x {block.n_beams} beams, t {block.t[0]:.4f} ... {block.t[-1]:.4f} s; "
        f"telegrams: {c.good} good, {c.crc_failures} CRC failures, {c.lost} lost, {c.skipped_by_device} skipped by the LMS"
    )
    return 0
