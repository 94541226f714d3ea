"""Config schemas: frozen dataclasses validated from parsed TOML tables, with errors that name
the source, the key and the value received. Pure (stdlib only; no project imports), so the core,
the filters and the drivers describe their parameters here while the composition root
(`workbench.app.config`, the CLI) decides which files to read.

Any frozen dataclass can be a config section. Field types drive the checks (float, int, str,
bool, Literal choices, tuples, nested dataclasses, `X | None`, `dict` for free-form tables);
`spec(lo=..., hi=...)` in a field's metadata adds a range. A field without a default is
required; an unknown key is always an error. Defaults live in the dataclasses, once.
`read_toml`/`load_config` read one named TOML file into such a dataclass (the reader every
loader uses; which files to read is the caller's business).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar

from workbench.errors import WorkbenchError

__all__ = [
    "ConfigError",
    "ConfigValueError",
    "from_mapping",
    "load_config",
    "read_toml",
    "spec",
]

T = TypeVar("T")


class ConfigError(WorkbenchError, ValueError):
    """A configuration file or table is malformed: names the source, the key and the value."""

    def __init__(self, source: str, key: str, message: str) -> None:
        self.source, self.key = source, key
        super().__init__(f"{source}: {key}: {message}" if key else f"{source}: {message}")


class ConfigValueError(WorkbenchError, ValueError):
    """Raised by a config dataclass's `__post_init__` for a cross-field rule; carries the key."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(message)


def spec(
    *, lo: float | None = None, hi: float | None = None, lo_open: bool = False, doc: str = ""
) -> dict[str, Any]:
    """Field metadata: an allowed range [lo, hi] (or (lo, hi] with lo_open) and a description."""
    return {"lo": lo, "hi": hi, "lo_open": lo_open, "doc": doc}


def _fmt(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})"


def _convert(value: Any, tp: Any, source: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin is types.UnionType or origin is typing.Union:
        if value is None and type(None) in args:
            return None
        errors = []
        for alt in args:
            if alt is type(None):
                continue
            try:
                return _convert(value, alt, source, key)
            except ConfigError as err:
                errors.append(str(err).split(": ", 2)[-1])
        raise ConfigError(
            source, key, f"no alternative of {tp} accepts {_fmt(value)}: {'; '.join(errors)}"
        )
    if origin is Literal:
        if value not in args:
            choices = ", ".join(repr(a) for a in args)
            raise ConfigError(source, key, f"expected one of {choices}, got {_fmt(value)}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false, got {_fmt(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer, got {_fmt(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, key, f"expected a number, got {_fmt(value)}")
        if not math.isfinite(value):
            raise ConfigError(source, key, f"expected a finite number, got {_fmt(value)}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, key, f"expected a string, got {_fmt(value)}")
        return value
    if origin is tuple or origin is list:
        if not isinstance(value, list | tuple):
            raise ConfigError(source, key, f"expected an array, got {_fmt(value)}")
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        elif origin is tuple:
            if len(value) != len(args):
                raise ConfigError(
                    source, key, f"expected {len(args)} items, got {len(value)}: {value!r}"
                )
            item_types = list(args)
        else:
            item_types = [args[0] if args else Any] * len(value)
        items = [
            _convert(v, it, source, f"{key}[{i}]")
            for i, (v, it) in enumerate(zip(value, item_types, strict=True))
        ]
        return tuple(items) if origin is tuple else items
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(source, key, f"expected a table, got {_fmt(value)}")
        return dict(value)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(source, key, f"expected a table, got {_fmt(value)}")
        return from_mapping(value, tp, source=source, prefix=key)
    raise ConfigError(source, key, f"unsupported config type {tp!r}")


def from_mapping(
    data: Mapping[str, Any], cls: type[T], *, source: str = "<config>", prefix: str = ""
) -> T:
    """Build the frozen dataclass `cls` from a parsed TOML table, checking every key."""
    if not dataclasses.is_dataclass(cls):
        msg = f"from_mapping: {cls!r} is not a dataclass"
        raise TypeError(msg)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    dotted = (lambda k: f"{prefix}.{k}") if prefix else (lambda k: k)
    unknown = sorted(set(data) - set(fields))
    if unknown:
        known = ", ".join(sorted(fields))
        raise ConfigError(
            source,
            dotted(unknown[0]),
            f"unknown key (value {_fmt(data[unknown[0]])}); known keys: {known}",
        )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key = dotted(name)
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(source, key, "missing key (required)")
            continue
        value = _convert(data[name], hints[name], source, key)
        meta = f.metadata
        if isinstance(value, int | float) and not isinstance(value, bool):
            lo, hi = meta.get("lo"), meta.get("hi")
            if lo is not None and (value < lo or (meta.get("lo_open") and value == lo)):
                bound = f"> {lo}" if meta.get("lo_open") else f">= {lo}"
                raise ConfigError(source, key, f"out of range: got {value!r}, must be {bound}")
            if hi is not None and value > hi:
                raise ConfigError(source, key, f"out of range: got {value!r}, must be <= {hi}")
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except ConfigValueError as err:
        raise ConfigError(source, dotted(err.key), str(err)) from err


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML file `path`; a missing or malformed file is a ConfigError naming it."""
    source = str(path)
    try:
        with Path(path).open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as err:
        raise ConfigError(source, "", "file not found") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(source, "", f"not valid TOML: {err}") from err
    except UnicodeDecodeError as err:  # TOML is UTF-8
        msg = f"not UTF-8 text: byte 0x{err.object[err.start]:02x} at byte offset {err.start}"
        raise ConfigError(source, "", msg) from err
    except OSError as err:
        raise ConfigError(source, "", err.strerror or str(err)) from err


def load_config(path: str | Path, cls: type[T], *, table: str | None = None) -> T:
    """Read TOML file `path` (optionally one top-level `table` of it) into dataclass `cls`."""
    path = Path(path)
    source = str(path)
    data = read_toml(path)
    if table is not None:
        if table not in data:
            raise ConfigError(source, table, "missing table (required)")
        data = data[table]
    return from_mapping(data, cls, source=source, prefix=table or "")
