"""`workbench lms info|stream`: talk to an LMS2xx (real or virtual) on a serial port or socket."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from workbench.app.commands._ports import BAUDS, add_baud_option, terminate, wanted_baud

if TYPE_CHECKING:
    from drivers.lms2xx.client import LMS2xx


def _port_options(p: argparse.ArgumentParser, *, switch: bool = False) -> None:
    p.add_argument(
        "--port",
        required=True,
        metavar="URL",
        help="/dev/ttyUSB0, socket://host:port, rfc2217://host:port (pyserial URL)",
    )
    add_baud_option(p, switch=switch)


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
        description="Stream scans in continuous mode and save them as a range log (.npz) or a "
        "recording (.mcap). The scans are written as they arrive (for a range log to "
        "OUT.partial.mcap, made into OUT at the end and then removed), so Ctrl-C or a device "
        "lost for good keeps every scan that arrived; after a kill -9, `workbench replay "
        "OUT.partial.mcap` gives them back.",
    )
    _port_options(stream, switch=True)
    stream.add_argument("--count", type=int, required=True, help="number of scans")
    stream.add_argument(
        "--out", "-o", type=Path, required=True, help="output range log (.npz) or recording (.mcap)"
    )
    stream.add_argument("--force", action="store_true", help="replace --out if it exists")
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


def _open(args: argparse.Namespace, baud: int | None, **kw: Any) -> LMS2xx:
    from drivers.lms2xx.client import LMS2xx

    return LMS2xx(args.port, baud=baud, **kw)


def run_info(args: argparse.Namespace) -> int:
    import json

    with _open(args, args.baud, realtime_indices=None) as lms:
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
    import signal
    import sys

    from drivers.lms2xx.errors import DriverError
    from drivers.recording import stream_journal
    from workbench.app.commands import CommandError
    from workbench.io import progress
    from workbench.rangelog import save_range_log
    from workbench.scan import ScanBlock

    if args.count < 1:
        msg = f"--count {args.count}: at least 1 scan"
        raise CommandError(msg)
    if args.out.suffix.lower() not in (".npz", ".mcap"):
        msg = f"--out {args.out}: a range log must end in .npz (or a recording in .mcap)"
        raise CommandError(msg)
    from workbench.io.rundirs import check_file

    check_file(args.out, force=args.force)
    if (args.fov_deg is None) != (args.res_deg is None):
        msg = "--fov-deg and --res-deg go together"
        raise CommandError(msg)

    from workbench.app.kernels import prepare

    prepare(maps=False, filters=False)  # the parser's kernels before the first telegram
    signal.signal(signal.SIGTERM, terminate)  # like Ctrl-C: keep what arrived
    blocks = []
    lost: DriverError | None = None
    with _open(
        args, wanted_baud(args), fov_deg=args.fov_deg, res_deg=args.res_deg, units=args.units
    ) as lms:
        meta = {"port": args.port, "clock": args.clock, "command": " ".join(sys.argv)}
        # written as they arrive: Ctrl-C, a lost device or kill -9 keep the scans so far
        with stream_journal(args.out, metadata=meta) as journal:
            try:
                with progress.bar(total=args.count, unit="scan") as bar:
                    for block in lms.stream(args.count, clock=args.clock):
                        journal.write(
                            block, telegram=lms.last_telegram, measuring_mode=lms.measuring_mode
                        )
                        blocks.append(block)
                        bar.update(1)
            except KeyboardInterrupt:
                print(f"lms stream: interrupted after {len(blocks)} scans", file=sys.stderr)
            except DriverError as err:
                lost = err
            if not blocks:
                if lost is not None:
                    raise lost
                print(f"{args.out}: no scans arrived; nothing written", file=sys.stderr)
                return 130
            c = lms.counters
            device, baud = lms.type_string.strip(), int(lms.baud or 0)
            block = ScanBlock.concat(blocks)
            if args.out.suffix.lower() == ".npz":
                block = block.replace(
                    meta={**block.meta, "device": device, "baud": baud, "clock": args.clock}
                )
                for key in ("scan_index", "host_time", "status"):
                    block.meta.pop(key, None)
                save_range_log(args.out, block)
    if lost is not None:
        print(f"{args.out}: the {block.n_scans} scans that arrived are saved", file=sys.stderr)
        raise lost
    _summary(args, block, c, baud)
    return 0


def _summary(args: argparse.Namespace, block: Any, c: Any, baud: int) -> None:
    import sys

    print(
        f"{args.out}: {block.n_scans} scans x {block.n_beams} beams, t {block.t[0]:.4f} ... {block.t[-1]:.4f} s; "
        f"telegrams: {c.good} good, {c.crc_failures} CRC failures, {c.lost} lost, {c.skipped_by_device} skipped by the LMS"
    )
    if c.skipped_by_device and baud < max(BAUDS):
        print(
            f"note: at {baud} baud the link carries only part of the LMS's scans "
            f"({c.skipped_by_device} skipped); 500000 baud (RS-422) carries all 37.5 scans/s: "
            "--baud 500000, or leave --baud out to use the robot config's speed",
            file=sys.stderr,
        )
