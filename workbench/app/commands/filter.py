"""`workbench filter`: run a filter (or a chain) on a range log and write it back with `keep`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from workbench.errors import InputError
from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "filter",
        help="run a filter or a filter chain on a range log; writes the log with `keep`",
        description="Run one filter (--method, with --param KEY=VALUE overrides and/or the "
        "[METHOD] table of --config) or a chain (--config with [[filters]] tables) on a range "
        "log, and write the log with its `keep` mask (an existing mask is replaced). When the "
        "log has labels, print the reading metrics. Filters: daf, cas, median, "
        "temporal-median, shadow, speckle, sor, ror, none.",
    )
    p.add_argument("--method", "-m", help="filter name (omit when --config holds a chain)")
    p.add_argument(
        "--param",
        "-p",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a parameter (VALUE is read as TOML: 0.03, true, [0, 4], or a bare string)",
    )
    p.add_argument("--config", "-c", type=Path, help="TOML: [[filters]] chain or [METHOD] tables")
    p.add_argument("--input", "-i", required=True, help="range log (.npz) or a source URL")
    p.add_argument("--output", "-o", type=Path, required=True, help="output range log (.npz)")
    p.add_argument(
        "--robot",
        type=Path,
        help="robot TOML for the mount: overrides the log's meta mount (else that, else morcs1)",
    )
    p.add_argument(
        "--stream",
        action="store_true",
        help="run the streaming form scan by scan (same result; shows the delay works)",
    )
    p.add_argument(
        "--obstacle-mask",
        type=Path,
        help=".npy bool (n_scans, n_beams): valid readings on obstacles, for the metrics split",
    )
    add_force_argument(p)
    p.set_defaults(run=run)


def parse_param(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` → (key, value); VALUE is a TOML value if it parses, else a string."""
    import tomllib

    from workbench.app.commands import CommandError

    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        msg = f"--param {text!r}: expected KEY=VALUE"
        raise CommandError(msg)
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key, value


def _chain_from_args(args: argparse.Namespace) -> list[dict[str, Any]]:
    from workbench.app.commands import CommandError
    from workbench.filters import REGISTRY
    from workbench.filters.chainfiles import load_chain, resolve_sigma_file
    from workbench.schema import ConfigError, read_toml

    params = dict(parse_param(p) for p in args.param)
    if args.config is not None:
        data = read_toml(args.config)
        if "filters" in data:
            if args.method or params:
                msg = f"{args.config} holds a [[filters]] chain: do not also give --method/--param"
                raise CommandError(msg)
            return load_chain(args.config)
        if not args.method:
            msg = f"{args.config} has no [[filters]] chain: give --method NAME"
            raise CommandError(msg)
        table = data.get(args.method)
        if table is None:
            table = {k: v for k, v in data.items() if k not in REGISTRY and k != "description"}
        if not isinstance(table, dict):
            raise ConfigError(str(args.config), args.method, f"expected a table, got {table!r}")
        source = str(args.config)
        table = resolve_sigma_file(
            table, base=args.config.parent, source=source, prefix=args.method
        )
        params = resolve_sigma_file(params, source="--param")
        entry = {"method": args.method, **table, **params}
    else:
        if not args.method:
            msg = "give --method NAME or --config CHAIN.toml"
            raise CommandError(msg)
        entry = {"method": args.method, **resolve_sigma_file(params, source="--param")}
    if entry["method"] not in REGISTRY:
        msg = f"unknown filter {entry['method']!r}; known filters: {', '.join(REGISTRY)}"
        raise CommandError(msg)
    return [entry]


def read_log(source: str):
    """A whole range log: a .npz path, or any source URL (its blocks joined)."""
    from workbench.rangelog import load_range_log
    from workbench.scan import ScanBlock

    if "://" not in source and source.endswith(".npz"):
        return load_range_log(source)
    from drivers.url import open_source

    with open_source(source) as stream:
        blocks = list(stream)
    if not blocks:
        msg = f"{source}: the source yielded no scans"
        raise InputError(msg)
    return ScanBlock.concat(blocks)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from workbench.app.commands import CommandError
    from workbench.app.rig import resolve_rig
    from workbench.filters import build_chain, get
    from workbench.io import progress
    from workbench.io.rundirs import check_file
    from workbench.metrics import format_metrics, reading_metrics
    from workbench.rangelog import save_range_log
    from workbench.scan import ScanBlock

    check_file(args.output, force=args.force)
    chain_spec = _chain_from_args(args)
    source = str(args.config) if args.config else "--param"
    if args.method:  # one filter: errors name it (daf.sigma), not a chain entry
        entry = chain_spec[0]
        get(args.method).make_params(
            {k: v for k, v in entry.items() if k != "method"}, source=source, prefix=args.method
        )
    block = read_log(args.input).replace(keep=None)
    rig = resolve_rig(block.meta, args.robot, source=str(args.input))
    chain = build_chain(chain_spec, source=source, mount=rig.mount)
    if args.stream:
        outs = []
        for scan in progress.bar(
            block, total=block.n_scans, desc="filter", unit="scan", leave=False
        ):
            outs.append(chain.push(scan))
        outs.append(chain.flush())
        keep = ScanBlock.concat([o for o in outs if o is not None]).keep
    else:
        keep = chain.batch(block)
    meta = dict(block.meta)
    meta["filter"] = {"chain": chain.describe(), "input": str(args.input)}
    save_range_log(args.output, block.replace(keep=keep, meta=meta))
    finite = np.isfinite(block.ranges)
    n_kept, n_finite = int((keep & finite).sum()), int(finite.sum())
    print(
        f"{args.output}: {' + '.join(chain.names)} kept {n_kept} of {n_finite} readings with a "
        f"range ({100 * n_kept / max(n_finite, 1):.2f} %), {block.n_scans} scans x {block.n_beams} beams"
    )
    if block.labels is not None:
        obstacle = None
        if args.obstacle_mask is not None:
            obstacle = np.load(args.obstacle_mask)
            if obstacle.shape != block.ranges.shape or obstacle.dtype != bool:
                msg = (
                    f"{args.obstacle_mask}: expected a bool array of shape {block.ranges.shape}, "
                    f"got {obstacle.dtype} {obstacle.shape}"
                )
                raise CommandError(msg)
        metrics = reading_metrics(block.labels, keep, valid_mask=finite, obstacle_mask=obstacle)
        print(format_metrics(metrics))
    return 0
